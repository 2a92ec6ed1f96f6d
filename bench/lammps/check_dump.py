#!/usr/bin/env python3
"""Sanity check of a LAMMPS dump written by in.quick-hopper (write_dump ... id radius x y z
vx vy vz): atom count, largest particle-particle overlap (periodic in y), largest overlap
with the glass walls and with the sidewalls (measured against our engine's half-planes
HalfPlaneZ, including the orifice edge), and beads outside the hopper.  Pure Python.

Usage: check_dump.py DUMP [--period-lo -0.0075 --period-hi 0.08 --b 0.012 --d0 0.025
                           --theta-deg 20]
Prints one JSON line.
"""

import argparse
import json
import math
from collections import defaultdict


def read_dump(path):
    with open(path) as f:
        lines = f.read().splitlines()
    i = lines.index("ITEM: NUMBER OF ATOMS")
    n = int(lines[i + 1])
    j = next(k for k, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    cols = lines[j].split()[2:]
    rows = [dict(zip(cols, map(float, l.split()))) for l in lines[j + 1: j + 1 + n]]
    return n, rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dump")
    ap.add_argument("--period-lo", type=float, default=-0.0075)
    ap.add_argument("--period-hi", type=float, default=0.08)
    ap.add_argument("--b", type=float, default=0.012)
    ap.add_argument("--d0", type=float, default=0.025)
    ap.add_argument("--theta-deg", type=float, default=20.0)
    a = ap.parse_args()
    n, rows = read_dump(a.dump)
    L = a.period_hi - a.period_lo
    rmax = max(r["radius"] for r in rows)
    h = 2 * rmax
    ny = int(math.floor(L / h))  # cells per period in y, each at least h tall
    hy = L / ny
    cells = defaultdict(list)
    for k, r in enumerate(rows):
        cy = int(math.floor((r["y"] - a.period_lo) / hy)) % ny
        cells[(int(math.floor(r["x"] / h)), cy, int(math.floor(r["z"] / h)))].append(k)
    worst_pp = 0.0
    for (cx, cy, cz), members in cells.items():
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    key = (cx + dx, (cy + dy) % ny, cz + dz)
                    for j in cells.get(key, ()):
                        for i in members:
                            if j <= i:
                                continue
                            p, q = rows[i], rows[j]
                            ddy = p["y"] - q["y"]
                            ddy -= L * round(ddy / L)
                            d = math.sqrt((p["x"] - q["x"]) ** 2 + ddy ** 2 + (p["z"] - q["z"]) ** 2)
                            ov = p["radius"] + q["radius"] - d
                            if ov > 0:
                                worst_pp = max(worst_pp, ov / (p["radius"] + q["radius"]))
    s, c = math.sin(math.radians(a.theta_deg)), math.cos(math.radians(a.theta_deg))
    worst_glass = 0.0
    worst_side = 0.0
    outside = 0
    for r in rows:
        x, y, z, rad = r["x"], r["y"], r["z"], r["radius"]
        worst_glass = max(worst_glass, (rad - z) / (2 * rad), (z + rad - a.b) / (2 * rad))
        for ox, dx, dy in ((-0.5 * a.d0, -s, c), (0.5 * a.d0, s, c)):
            wx, wy = x - ox, y
            t = wx * dx + wy * dy
            if t >= 0:
                cross = wx * dy - wy * dx  # > 0 inside the hopper for the left wall
                inside = cross > 0 if ox < 0 else cross < 0
                if not inside:
                    outside += 1
                dist = abs(cross)
            else:
                dist = math.hypot(wx, wy)
            worst_side = max(worst_side, (rad - dist) / (2 * rad))
    below = sum(1 for r in rows if r["y"] < 0)
    vy = sum(r["vy"] for r in rows) / n
    print(json.dumps({
        "dump": a.dump, "atoms": n, "max_overlap_pp_over_d": round(worst_pp, 5),
        "max_overlap_glass_over_d": round(worst_glass, 5),
        "max_overlap_sidewall_over_d": round(worst_side, 5),
        "beads_behind_sidewalls": outside, "beads_below_orifice": below,
        "mean_vy_m_s": round(vy, 5),
    }))


if __name__ == "__main__":
    main()
