#!/usr/bin/python3
"""Is in.case-hopper's `contact granular` path (pair granular, granular walls) at mu_r = 0 the
same model as its `contact hooke` path (gran/hooke/history)? Two checks, both runs of the
installed LAMMPS (Debian's python3-lammps; run with /usr/bin/python3):

1. Contacts one at a time (a bead on the glass plane, a bead on a sidewall prism, two beads):
   force and torque at the set-up and over 100 steps, the largest difference against the
   largest value.
2. The hopper: the case's bed and deck (a case.sh output directory: data.case, lammps.vars)
   run STEPS steps with each path, the orifice open, no recycling; every EVERY steps the
   kinetic energy, the beads below the orifice (the mass that has left: nothing comes back),
   and the RMS and largest distance between the two runs' bead positions (over d).

Usage: check_granular.py CASE_OUT_DIR [--steps 5000] [--every 250]
"""

import argparse
import os
import shlex

import numpy as np
from lammps import lammps

QUIET = ["-screen", "none", "-log", "none"]


def contact_tests(kn, kt, gn, gt):
    """Part 1: single contacts, hooke/history against granular, same numbers."""

    def run(setup, group, nsteps=100):
        L = lammps(cmdargs=list(QUIET))
        L.commands_string(f"""
units si
atom_style sphere
boundary f f f
region box block -0.01 0.01 -0.01 0.01 -0.002 0.014
create_box 1 box
create_atoms 1 single 0.0 0.0 0.00091
create_atoms 1 single 0.0005 0.0 0.00270
create_atoms 1 single -0.00168 0.001 0.003
set atom 1 diameter 0.00186 density 2470
set atom 2 diameter 0.0019 density 2470
set atom 3 diameter 0.00180 density 2470
velocity all set 0.0 0.0 0.0
set atom 1 vx 0.01 vy 0.02 vz -0.03
set atom 1 omega 30 -20 10
set atom 2 vx -0.02 vy 0.01 vz -0.05
set atom 2 omega -10 40 5
set atom 3 vx -0.3 vy 0.01 vz 0.0
set atom 3 omega 0 0 100
group g id {group}
comm_modify vel yes
neighbor 0.0005 bin
neigh_modify delay 0 every 1 check yes
timestep 1e-5
region side prism -0.0125 -0.0025 -0.005 0.01 -0.01 0.022 0.0 0.0 0.0 side out units box
{setup}
fix integ g nve/sphere
""")
        L.command("run 0")
        out = [np.hstack([L.numpy.extract_atom(k)[:3].copy() for k in ("f", "torque")])]
        for _ in range(nsteps):
            L.command("run 1 pre no post no")
            out.append(np.hstack([L.numpy.extract_atom(k)[:3].copy() for k in ("f", "torque")]))
        L.close()
        return np.array(out)

    hh = lambda mu: f"hooke/history {kn} {kt} {gn} {gt} {mu} 1"
    gr = lambda mu: (f"hooke {kn} {gn} damping mass_velocity tangential linear_history {kt} "
                     f"{gt / gn} {mu} rolling none")
    pz = "pair_style zero 0.003\npair_coeff * *"
    cases = [
        ("glass plane, bead 1", "1", pz + f"\nfix w all wall/gran {hh(0.15)} zplane 0.0 0.012",
         pz + f"\nfix w all wall/gran granular {gr(0.15)} zplane 0.0 0.012"),
        ("sidewall prism, bead 3", "3", pz + f"\nfix w all wall/gran/region {hh(0.4)} region side",
         pz + f"\nfix w all wall/gran/region granular {gr(0.4)} region side"),
        ("pair, beads 1-2", "1 2",
         f"pair_style gran/hooke/history {kn} {kt} {gn} {gt} 0.4 1\npair_coeff * *",
         f"pair_style granular\npair_coeff * * {gr(0.4)}"),
    ]
    print("1. single contacts, hooke/history vs granular: max |difference| / max |value|")
    for name, group, a, b in cases:
        A, B = run(a, group), run(b, group)
        rel = lambda s, k: (np.abs(A[s][:, 3 * k:3 * k + 3] - B[s][:, 3 * k:3 * k + 3]).max()
                            / max(np.abs(A[s][:, 3 * k:3 * k + 3]).max(), 1e-300))
        print(f"  {name:24s} set-up: force {rel(0, 0):.1e} torque {rel(0, 1):.1e};  "
              f"steps 1-100: force {max(rel(s, 0) for s in range(1, 101)):.1e} "
              f"torque {max(rel(s, 1) for s in range(1, 101)):.1e}")


def hopper_test(case_dir, steps, every):
    """Part 2: the case's hopper, both paths, side by side."""
    toks = shlex.split(open(os.path.join(case_dir, "lammps.vars")).read())
    var = {toks[k + 1]: toks[k + 2] for k in range(0, len(toks), 3)}
    own = ("warm", "meas", "mbin", "sample", "fx0", "fx1", "fz0", "fz1", "seed", "contact")
    d = float(var["dmean"])
    runs = {}
    cwd = os.getcwd()
    os.chdir(case_dir)
    try:
        for contact in ("hooke", "granular"):
            args = list(QUIET)
            for k, v in var.items():
                if k not in own:
                    args += ["-var", k, v]
            args += ["-var", "contact", contact, "-var", "mur", "0.0", "-var", "data", "data.case"]
            L = lammps(cmdargs=args)
            L.file("in.case-hopper")
            L.command("thermo_style custom step ke")
            L.command("run 0")
            rows = []
            for s in range(0, steps + 1, every):
                if s:
                    L.command(f"run {every} pre no post no")
                n = L.extract_global("nlocal")
                ids = L.numpy.extract_atom("id")[:n]
                order = np.argsort(ids)
                x = L.numpy.extract_atom("x")[:n][order].copy()
                m = L.numpy.extract_atom("rmass")[:n][order]
                rows.append((s, L.get_thermo("ke"), float(m[x[:, 1] < 0].sum()), x))
            L.close()
            runs[contact] = rows
    finally:
        os.chdir(cwd)
    print(f"2. the hopper ({case_dir}), {steps} steps from the bed, no recycling: "
          "hooke vs granular")
    print("   step   KE hooke (J)   KE granular    rel     out hooke (g) out granular"
          "  |dx| RMS/d  max/d")
    for (s, ka, ma, xa), (_, kb, mb, xb) in zip(runs["hooke"], runs["granular"]):
        dx = np.sqrt(((xa - xb) ** 2).sum(axis=1)) / d
        print(f"  {s:6d} {ka:13.6e} {kb:13.6e} {(kb - ka) / max(ka, 1e-300):+.1e} "
              f"{ma * 1e3:11.3f} {mb * 1e3:11.3f}   {np.sqrt((dx ** 2).mean()):.1e}  {dx.max():.1e}")
    return var


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case_dir")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--every", type=int, default=250)
    a = ap.parse_args()
    toks = shlex.split(open(os.path.join(a.case_dir, "lammps.vars")).read())
    var = {toks[k + 1]: toks[k + 2] for k in range(0, len(toks), 3)}
    kn, gn = float(var["kn"]), float(var["gn"])
    kt, gt = float(var["ktr"]) * kn, float(var["gtr"]) * gn
    contact_tests(kn, kt, gn, gt)
    hopper_test(a.case_dir, a.steps, a.every)


if __name__ == "__main__":
    main()
