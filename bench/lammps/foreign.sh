#!/usr/bin/env bash
# Two "measured" front-layer fields of the quick hopper made by LAMMPS, an independent code,
# for the end-to-end test of `hopper diagnose` (which physical effect is the model missing):
#
#   rolling: (mu_g, mu_p, mu_w) = (0.15, 0.4, 0.4) with rolling resistance mu_r = 0.1 (our
#            EPSD model, eta_r = 0.3, as LAMMPS's `rolling sds` at particle-particle and
#            particle-wall contacts: pair granular and granular walls);
#   control: the same LAMMPS set-up (pair granular, granular walls) without rolling
#            resistance.
#
# Both run the whole quick case (0.5 s warm-up, 1 s measured, our rain recycling) in LAMMPS
# from our settled bed (seed SEED, default 11, not the preset's 1) through case.sh
# --lammps-only, and are binned on LAMMPS's own grid, offset from ours on purpose (ours:
# dr = 0.2 cm centred at 3.55, 3.75, ... cm, dtheta = 2 deg centred at 1, 3, ... deg):
# dr = 0.25 cm centred at 3.50, 3.75, ... cm, dtheta = 2.5 deg centred at 1.25, 3.75, ...,
# 18.75 deg; bins with at least 20 samples, radii with any number of angles.
#
#   bench/lammps/foreign.sh            # writes tests/data/foreign/lammps-{rolling,control}-quick.csv
#                                      # and lammps-quick.json
# Environment (optional): OUT (work directory, default target/lammps-foreign), DEST (default
# tests/data/foreign), SEED (11), MU_R (0.1), PARALLEL=1 (run the two cases at once, one core
# each), plus case.sh's (HOPPER, HOPPER_BED_DIR, THREADS).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
OUT="${OUT:-$root/target/lammps-foreign}"
DEST="${DEST:-$root/tests/data/foreign}"
SEED="${SEED:-11}"
MU_R="${MU_R:-0.1}"
PARALLEL="${PARALLEL:-0}"
HOPPER="${HOPPER:-$root/target/release/hopper}"
export HOPPER HOPPER_BED_DIR="${HOPPER_BED_DIR:-$root/.hopper-beds}"
self="bench/lammps/foreign.sh"
[ "$#" -eq 0 ] || { echo "usage: $self (settings through the environment)" >&2; exit 2; }

case_args=(--lammps-only --preset quick --set "seed=$SEED" --set mu_g=0.15 --set mu_p=0.4
           --set mu_w=0.4 --contact granular)
grid_args=(--dr-cm 0.25 --r-first-cm 3.50 --dtheta-deg 2.5 --min-angles 1)
rolling_args=("${case_args[@]}" --mu-r "$MU_R" --set eta_r=0.3 "${grid_args[@]}")
control_args=("${case_args[@]}" "${grid_args[@]}")

mkdir -p "$OUT" "$DEST"
if [ ! -x "$HOPPER" ]; then
  (cd "$root" && cargo build --release -p hopper-cli)
fi
# The settled bed first (cached under HOPPER_BED_DIR; both cases share it).
echo "foreign.sh: the settled bed (seed $SEED)" >&2
"$HOPPER" simulate --preset quick --set "seed=$SEED" --set warmup_s=0.01 --set measure_s=0.05 \
  --quiet --threads "${THREADS:-2}" --out "$OUT/bed" >&2

run_case() {  # name args...
  local name="$1"; shift
  local t0; t0=$(date +%s)
  echo "foreign.sh: $name: OUT=$OUT/$name bench/lammps/case.sh $*" >&2
  OUT="$OUT/$name" "$here/case.sh" "$@" > "$OUT/$name.stdout" 2> "$OUT/$name.stderr"
  echo "$(( $(date +%s) - t0 ))" > "$OUT/$name.wall_s"
  printf '%q ' OUT="target/lammps-foreign/$name" bench/lammps/case.sh "$@" > "$OUT/$name.cmd"
  echo "foreign.sh: $name done in $(cat "$OUT/$name.wall_s") s:" >&2
  grep -v '^{' "$OUT/$name.stdout" >&2 || true
}
if [ "$PARALLEL" = 1 ]; then
  run_case rolling "${rolling_args[@]}" & p1=$!
  run_case control "${control_args[@]}" & p2=$!
  wait "$p1"; wait "$p2"
