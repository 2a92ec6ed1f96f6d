
# ---- the driver (the same for every case; the constants above are the case's) ----
#
# in.hopper sets the case up and calls hopper_run(lmpptr) once through LAMMPS's `python` command.
# This function runs the warm-up and the measuring window in chunks of CHUNK steps; after
# each chunk it recycles as hopper-calib's RecycleMode::Reinsert does (the project's rain):
# every bead below the exit depth re-enters at the top, as deep below it as it had fallen
# below the exit, with its velocity and spin, at a random (x, z) of the feed box (its centre
# a radius inside it) where it overlaps no bead; a bead that finds no free place in TRIES
# draws is raised over the beads in its way. (hopper-calib recycles at each neighbour
# rebuild, about every 40 steps; below the exit a bead falls freely either way.)
#
# During the measuring window it counts the mass recycled per mass-flow bin and samples the
# glass-wall layers every SAMPLE steps into the polar bins hopper-calib uses (r about the
# wedge's virtual apex in bins of DR whose edges sit at R_OFF + k DR, theta from the
# centreline in bins of DTHETA with |x| folded, the layer one mean diameter thick at each
# glass wall, ten time batches for the batch-means SE). At the end it writes massflow.csv,
# profile.csv (the project's CSV format, paper units) and summary.json.
#
# Grit (type 2) is never recycled nor sampled, as ours.
#
# Pure Python (no numpy), so LAMMPS's PYTHON package and the `lammps` module suffice.

import csv
import json
import math
import random
import time


