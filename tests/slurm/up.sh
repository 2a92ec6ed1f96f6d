#!/usr/bin/env bash
# Brings up a single-node Slurm cluster on this machine for the Slurm end-to-end tests
# (tests/tests/slurm.rs): installs Debian's slurm-wlm and munge when they are missing, writes
# /etc/slurm/slurm.conf for this host (one node, one partition, every core), and starts
# munged, slurmctld and slurmd as plain daemons (no systemd here). Idempotent: a cluster that
# already answers is left alone. Fails loudly, with the daemons' logs, when Slurm cannot start.
#
#   bash tests/slurm/up.sh          # what .ci/run does before the tests
#   bash tests/slurm/up.sh --down   # stop the daemons this script started
#
# State, spool and logs live under $HOPPER_SLURM_DIR (default /tmp/hopper-slurm). A
# slurm.conf that this script did not write is never overwritten: on a real cluster the
# tests use the cluster as it is.
set -euo pipefail

DIR=${HOPPER_SLURM_DIR:-/tmp/hopper-slurm}
CONF=/etc/slurm/slurm.conf
MARK="# written by hopper-calib tests/slurm/up.sh"

die() {
    echo "tests/slurm/up.sh: $*" >&2
    for f in "$DIR"/log/*.log /var/log/munge/munged.log; do
        [ -r "$f" ] && { echo "---- $f (last 30 lines)" >&2; tail -n 30 "$f" >&2; }
    done
    exit 1
}

stop_pidfile() {
    local f=$1
    if [ -r "$f" ]; then
        local pid
        pid=$(cat "$f")
        if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
            kill "$pid" 2>/dev/null || true
        fi
        rm -f "$f"
    fi
}

if [ "${1:-}" = "--down" ]; then
    stop_pidfile "$DIR/run/slurmd.pid"
    stop_pidfile "$DIR/run/slurmctld.pid"
    stop_pidfile /run/munge/munged.pid
    exit 0
fi

mkdir -p "$DIR"
# One bring-up at a time (several test runs may start together). The daemons must not
# inherit the lock descriptor, or they would hold the lock for as long as they run.
exec 9>"$DIR/.lock"
flock 9

cluster_up() {
    timeout 10 sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated|completing)'
}

if cluster_up; then
    echo "slurm: already up ($(sinfo -h -o '%P %D %T %C' | head -n 1))"
    exit 0
fi

# --- packages ------------------------------------------------------------------------------
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
    || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
    [ "$(id -u)" = 0 ] || die "slurm-wlm and munge are not installed and this is not root"
    echo "slurm: installing slurm-wlm and munge"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq || die "apt-get update failed"
    apt-get install -y -qq slurm-wlm munge >/dev/null || die "apt-get install slurm-wlm munge failed"
fi
[ "$(id -u)" = 0 ] || die "starting munged, slurmctld and slurmd needs root"

# --- munge ---------------------------------------------------------------------------------
if [ ! -s /etc/munge/munge.key ]; then
    mkdir -p /etc/munge
    if command -v mungekey >/dev/null; then
        mungekey --create --keyfile /etc/munge/munge.key --force
    else
        dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none
    fi
fi
chown munge:munge /etc/munge/munge.key
chmod 0400 /etc/munge/munge.key
mkdir -p /run/munge /var/lib/munge /var/log/munge
chown munge:munge /run/munge /var/lib/munge /var/log/munge
chmod 0755 /run/munge
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    stop_pidfile /run/munge/munged.pid
    rm -f /run/munge/munge.socket.2 /run/munge/munge.socket.2.lock
    runuser -u munge -- /usr/sbin/munged 9>&- || die "munged did not start"
    for _ in $(seq 50); do
        munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break
        sleep 0.1
    done
    munge -n | unmunge >/dev/null || die "munge does not answer"
fi

# --- slurm.conf ----------------------------------------------------------------------------
HOST=$(hostname -s)
CPUS=$(nproc)
# Slurm drains a node whose configured memory exceeds what slurmd finds: stay below it.
MEM=$(slurmd -C 2>/dev/null | sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' | head -n 1)
MEM=$(( ${MEM:-2048} * 9 / 10 ))
mkdir -p "$DIR/state" "$DIR/spool" "$DIR/log" "$DIR/run" /etc/slurm
if [ -e "$CONF" ] && ! grep -qF "$MARK" "$CONF"; then
    die "$CONF exists and was not written by this script; start that cluster's daemons instead"
fi
cat >"$CONF.new" <<EOF
$MARK
# A single-node cluster for the Slurm end-to-end tests: $HOST, $CPUS CPUs, partition 'debug'.
ClusterName=hopper-test
SlurmctldHost=$HOST(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool/slurmd
SlurmctldPidFile=$DIR/run/slurmctld.pid
SlurmdPidFile=$DIR/run/slurmd.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
# No systemd and no cgroup tree here: track processes by their parent pid, bind nothing.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
LaunchParameters=use_interactive_step
# One CPU per task, several tasks per node.
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
# Quick turnaround for tests: short kill wait, finished jobs stay visible for a while.
KillWait=5
MinJobAge=300
InactiveLimit=0
SlurmdTimeout=60
ReturnToService=2
MaxArraySize=1001
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF
mv "$CONF.new" "$CONF"

# --- daemons -------------------------------------------------------------------------------
stop_pidfile "$DIR/run/slurmd.pid"
stop_pidfile "$DIR/run/slurmctld.pid"
sleep 0.5
/usr/sbin/slurmctld 9>&- || die "slurmctld did not start"
for _ in $(seq 100); do
    timeout 5 scontrol ping 2>/dev/null | grep -q UP && break
    sleep 0.2
done
timeout 5 scontrol ping | grep -q UP || die "slurmctld does not answer scontrol ping"
/usr/sbin/slurmd 9>&- || die "slurmd did not start"
for _ in $(seq 150); do
    cluster_up && break
    sleep 0.2
done
if ! cluster_up; then
    # A node that came back from an earlier run may be marked down: resume it.
    scontrol update NodeName="$HOST" State=RESUME 2>/dev/null || true
    for _ in $(seq 50); do
        cluster_up && break
        sleep 0.2
    done
fi
cluster_up || die "the node is not idle: $(sinfo -h -N -o '%N %T %E' 2>&1)"

# --- check: sbatch runs a job, scancel cancels one -----------------------------------------
out=$(mktemp -d)
id=$(sbatch --parsable --wait --chdir="$out" --output="$out/check.out" --time=1 \
    --wrap 'echo slurm-ok on $(hostname)') || die "sbatch --wait --wrap failed"
grep -q slurm-ok "$out/check.out" || die "the check job $id wrote no output"
id=$(sbatch --parsable --chdir="$out" --output=/dev/null --time=1 --wrap 'sleep 60') \
    || die "sbatch failed"
scancel "${id%%;*}" || die "scancel failed"
rm -rf "$out"
echo "slurm: up ($(sinfo -h -o '%P %D %T %C' | head -n 1); sbatch, squeue, scancel answer)"
