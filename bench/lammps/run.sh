#!/usr/bin/env bash
# LAMMPS peer of `hopper bench` for the `quick` case: for each process count, discharge the
# settled bed for 0.5 s (untimed), then time 10 000 steps; print one JSON line per count:
#   {"code":"lammps","particles":N,"steps":10000,"procs":P,"particle_steps_per_s":X,"loop_s":T}
# Sanity lines (atoms at the end, mass flow, overlaps from check_dump.py) go to stderr.
#
# Environment (all optional):
#   BED         bed JSON (required; compare.sh passes the one `hopper bench` used)
#   PROCS       process counts, e.g. "1 2"        (default "1 2")
#   FLOW_STEPS  untimed discharge steps           (default 50000 = 0.5 s)
#   TIME_STEPS  timed steps                       (default 10000)
#   NICE        prefix for every LAMMPS run       (default "nice -n 19"; NICE= to disable)
#   LMP         LAMMPS binary                     (default lmp)
#   MPIRUN      MPI launcher for P > 1            (default "mpirun --allow-run-as-root --oversubscribe")
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"

BED="${BED:?set BED to a bed file (compare.sh does: .hopper-beds/bed-KEY.json, KEY from hopper bench)}"
PROCS="${PROCS:-1 2}"
FLOW_STEPS="${FLOW_STEPS:-50000}"
TIME_STEPS="${TIME_STEPS:-10000}"
NICE="${NICE-nice -n 19}"
LMP="${LMP:-lmp}"
MPIRUN="${MPIRUN:-mpirun --allow-run-as-root --oversubscribe}"
DATA="data.quick-hopper"

command -v "$LMP" >/dev/null || { echo "run.sh: $LMP not found" >&2; exit 1; }
if [ ! -f "$DATA" ] || [ "$BED" -nt "$DATA" ]; then
  python3 bed2data.py "$BED" "$DATA" >&2
fi

for p in $PROCS; do
  tag="p$p"
  log="log.$tag"
  if [ "$p" -eq 1 ]; then
    launch=("$LMP")
  else
    command -v mpirun >/dev/null || { echo "run.sh: mpirun not found (apt-get install openmpi-bin)" >&2; exit 1; }
    # shellcheck disable=SC2206
    launch=($MPIRUN -np "$p" "$LMP")
  fi
  echo "run.sh: procs $p, load average before: $(cut -d' ' -f1-3 /proc/loadavg)" >&2
  # shellcheck disable=SC2086
  $NICE "${launch[@]}" -in in.quick-hopper -log "$log" -screen none \
    -var data "$DATA" -var flow_steps "$FLOW_STEPS" -var time_steps "$TIME_STEPS" -var tag "$tag"
  # The last "Loop time" line is the timed run.
  line="$(grep '^Loop time of' "$log" | tail -n 1)"
  [ -n "$line" ] || { echo "run.sh: no Loop time line in $log" >&2; exit 1; }
  read -r loop procs steps atoms < <(echo "$line" |
    sed -E 's/^Loop time of ([0-9.eE+-]+) on ([0-9]+) procs for ([0-9]+) steps with ([0-9]+) atoms.*/\1 \2 \3 \4/')
  python3 - "$loop" "$procs" "$steps" "$atoms" <<'PY'
import json, sys
loop, procs, steps, atoms = float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
print(json.dumps({"code": "lammps", "particles": atoms, "steps": steps, "procs": procs,
                  "particle_steps_per_s": round(atoms * steps / loop, 1), "loop_s": loop}))
PY
  {
    grep -h '^HOPPER' "$log" || true
    grep -h 'CPU use' "$log" | tail -n 1
    python3 check_dump.py "dump.$tag.end"
    echo "run.sh: load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
  } >&2
done
