#!/usr/bin/env bash
# The cross-code fidelity check of issue 14: one whole hopper case run by `hopper simulate`
# and by LAMMPS (in.case-hopper, the same bed, contact law, walls, recycling, warm-up and
# measuring window), the LAMMPS front layer binned as `hopper simulate` bins its own
# (bin_front_layer.py), and printed side by side: ṁ, and v_r per bin over the preset's
# resolved r range (relative RMS and mean bias).
#
#   bench/lammps/case.sh [--preset quick] [--set KEY=VALUE ...] [OPTIONS]
#
# OPTIONS (case.sh's own; everything else goes to `hopper simulate`):
#   --mu-r X          rolling resistance, the same as --set mu_r=X (our EPSD model, with the
#                     spec's eta_r): LAMMPS runs `pair granular` with `rolling sds` (README)
#   --contact S       hooke (default when mu_r = 0: gran/hooke/history, as before) or granular
#                     (pair granular and granular walls; the default when mu_r > 0)
#   --lammps-only     no `hopper simulate` of the case and no comparison: hopper runs only
#                     long enough (0.01 s + 0.05 s) to make the settled bed and result.json's
#                     constants; LAMMPS runs the case's schedule (warmup_s, measure_s from
#                     --set, else the preset's: smoke 0.3 + 0.6 s, quick and standard
#                     0.5 + 1 s, paper 1 + 0.6 s)
#   --dr-cm X --r-first-cm X --dtheta-deg X --min-angles N
#                     bin_front_layer.py's grid (default ours: 0.2 cm from 0.15 cm, 2 deg)
#                     and the fewest angles a radius keeps (default 3); another grid than
#                     ours skips the per-bin comparison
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
args=() bin_args=() contact="" lammps_only=0
while [ $# -gt 0 ]; do
  case "$1" in
    --mu-r) args+=(--set "mu_r=$2"); shift 2 ;;
    --contact) contact="$2"; shift 2 ;;
    --lammps-only) lammps_only=1; shift ;;
    --dr-cm|--r-first-cm|--dtheta-deg|--min-angles) bin_args+=("$1" "$2"); shift 2 ;;
    *) args+=("$1"); shift ;;
  esac
done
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
OUT="$(cd "$OUT" && pwd)"   # absolute: LAMMPS runs in it
ours="${OURS:-$OUT/hopper}"
sched=""
if [ "$lammps_only" = 1 ]; then
  [ -z "${OURS:-}" ] || { echo "case.sh: --lammps-only makes its own bed run; unset OURS" >&2; exit 1; }
  ours="$OUT/hopper-bed"
  # The schedule LAMMPS runs: the last --set warmup_s / measure_s, else the preset's.
  sched="$(python3 - "${args[@]}" <<'PY'
import sys
a = sys.argv[1:]
preset, over = "quick", {}
for k, v in zip(a, a[1:]):
    if k == "--preset":
        preset = v
    elif k == "--set" and "=" in v:
        key, val = v.split("=", 1)
        over[key.strip()] = val.strip()
if any(not x.startswith("-") and (k0 not in ("--preset", "--set", "--threads", "--out", "--bed-dir"))
       for k0, x in zip([""] + a, a)):
    sys.exit("case.sh: --lammps-only takes --preset and --set only (no case file)")
table = {"smoke": (0.3, 0.6), "quick": (0.5, 1.0), "standard": (0.5, 1.0), "paper": (1.0, 0.6)}
if preset not in table:
    sys.exit(f"case.sh: unknown preset {preset!r}")
w, m = table[preset]
print(f"{float(over.get('warmup_s', w))!r} {float(over.get('measure_s', m))!r}")
PY
)"
  echo "case.sh: hopper simulate ${args[*]} (bed and constants only) --out $ours" >&2
  "$HOPPER" simulate "${args[@]}" --set warmup_s=0.01 --set measure_s=0.05 --quiet \
    --threads "$THREADS" --out "$ours" >&2
elif [ -z "${OURS:-}" ]; then
  echo "case.sh: hopper simulate ${args[*]} --out $ours" >&2
  "$HOPPER" simulate "${args[@]}" --threads "$THREADS" --out "$ours" >&2
