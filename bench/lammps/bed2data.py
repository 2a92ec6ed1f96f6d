#!/usr/bin/env python3
"""Convert a hopper-calib settled bed (JSON) into a LAMMPS data file (atom_style sphere).

Geometry of the `quick` preset (crates/hopper/src/spec.rs, geometry.rs, run.rs):
  orifice plane y = 0, orifice |x| < D0/2 = 1.25 cm, sidewalls rising at +-20 deg from the
  orifice edges up to H = 10 cm, glass walls z = 0 and z = B = 1.2 cm.
  The recycled column is (-exit_depth, height) = (-0.75 cm, 10 cm), 10.75 cm long.

With --recycle periodic (the benchmark's in.quick-hopper), the LAMMPS box is periodic in y
over exactly [-exit_depth, height); with --recycle reinsert (the whole-case deck
in.case-hopper, the project's recycling since issue 14) y is an open axis and the box spans
[-exit_depth - 1 cm, height + 1 cm] as the least extent of a shrink-wrapped ('m') boundary.
x and z are fixed ('f'), with a margin around the hopper (x) and the glass walls (z) so that
no bead can leave.

Usage: bed2data.py BED.json OUT.data [--rho 2470] [--d0-cm 2.5] [--b-cm 1.2]
                   [--theta-deg 20] [--height-cm 10] [--exit-depth-cm 0.75]
                   [--recycle periodic|reinsert]
"""

import argparse
import json
import math
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bed")
    ap.add_argument("out")
    ap.add_argument("--rho", type=float, default=2470.0, help="density kg/m3")
    ap.add_argument("--d0-cm", type=float, default=2.5)
    ap.add_argument("--b-cm", type=float, default=1.2)
    ap.add_argument("--theta-deg", type=float, default=20.0)
    ap.add_argument("--height-cm", type=float, default=10.0)
    ap.add_argument("--exit-depth-cm", type=float, default=0.75)
    ap.add_argument("--recycle", choices=["periodic", "reinsert"], default="periodic")
    a = ap.parse_args()

    with open(a.bed) as f:
        bed = json.load(f)
    if bed.get("format") not in (1, 2):
        sys.exit(f"unexpected bed format {bed.get('format')!r}")
    parts = sorted(bed["particles"], key=lambda p: p["id"])
    fixed = [p for p in parts if p.get("fixed")]
    if fixed:
        # Grit (fixed particles glued on the sidewalls) is not part of the quick benchmark.
        sys.exit(f"bed has {len(fixed)} fixed particles; this converter handles mobile beads only")

    d0 = a.d0_cm * 1e-2
    b = a.b_cm * 1e-2
    h = a.height_cm * 1e-2
    ylo = -a.exit_depth_cm * 1e-2
    yhi = h
    if a.recycle == "reinsert":
        ylo -= 0.01
        yhi += 0.01
    half_top = 0.5 * d0 + h * math.tan(math.radians(a.theta_deg))
    rmax = max(p["radius_m"] for p in parts)
    # x: the hopper's top half-width plus a few diameters; z: the glass walls plus 1 mm.
    xhalf = half_top + 4.0 * rmax
    zlo, zhi = -1e-3, b + 1e-3

    # Sanity: every centre inside the box, glass-wall overlaps small (the settled bed presses
    # on the walls: overlaps of a few % of d are normal with kn = 164 N/m).
    bad = 0
    tol = 0.1 * rmax
    for p in parts:
        x, y, z, r = p["x_m"], p["y_m"], p["z_m"], p["radius_m"]
        if not (-xhalf < x < xhalf and ylo <= y < yhi and z - r > -tol and z + r < b + tol):
            bad += 1
    if bad:
        sys.exit(f"{bad} beads fall outside the box/glass walls")

    with open(a.out, "w") as f:
        f.write(f"hopper-calib bed {bed.get('key', '?')} ({len(parts)} beads, rho {a.rho}) "
                f"from {a.bed}\n\n")
        f.write(f"{len(parts)} atoms\n1 atom types\n\n")
        f.write(f"{-xhalf:.9g} {xhalf:.9g} xlo xhi\n")
        f.write(f"{ylo:.9g} {yhi:.9g} ylo yhi\n")
        f.write(f"{zlo:.9g} {zhi:.9g} zlo zhi\n\n")
        f.write("Atoms # sphere\n\n")
        # atom-ID atom-type diameter density x y z ; ids renumbered 1..N in the order of the
        # bed's ids (the order our engine loads them).
        for k, p in enumerate(parts, start=1):
            f.write(f"{k} 1 {2.0 * p['radius_m']:.17g} {a.rho:.17g} "
                    f"{p['x_m']:.17g} {p['y_m']:.17g} {p['z_m']:.17g}\n")
    dmean = sum(2 * p["radius_m"] for p in parts) / len(parts)
    print(f"wrote {a.out}: {len(parts)} atoms, box x +-{xhalf:.5f} y [{ylo}, {yhi}) "
          f"z [{zlo}, {zhi}], d_mean {dmean * 1e3:.4f} mm, d_max {2 * rmax * 1e3:.4f} mm")


if __name__ == "__main__":
    main()
