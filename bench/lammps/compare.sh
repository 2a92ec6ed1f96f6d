#!/usr/bin/env bash
# Side by side on this machine: `hopper bench` (1 thread and all cores) and the LAMMPS peer
# (1 and 2 processes) from the same settled bed, alternating, ROUNDS times. Prints every JSON
# line, then the best of the rounds for each and the ratios ours / LAMMPS at equal cores, and
# the gain from the second thread: best against best, and (each round, after the side by side)
# `hopper bench --interleave 500`, both thread counts taking turns over the same stretch of a
# shared host.
#   ROUNDS  (default 1)   HOPPER  hopper binary (default target/release/hopper)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
HOPPER="${HOPPER:-$root/target/release/hopper}"
ROUNDS="${ROUNDS:-1}"
beds="$root/.hopper-beds"
out="$(mktemp)"
turns="$(mktemp)"
for r in $(seq "$ROUNDS"); do
  "$HOPPER" bench --bed-dir "$beds" | tee -a "$out"
  key="$(tail -n 1 "$out" | python3 -c 'import json,sys; print(json.load(sys.stdin)["bed_key"])')"
  BED="$beds/bed-$key.json" NICE= "$here/run.sh" 2>/dev/null | tee -a "$out"
  "$HOPPER" bench --bed-dir "$beds" --interleave 500 | tee -a "$turns"
done
python3 - "$out" "$turns" <<'PY'
import json, statistics, sys
best = {}
for line in open(sys.argv[1]):
    d = json.loads(line)
    code = d.get("code", "hopper")
    cores = d.get("procs", d.get("threads"))
    k = (code, cores)
    if k not in best or d["particle_steps_per_s"] > best[k]:
        best[k] = d["particle_steps_per_s"]
for (code, cores), v in sorted(best.items()):
    print(f"best {code:7s} cores {cores}: {v:.3e} particle-steps/s ({v / cores:.3e} per core)")
for cores in sorted({c for _, c in best}):
    if ("hopper", cores) in best and ("lammps", cores) in best:
        print(f"ratio hopper/lammps at {cores} core(s): {best[('hopper', cores)] / best[('lammps', cores)]:.2f}")
for code in ("hopper", "lammps"):
    if (code, 1) in best and (code, 2) in best:
        print(f"second thread, {code} best/best: {best[(code, 2)] / best[(code, 1)]:.2f}")
gains = [d["speedup_vs_1_thread"] for d in map(json.loads, open(sys.argv[2]))
         if d.get("threads", 1) > 1 and "speedup_vs_1_thread" in d]
if gains:
    print("second thread, hopper interleaved per round: "
          + ", ".join(f"{g:.2f}" for g in gains) + f" (median {statistics.median(gains):.2f})")
PY
rm -f "$out" "$turns"