fi
res="$ours/result.json"
# Everything LAMMPS needs, from our result (SI), or a refusal naming what it lacks.
eval "$(python3 - "$res" "$contact" "$sched" <<'PY'
import json, math, sys
r = json.load(open(sys.argv[1]))
contact, sched = sys.argv[2], sys.argv[3]
s = r["spec"]
if sched:
    s["warmup_s"], s["measure_s"] = map(float, sched.split())
missing = [k for k, bad in [("rolling_model = constant_torque",
                             s["mu_r"] > 0 and s["rolling_model"] != "epsd"),
                            ("surface_energy_j_m2", s["surface_energy_j_m2"] > 0),
                            ("grit", s["grit"] is not None or s["grit_d_mm"] is not None),
                            ("front_back_walls", not s["front_back_walls"])] if bad]
if missing:
    sys.exit(f"case.sh: in.case-hopper has no {', '.join(missing)} (eq 3.1 and EPSD rolling only)")
if not contact:
    contact = "granular" if s["mu_r"] > 0 else "hooke"
if contact not in ("hooke", "granular"):
    sys.exit(f"case.sh: --contact {contact}: expected hooke or granular")
if s["mu_r"] > 0 and contact != "granular":
    sys.exit("case.sh: rolling resistance (mu_r > 0) needs --contact granular")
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
         mbin=round(s["massflow_bin_s"] / dt), sample=round(s["sample_interval_s"] / dt),
         contact=contact)
if s["mu_r"] > 0:
    # Our RollingModel::Epsd (crates/dem/src/contact.rs) against LAMMPS's rolling sds
    # (torque R_eff n x F_r, F_r = -k_roll xi - gamma_roll v_roll, v_roll = R_eff (w_rel x n),
    # xi its integral, |F_r| capped at mu_roll |F_n|): the spring torque kr = 2.25 kn mu_r^2
    # R_eff^2 is k_roll R_eff^2, so k_roll = 2.25 kn mu_r^2 at every size; the cap mu_r R_eff
    # |F_n| is mu_roll = mu_r; the dashpot eta_r 2 sqrt(I_r kr) is gamma_roll R_eff^2, which
    # depends on size: for the mean bead (mass m, radius a) a pair has R_eff = a/2 and I_r =
    # 0.7 m a^2 (I' = I + m a^2 = 1.4 m a^2 each), so gamma_roll = 6 eta_r mu_r sqrt(0.7 m kn);
    # a wall contact has R_eff = a and I_r = 1.4 m a^2: gamma_roll = 3 eta_r mu_r sqrt(1.4 m kn).
    m = s["rho_kg_m3"] * math.pi / 6 * d ** 3
    mu_r, eta_r, kn = s["mu_r"], s["eta_r"], r["kn_n_m"]
    v.update(mur=mu_r, kroll=2.25 * kn * mu_r ** 2,
             grollp=6 * eta_r * mu_r * math.sqrt(0.7 * m * kn),
             grollw=3 * eta_r * mu_r * math.sqrt(1.4 * m * kn))
chunk = 50
for k in ("warm", "meas", "mbin"):
    if v[k] % chunk:
        sys.exit(f"case.sh: {k} = {v[k]} steps is not a multiple of the {chunk}-step recycling check")
print("LVARS='" + " ".join(f"-var {k} {x if isinstance(x, str) else repr(x)}"
                           for k, x in v.items()) + "'")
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
echo "$LVARS" > "$OUT/lammps.vars"   # the deck's variables (check_granular.py reads them)
cd "$OUT"
rm -f dump.case.front log.case
echo "case.sh: LAMMPS (one process), log $OUT/log.case" >&2
t0=$(date +%s)
# shellcheck disable=SC2086
"$PY" "$here/case.py" -var data data.case -var tag case $LVARS >&2
wall=$(( $(date +%s) - t0 ))
echo "case.sh: LAMMPS took $wall s" >&2
cmp=("$ours")
[ "$lammps_only" = 0 ] || cmp=()
python3 "$here/bin_front_layer.py" log.case dump.case.front "$res" "$OUT/profile_lammps.csv" \
  ${cmp[@]+"${cmp[@]}"} ${bin_args[@]+"${bin_args[@]}"} --summary "$OUT/summary.json" --wall-s "$wall"