else
  run_case rolling "${rolling_args[@]}"
  run_case control "${control_args[@]}"
fi

cp "$OUT/rolling/profile_lammps.csv" "$DEST/lammps-rolling-quick.csv"
cp "$OUT/control/profile_lammps.csv" "$DEST/lammps-control-quick.csv"
python3 - "$OUT" "$DEST/lammps-quick.json" "$root" "$PARALLEL" <<'PY'
import datetime, json, os, subprocess, sys
out, dest, root, parallel = sys.argv[1:5]
def field(name, csv):
    s = json.load(open(f"{out}/{name}/summary.json"))
    res = json.load(open(f"{out}/{name}/hopper-bed/result.json"))
    spec = res["spec"]
    return {
        "file": csv,
        "mass_flow_g_s": s["lammps_mass_flow_g_s"],
        "mass_flow_se_g_s": s["lammps_mass_flow_se_g_s"],
        "mass_flow_note": "mass recycled below the exit per 0.01 s bin over the 1 s window, "
                          "batch-means standard error (10 batches), as case.sh reports it",
        "mu_r": spec["mu_r"], "eta_r": spec["eta_r"] if spec["mu_r"] > 0 else None,
        "mu_g": spec["mu_g"], "mu_p": spec["mu_p"], "mu_w": spec["mu_w"],
        "bins": s["bins"], "radii": s["radii"], "r_range_cm": s["r_range_cm"],
        "radii_fewer_than_3_angles": s["radii_fewer_than_3_angles"],
        "frames": s["frames"], "atoms": s["atoms_end"],
        "lammps_contact_commands": s["lammps_contact_commands"],
        "lammps_wall_s": s["lammps_wall_s"],
        "wall_s": int(open(f"{out}/{name}.wall_s").read()),
        "command": open(f"{out}/{name}.cmd").read().strip(),
        "bed_key": res["bed_key"], "seed": spec["seed"],
    }
f = {"rolling": field("rolling", "lammps-rolling-quick.csv"),
     "control": field("control", "lammps-control-quick.csv")}
s = json.load(open(f"{out}/rolling/summary.json"))
try:
    commit = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True,
                            text=True, check=True).stdout.strip()
except Exception:
    commit = None
doc = {
    "what": "front-layer velocity fields of the quick wedge hopper made by LAMMPS (not by "
            "hopper-dem), for the end-to-end test of the diagnosis: 'rolling' has rolling "
            "resistance (mu_r = 0.1), 'control' the same LAMMPS set-up without it",
    "code": "LAMMPS " + s["lammps_version"] + " (Debian python3-lammps), one process, "
            "driven by bench/lammps/case.py (our rain recycling)",
    "lammps_version": s["lammps_version"],
    "case": "quick preset: D0 2.5 cm, B 1.2 cm, theta_w 20 deg, top 10 cm, bed 7.5 cm; "
            "0.5 s warm-up + 1 s measured; samples every 2 ms",
    "grid": dict(s["grid"], r_centres_cm="3.50, 3.75, 4.00, ... (r_first + k dr)",
                 theta_centres_deg="1.25, 3.75, ..., 18.75"),
    "conventions": "r from the wedge's virtual apex, theta = |theta| from the centreline "
                   "(folded), v_r positive towards the apex, vtheta_cm_s = |mean v_theta|; "
                   "the layer one mean diameter thick at each glass wall; standard errors "
                   "by batch means over 10 time batches; cm and cm/s",
    "fields": f,
    "command": "bench/lammps/foreign.sh" + (" (PARALLEL=1)" if parallel == "1" else ""),
    "project_commit": commit,
    "date": datetime.date.today().isoformat(),
    "cpus": os.cpu_count(),
}
with open(dest, "w") as fh:
    json.dump(doc, fh, indent=1)
    fh.write("\n")
print(f"wrote {dest}")
for k, v in f.items():
    print(f"  {k}: mdot = {v['mass_flow_g_s']} ± {v['mass_flow_se_g_s']} g/s, {v['bins']} bins, "
          f"r = {v['r_range_cm'][0]}-{v['r_range_cm'][1]} cm, LAMMPS {v['lammps_wall_s']:.0f} s")
PY
