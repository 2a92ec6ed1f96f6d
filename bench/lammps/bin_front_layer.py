#!/usr/bin/env python3
"""Bin a LAMMPS run of in.case-hopper the way `hopper simulate` bins its own run, and compare.

Reads the glass-wall-layer dump (dump.TAG.front) and the log's "HOPPER" lines, and writes:
  - PROFILE_OUT: the front-layer field in the project's CSV format (r_cm, theta_deg, vr_cm_s,
    vr_se_cm_s, vtheta_cm_s, vtheta_se_cm_s, samples), binned as crates/hopper/src/measure.rs
    PolarSampler does: (r, theta) about the wedge's virtual apex, bins of dr = 0.2 cm whose
    edges sit at 0.05 cm + k dr, dtheta = 2 deg from the centreline (|x| folded), the layer one
    mean diameter thick at each glass wall, v_r towards the apex, ten time batches for the
    batch-means standard error, bins with at least 20 samples and radii with at least three
    angles;
  - on stdout, given OURS (the `hopper simulate` output directory of the same case): mass
    flow side by side, and v_r per bin over the preset's resolved r range (relative RMS and
    mean bias of ours against LAMMPS), then one JSON line with the summary.

Usage: bin_front_layer.py LOG DUMP RESULT_JSON PROFILE_OUT [OURS_DIR]
RESULT_JSON is our result.json for the case (geometry, schedule, resolved range).
"""

import csv
import json
import math
import sys


def read_log(path):
    start, m0, bins, atoms_end = None, 0.0, [], None
    for line in open(path):
        if not line.startswith("HOPPER"):
            continue
        f = line.split()
        if f[1] == "measure_start_step":
            start, m0 = int(f[2]), float(f[3])
        elif f[1] == "mass_bin":
            bins.append((int(f[2]), float(f[3])))
        elif f[1] == "atoms_end":
            atoms_end = int(f[2])
    if start is None or not bins:
        sys.exit(f"{path}: no HOPPER measure_start_step / mass_bin lines (did the run finish?)")
    return start, m0, bins, atoms_end


def frames(path):
    """Yields (step, rows) of a LAMMPS text dump with columns id radius x y z vx vy."""
    with open(path) as f:
        while True:
            line = f.readline()
            if not line:
                return
            if not line.startswith("ITEM: TIMESTEP"):
                continue
            step = int(f.readline())
            f.readline()  # ITEM: NUMBER OF ATOMS
            n = int(f.readline())
            for _ in range(4):  # box bounds
                f.readline()
            cols = f.readline().split()[2:]
            idx = {c: k for k, c in enumerate(cols)}
            rows = []
            for _ in range(n):
                v = f.readline().split()
                rows.append(tuple(float(v[idx[c]]) for c in ("radius", "x", "y", "z", "vx", "vy")))
            yield step, rows


def batch_se(values, nbatch=10):
    """Standard error of the mean by batch means, as hopper's steady_stats."""
    n = len(values)
    size = n // nbatch
    if size == 0:
        return float("nan")
    means = [sum(values[b * size:(b + 1) * size]) / size for b in range(nbatch)]
    m = sum(means) / nbatch
    var = sum((x - m) ** 2 for x in means) / (nbatch - 1)
    return math.sqrt(var / nbatch)