def hopper_run(lmpptr):
    from lammps import lammps
    L = lammps(ptr=lmpptr)
    rng = random.Random(SEED)
    y_lo = -EXIT
    period = HEIGHT - y_lo
    y_apex = -0.5 * D0 / math.tan(TW)
    nt = int(round(TW / DTHETA))
    stats = {"recycled": 0, "retries": 0, "raised": 0}
    state = {"mass": 0.0}

    def atoms():
        n = L.extract_global("nlocal")
        return n, L.extract_atom("x"), L.extract_atom("v"), L.extract_atom("radius"), \
            L.extract_atom("rmass"), L.extract_atom("type")

    def recycle():
        n, x, _, r, m, typ = atoms()
        fallen = [i for i in range(n) if x[i][1] < y_lo and typ[i] == 1]
        if not fallen:
            return
        rmax = max(r[i] for i in range(n))
        for i in fallen:
            state["mass"] += m[i]
            x[i][1] += period
        floor = min(x[i][1] - r[i] for i in fallen) - rmax
        near = [j for j in range(n) if x[j][1] >= floor]
        for i in fallen:
            ri = r[i]
            xi = [x[i][0], x[i][1], x[i][2]]

            def hits(p):
                out = []
                for j in near:
                    if j == i:
                        continue
                    dx, dy, dz = p[0] - x[j][0], p[1] - x[j][1], p[2] - x[j][2]
                    if PERIODIC_Z:
                        dz -= B * round(dz / B)
                    rs = ri + r[j]
                    if dx * dx + dy * dy + dz * dz < rs * rs:
                        out.append(j)
                return out

            free = False
            for t in range(TRIES):
                xi[0] = FX0 + ri + rng.random() * max(FX1 - FX0 - 2 * ri, 0.0)
                xi[2] = FZ0 + ri + rng.random() * max(FZ1 - FZ0 - 2 * ri, 0.0)
                if not hits(xi):
                    free = True
                    stats["retries"] += t
                    break
            if not free:
                stats["retries"] += TRIES - 1
                stats["raised"] += 1
                while True:
                    hit = hits(xi)
                    if not hit:
                        break
                    def top(j):
                        dz = xi[2] - x[j][2]
                        if PERIODIC_Z:
                            dz -= B * round(dz / B)
                        h2 = (ri + r[j]) ** 2 - (xi[0] - x[j][0]) ** 2 - dz * dz
                        return x[j][1] + math.sqrt(max(h2, 0.0))
                    lift = max(top(j) for j in hit)
                    xi[1] = max(lift, xi[1]) + 1e-9 * ri
            x[i][0], x[i][1], x[i][2] = xi
        stats["recycled"] += len(fallen)

    acc = {}

    def sample(batch):
        n, x, v, _, _, typ = atoms()
        for i in range(n):
            if typ[i] != 1:
                continue
            px, py, pz = x[i][0], x[i][1], x[i][2]
            if py <= 0.0 or py > HEIGHT + DMEAN:
                continue
            if not (pz < DMEAN or pz > B - DMEAN):
                continue
            yy = py - y_apex
            xf = abs(px)
            rr = math.hypot(xf, yy)
            th = math.atan2(xf, yy)
            if th > TW or rr < R_OFF:
                continue
            ir = int((rr - R_OFF) / DR)
            it = int(th / DTHETA)
            if it >= nt:
                continue
            cxf = -v[i][0] if px < 0 else v[i][0]
            c_r = (cxf * xf + v[i][1] * yy) / rr
            c_t = (cxf * yy - v[i][1] * xf) / rr
            a = acc.setdefault((ir, it), [[0, 0.0, 0.0] for _ in range(NBATCH)])
            a[batch][0] += 1
            a[batch][1] += c_r
            a[batch][2] += c_t

    cur = [0]

    def advance_to(target):
        while cur[0] < target:
            k = min(CHUNK, target - cur[0])
            L.command("run %d post no" % k)
            recycle()
            cur[0] += k

    t0 = time.time()
    advance_to(WARM)
    end = WARM + MEAS
    next_s, next_b = WARM + SAMPLE, WARM + MBIN
    bins = []
    m0 = state["mass"]
    while cur[0] < end:
        advance_to(min(next_s, next_b, end))
        if cur[0] == next_s:
            sample(min(int((cur[0] - WARM) / MEAS * NBATCH), NBATCH - 1))
            next_s += SAMPLE
        if cur[0] == next_b:
            bins.append((state["mass"] - m0) * 1e3 / (MBIN * DT))
            m0 = state["mass"]
            next_b += MBIN
    wall = time.time() - t0

    mean = sum(bins) / len(bins)
    per = len(bins) // min(10, len(bins))
    means = [sum(bins[k * per:(k + 1) * per]) / per for k in range(min(10, len(bins)))]
    bm = sum(means) / len(means)
    se = math.sqrt(sum((q - bm) ** 2 for q in means) / ((len(means) - 1) * len(means))) \
        if len(means) > 1 else float("nan")
    with open("massflow.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "mass_flow_g_s", "window"])
        for k, q in enumerate(bins):
            w.writerow(["%.4f" % ((WARM + (k + 0.5) * MBIN) * DT), "%.3f" % q, "measure"])

    rows = {}
    for (ir, it), per_b in acc.items():
        n = sum(p[0] for p in per_b)
        if n < MIN_SAMPLES:
            continue
        mr = sum(p[1] for p in per_b) / n
        mt = sum(p[2] for p in per_b) / n
        bm_ = [(p[0], p[1] / p[0], p[2] / p[0]) for p in per_b if p[0] > 0]
        nb = len(bm_)
        if nb >= 3:
            vr = sum((k / n) ** 2 * (q - mr) ** 2 for k, q, _ in bm_)
            vt = sum((k / n) ** 2 * (q - mt) ** 2 for k, _, q in bm_)
            se_r, se_t = math.sqrt(vr * nb / (nb - 1)), math.sqrt(vt * nb / (nb - 1))
        else:
            se_r = se_t = float("nan")
        r_c = round((R_OFF + (ir + 0.5) * DR) * 100.0, 6)
        th_c = round(math.degrees((it + 0.5) * DTHETA), 6)
        rows[(r_c, th_c)] = (-mr * 100.0, se_r * 100.0, abs(mt) * 100.0, se_t * 100.0, n)
    per_r = {}
    for (r_c, th_c) in rows:
        per_r.setdefault(r_c, []).append(th_c)
    keep = sorted(k for k in rows if len(per_r[k[0]]) >= MIN_ANGLES)
    with open("profile.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["r_cm", "theta_deg", "vr_cm_s", "vr_se_cm_s", "vtheta_cm_s",
                    "vtheta_se_cm_s", "samples"])
        for k in keep:
            q = rows[k]
            w.writerow([k[0], k[1], "%.5f" % q[0], "%.5f" % q[1], "%.5f" % q[2],
                        "%.5f" % q[3], q[4]])
    summary = {"case": CASE, "mass_flow_g_s": mean, "mass_flow_se_g_s": se,
               "mass_flow_bins": len(bins), "profile_bins": len(keep),
               "recycled": stats["recycled"],
               "retries_per_bead": stats["retries"] / max(stats["recycled"], 1),
               "raised": stats["raised"], "atoms_end": L.get_natoms(), "wall_time_s": wall}
    with open("summary.json", "w") as f:
        json.dump(summary, f, indent=1)
    L.command('print "HOPPER mass_flow_g_s %.6g se %.3g bins %d profile_bins %d"'
              % (mean, se, len(bins), len(keep)))
