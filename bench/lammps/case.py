#!/usr/bin/python3
"""One whole hopper case in LAMMPS with the project's recycling, driven through LAMMPS's
Python module (Debian: python3-lammps, liblammps-dev, python3-numpy; run with /usr/bin/python3).

in.case-hopper sets the case up (bed, contact law, walls, gravity, an open y axis); this
script runs the warm-up and the measuring window in chunks of CHUNK steps and, after each,
recycles as crates/dem/src/system.rs RecycleMode::Reinsert does: every bead below the exit
depth re-enters at the top, as deep below it as it had fallen below the exit, with its
velocity and spin, at a random (x, z) of the feed box (centre a radius inside it) where it
overlaps no bead (each pair tested at r_i + r_j); a bead that finds no free place in 64 draws
is raised over the beads in its way. (Ours recycles at each neighbour rebuild, about every 44
steps; here every CHUNK = 50 steps. Below the exit a bead falls freely either way.)

During the measuring window it prints, to stdout and the log, "HOPPER measure_start_step S M"
and every mass-flow bin "HOPPER mass_bin STEP M" (M: the cumulative mass recycled, kg), and
LAMMPS dumps the beads of the two glass-wall layers every sample interval to
dump.TAG.front (id radius x y z vx vy), which bin_front_layer.py reads.

Usage: case.py -var NAME VALUE ... (the variables of in.case-hopper, plus warm, meas, mbin,
sample (steps), fx0 fx1 fz0 fz1 (the feed box, m) and seed)
"""

import sys

import numpy as np
from lammps import lammps

CHUNK = 50
TRIES = 64


def main():
    args = sys.argv[1:]
    if len(args) % 3 or any(args[k] != "-var" for k in range(0, len(args), 3)):
        sys.exit(__doc__)
    var = {args[k + 1]: args[k + 2] for k in range(0, len(args), 3)}
    own = ("warm", "meas", "mbin", "sample", "fx0", "fx1", "fz0", "fz1", "seed")
    lmp_args = ["-log", "log.case", "-screen", "none"]
    for k, v in var.items():
        if k not in own:
            lmp_args += ["-var", k, v]
    warm, meas = int(var["warm"]), int(var["meas"])
    mbin, sample = int(var["mbin"]), int(var["sample"])
    fx, fz = (float(var["fx0"]), float(var["fx1"])), (float(var["fz0"]), float(var["fz1"]))
    y_lo = -float(var["exit"])
    period = float(var["height"]) - y_lo
    d_mean = float(var["dmean"])
    tag = var.get("tag", "case")
    for k, n in (("warm", warm), ("meas", meas), ("mbin", mbin)):
        if n % CHUNK:
            sys.exit(f"case.py: {k} = {n} steps is not a multiple of {CHUNK}")
    rng = np.random.default_rng(int(var.get("seed", "2024")))

    L = lammps(cmdargs=lmp_args)
    L.file("in.case-hopper")
    stats = {"recycled": 0, "retries": 0, "raised": 0}
    macc = 0.0

    def recycle():
        nonlocal macc
        n = L.extract_global("nlocal")
        x = L.numpy.extract_atom("x")[:n]
        r = L.numpy.extract_atom("radius")[:n]
        m = L.numpy.extract_atom("rmass")[:n]
        fallen = np.nonzero(x[:, 1] < y_lo)[0]
        if fallen.size == 0:
            return
        macc += float(m[fallen].sum())
        x[fallen, 1] += period
        floor = (x[fallen, 1] - r[fallen]).min() - r.max()
        near = np.nonzero(x[:, 1] >= floor)[0]
        for i in fallen:
            others = near[near != i]
            ri = r[i]
            xi = x[i].copy()
            free = False
            for t in range(TRIES):
                xi[0] = fx[0] + ri + rng.random() * max(fx[1] - fx[0] - 2 * ri, 0.0)
                xi[2] = fz[0] + ri + rng.random() * max(fz[1] - fz[0] - 2 * ri, 0.0)
                d2 = ((x[others] - xi) ** 2).sum(axis=1)
                if not (d2 < (ri + r[others]) ** 2).any():
                    free = True
                    stats["retries"] += t
                    break
            if not free:
                stats["retries"] += TRIES - 1
                stats["raised"] += 1
                while True:
                    d = x[others] - xi
                    rs = ri + r[others]
                    hit = (d ** 2).sum(axis=1) < rs ** 2
                    if not hit.any():
                        break
                    h2 = np.maximum(rs[hit] ** 2 - d[hit, 0] ** 2 - d[hit, 2] ** 2, 0.0)
                    xi[1] = max((x[others][hit, 1] + np.sqrt(h2)).max(), xi[1]) + 1e-9 * ri
            x[i] = xi
        stats["recycled"] += int(fallen.size)

    def say(line):
        print(line, flush=True)
        L.command(f'print "{line}"')

    for _ in range(warm // CHUNK):
        L.command(f"run {CHUNK} post no")
        recycle()
    # The glass-wall layers, dumped every sample of the measuring window.
    L.command(f'variable inlayer atom "z < {d_mean} || z > ({var["B"]} - {d_mean})"')
    L.command(f"group layer dynamic all var inlayer every {sample}")
    L.command(f"dump front layer custom {sample} dump.{tag}.front id radius x y z vx vy")
    L.command("dump_modify front format float %.9g")
    step = int(L.get_thermo("step"))
    say(f"HOPPER measure_start_step {step} {macc:.12g}")
    for _ in range(meas // mbin):
        for _ in range(mbin // CHUNK):
            L.command(f"run {CHUNK} post no")
            recycle()
        say(f"HOPPER mass_bin {int(L.get_thermo('step'))} {macc:.12g}")
    L.command("undump front")
    say(f"HOPPER atoms_end {L.get_natoms()}")
    say(
        f"HOPPER recycled {stats['recycled']} retries_per_bead "
        f"{stats['retries'] / max(stats['recycled'], 1):.3f} raised {stats['raised']}"
    )
    L.close()


if __name__ == "__main__":
    main()