def main():
    if len(sys.argv) not in (5, 6):
        sys.exit(__doc__)
    log, dump, result_json, profile_out = sys.argv[1:5]
    ours = sys.argv[5] if len(sys.argv) == 6 else None
    res = json.load(open(result_json))
    spec = res["spec"]
    dt = res["dt_s"]
    d0 = spec["d0_cm"] * 1e-2
    b = spec["b_cm"] * 1e-2
    tw = math.radians(spec["theta_w_deg"])
    height = spec["height_cm"] * 1e-2
    d_mean = spec["d_mean_mm"] * 1e-3
    y_apex = -0.5 * d0 / math.tan(tw)
    meas_steps = round(spec["measure_s"] / dt)
    bin_steps = round(spec["massflow_bin_s"] / dt)
    dr, r_off, dth, nbatch = 0.002, 0.0005, math.radians(2.0), 10
    nt = round(tw / dth)

    start, m0, mbins, atoms_end = read_log(log)
    # ṁ per bin (g/s) from the cumulative mass recycled (kg) at the end of each bin.
    prev, mdot = m0, []
    for _, m in mbins:
        mdot.append((m - prev) * 1e3 / (bin_steps * dt))
        prev = m
    m_mean = sum(mdot) / len(mdot)
    m_se = batch_se(mdot)

    acc = {}  # (ir, it) -> per batch [n, s_r, s_t]
    nframes = 0
    for step, rows in frames(dump):
        if step <= start:
            continue
        nframes += 1
        batch = min(int((step - start) / meas_steps * nbatch), nbatch - 1)
        for (r_i, x, y, z, vx, vy) in rows:
            if y <= 0.0 or y > height + d_mean:
                continue
            if not (z < d_mean or z > b - d_mean):
                continue
            yy = y - y_apex
            xf = abs(x)
            r = math.hypot(xf, yy)
            th = math.atan2(xf, yy)
            if th > tw:
                continue
            ir = int((r - r_off) / dr)
            it = int(th / dth)
            if r < r_off or it >= nt:
                continue
            cxf = -vx if x < 0 else vx
            c_r = (cxf * xf + vy * yy) / r
            c_t = (cxf * yy - vy * xf) / r
            a = acc.setdefault((ir, it), [[0, 0.0, 0.0] for _ in range(nbatch)])
            a[batch][0] += 1
            a[batch][1] += c_r
            a[batch][2] += c_t
    bins = {}
    for (ir, it), per in acc.items():
        n = sum(p[0] for p in per)
        if n < 20:
            continue
        mr = sum(p[1] for p in per) / n
        mt = sum(p[2] for p in per) / n
        bm = [(p[0], p[1] / p[0], p[2] / p[0]) for p in per if p[0] > 0]
        nb = len(bm)
        if nb >= 3:
            vr = sum((k / n) ** 2 * (r - mr) ** 2 for k, r, _ in bm)
            vt = sum((k / n) ** 2 * (t - mt) ** 2 for k, _, t in bm)
            se_r, se_t = math.sqrt(vr * nb / (nb - 1)), math.sqrt(vt * nb / (nb - 1))
        else:
            se_r = se_t = float("nan")
        r_c = round((r_off + (ir + 0.5) * dr) * 100.0, 6)
        th_c = round(math.degrees((it + 0.5) * dth), 6)
        bins[(r_c, th_c)] = (-mr * 100.0, se_r * 100.0, abs(mt) * 100.0, se_t * 100.0, n)
    # Radii with fewer than three angles are left out (as ours).
    per_r = {}
    for (r_c, th_c) in bins:
        per_r.setdefault(r_c, []).append(th_c)
    keep = {k: v for k, v in bins.items() if len(per_r[k[0]]) >= 3}
    with open(profile_out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["r_cm", "theta_deg", "vr_cm_s", "vr_se_cm_s", "vtheta_cm_s",
                    "vtheta_se_cm_s", "samples"])
        for (r_c, th_c) in sorted(keep):
            v = keep[(r_c, th_c)]
            w.writerow([r_c, th_c, f"{v[0]:.5f}", f"{v[1]:.5f}", f"{v[2]:.5f}", f"{v[3]:.5f}", v[4]])
    print(f"LAMMPS: {nframes} frames, {len(keep)} bins, atoms at the end {atoms_end}; "
          f"profile written to {profile_out}")
    summary = {"lammps_mass_flow_g_s": round(m_mean, 2), "lammps_mass_flow_se_g_s": round(m_se, 2)}
    if ours:
        o = json.load(open(f"{ours}/result.json"))
        lo, hi = o["resolved_r_cm"]
        mine = {}
        for row in csv.DictReader(open(f"{ours}/profile.csv")):
            mine[(round(float(row["r_cm"]), 6), round(float(row["theta_deg"]), 6))] = (
                float(row["vr_cm_s"]), float(row["vr_se_cm_s"]))
        m_o, se_o = o["mass_flow_g_s"], o["mass_flow_se_g_s"]
        dm = (m_o - m_mean) / m_mean
        print(f"mass flow (g/s): hopper {m_o:.1f} ± {se_o:.1f}   LAMMPS {m_mean:.1f} ± {m_se:.1f}"
              f"   difference {100 * dm:+.2f} %")
        common = sorted(k for k in keep if k in mine and lo <= k[0] <= hi)
        if not common:
            sys.exit(f"no common bins in r = [{lo}, {hi}] cm")
        print(f"v_r per bin over r = [{lo}, {hi}] cm ({len(common)} bins): "
              "r_cm theta_deg hopper LAMMPS rel")
        rel = []
        for k in common:
            vo, vl = mine[k][0], keep[k][0]
            rel.append((vo - vl) / vl)
            print(f"  {k[0]:6.2f} {k[1]:5.1f} {vo:8.2f} {vl:8.2f} {100 * rel[-1]:+6.2f} %")
        rms = math.sqrt(sum(x * x for x in rel) / len(rel))
        bias = sum(rel) / len(rel)
        # How much of that the two runs' own sampling noise explains.
        noise = math.sqrt(sum((mine[k][1] ** 2 + keep[k][1] ** 2) / keep[k][0] ** 2
                              for k in common) / len(common))
        print(f"v_r relative RMS {100 * rms:.2f} %, mean bias {100 * bias:+.2f} % "
              f"(sampling noise of the two runs alone: {100 * noise:.2f} % RMS)")
        summary.update({
            "hopper_mass_flow_g_s": round(m_o, 2), "hopper_mass_flow_se_g_s": round(se_o, 2),
            "mass_flow_rel_diff": round(dm, 4), "r_range_cm": [lo, hi], "bins": len(common),
            "vr_rel_rms": round(rms, 4), "vr_rel_bias": round(bias, 4),
            "vr_rel_noise_rms": round(noise, 4),
        })
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
