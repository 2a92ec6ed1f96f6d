#!/usr/bin/env bash
# The cross-code fidelity check of issue 14: one whole hopper case run by `hopper simulate`
# and by LAMMPS (in.case-hopper, the same bed, contact law, walls, recycling, warm-up and
# measuring window), the LAMMPS front layer binned as `hopper simulate` bins its own
# (bin_front_layer.py), and printed side by side: ṁ, and v_r per bin over the preset's
# resolved r range (relative RMS and mean bias).
#
#   bench/lammps/case.sh [--preset quick] [--set KEY=VALUE ...]
#
# Environment (optional): OUT (default target/lammps-case), THREADS (hopper threads, default
# 2), HOPPER (binary, default target/release/hopper, built when missing), HOPPER_BED_DIR
# (default .hopper-beds), OURS (an existing `hopper simulate` output directory of the case,
# instead of running it).
# LAMMPS runs on one process through its Python module (case.py drives the recycling), from
# Debian: `apt-get install -y python3-lammps liblammps-dev python3-numpy`; the script
# installs them when missing and it runs as root.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
OUT="${OUT:-$root/target/lammps-case}"
THREADS="${THREADS:-2}"
HOPPER="${HOPPER:-$root/target/release/hopper}"
export HOPPER_BED_DIR="${HOPPER_BED_DIR:-$root/.hopper-beds}"
PY=/usr/bin/python3
args=("$@")
[ ${#args[@]} -gt 0 ] || args=(--preset quick)

if ! "$PY" -c 'import lammps, numpy' 2>/dev/null || [ ! -e /usr/lib/x86_64-linux-gnu/liblammps.so ]; then
  if [ "$(id -u)" -eq 0 ]; then
    apt-get install -y python3-lammps liblammps-dev python3-numpy >&2
  else
    echo "case.sh: needs Debian's python3-lammps, liblammps-dev and python3-numpy" >&2; exit 1
  fi
fi
if [ ! -x "$HOPPER" ]; then
  (cd "$root" && cargo build --release -p hopper-cli)
fi
mkdir -p "$OUT"
ours="${OURS:-$OUT/hopper}"
if [ -z "${OURS:-}" ]; then
  echo "case.sh: hopper simulate ${args[*]} --out $ours" >&2
  "$HOPPER" simulate "${args[@]}" --threads "$THREADS" --out "$ours" >&2
fi
res="$ours/result.json"
# Everything LAMMPS needs, from our result (SI), or a refusal naming what it lacks.
eval "$(python3 - "$res" <<'PY'
import json, math, sys
r = json.load(open(sys.argv[1]))
s = r["spec"]
missing = [k for k, bad in [("mu_r", s["mu_r"] > 0), ("surface_energy_j_m2", s["surface_energy_j_m2"] > 0),
                            ("grit", s["grit"] is not None or s["grit_d_mm"] is not None),
                            ("front_back_walls", not s["front_back_walls"])] if bad]
if missing:
    sys.exit(f"case.sh: in.case-hopper has no {', '.join(missing)} (the plain eq 3.1 model only)")
dt = r["dt_s"]
d = s["d_mean_mm"] * 1e-3
tw = math.radians(s["theta_w_deg"])
skin = s["skin_over_d"] * d
height, d0, b = s["height_cm"] * 1e-2, s["d0_cm"] * 1e-2, s["b_cm"] * 1e-2
# hopper::run::feed_mode: the width a skin below the top, less r_max (1/cos θw − 1) so that a
# centre a radius inside the box is a radius from the sidewall.
r_max = 0.5 * (s["d_mean_mm"] + 3 * s["d_sd_mm"]) * 1e-3
half = 0.5 * d0 + (height - skin) * math.tan(tw) - r_max * (1 / math.cos(tw) - 1)
v = dict(kn=r["kn_n_m"], gn=r["gamma_n_per_s"], ktr=s["kt_over_kn"], gtr=s["gamma_t_over_gamma_n"],
         mup=s["mu_p"], muw=s["mu_w"], mug=s["mu_g"], dt=dt, skin=skin, d0=d0, B=b,
         twdeg=s["theta_w_deg"], height=height, exit=s["exit_depth_cm"] * 1e-2, dmean=d,
         fx0=-half, fx1=half, fz0=0.0, fz1=b,
         warm=round(s["warmup_s"] / dt), meas=round(s["measure_s"] / dt),
         mbin=round(s["massflow_bin_s"] / dt), sample=round(s["sample_interval_s"] / dt))
chunk = 50
for k in ("warm", "meas", "mbin"):
    if v[k] % chunk:
        sys.exit(f"case.sh: {k} = {v[k]} steps is not a multiple of the {chunk}-step recycling check")
print("LVARS='" + " ".join(f"-var {k} {x!r}" for k, x in v.items()) + "'")
print(f"BED_KEY={r['bed_key']} RHO={s['rho_kg_m3']} D0CM={s['d0_cm']} BCM={s['b_cm']} "
      f"TW={s['theta_w_deg']} HCM={s['height_cm']} EXITCM={s['exit_depth_cm']}")
PY
)"
bed="$HOPPER_BED_DIR/bed-$BED_KEY.json"
[ -f "$bed" ] || { echo "case.sh: the bed $bed is gone (run hopper simulate again)" >&2; exit 1; }

data="$OUT/data.case"
python3 "$here/bed2data.py" "$bed" "$data" --recycle reinsert --rho "$RHO" --d0-cm "$D0CM" \
  --b-cm "$BCM" --theta-deg "$TW" --height-cm "$HCM" --exit-depth-cm "$EXITCM" >&2
cp "$here/in.case-hopper" "$OUT/"
cd "$OUT"
rm -f dump.case.front log.case
echo "case.sh: LAMMPS (one process), log $OUT/log.case" >&2
t0=$(date +%s)
# shellcheck disable=SC2086
"$PY" "$here/case.py" -var data data.case -var tag case $LVARS >&2
echo "case.sh: LAMMPS took $(( $(date +%s) - t0 )) s" >&2
python3 "$here/bin_front_layer.py" log.case dump.case.front "$res" "$OUT/profile_lammps.csv" "$ours"
