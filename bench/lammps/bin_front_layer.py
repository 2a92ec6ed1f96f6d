#!/usr/bin/env python3
"""Bin a LAMMPS run of in.case-hopper the way `hopper simulate` bins its own run, and compare.

Reads the glass-wall-layer dump (dump.TAG.front) and the log's "HOPPER" lines, and writes:
  - PROFILE_OUT: the front-layer field in the project's CSV format (r_cm, theta_deg, vr_cm_s,
    vr_se_cm_s, vtheta_cm_s, vtheta_se_cm_s, samples), binned as crates/hopper/src/measure.rs
    PolarSampler does: (r, theta) about the wedge's virtual apex, bins of dr = 0.2 cm whose
    edges sit at 0.05 cm + k dr, dtheta = 2 deg from the centreline (|x| folded), the layer one
    mean diameter thick at each glass wall, v_r towards the apex, ten time batches for the
    batch-means standard error, bins with at least 20 samples and radii with at least three
    angles; --dr-cm, --r-first-cm (the centre of the first r bin; bins centred at
    r_first + k dr, k >= 0), --dtheta-deg (bins centred at (j + 1/2) dtheta up to theta_w) and
    --min-angles set another grid and rule (a foreign grid, offset from ours);
  - on stdout, given OURS (the `hopper simulate` output directory of the same case) and our
    grid: mass flow side by side, and v_r per bin over the preset's resolved r range
    (relative RMS and mean bias of ours against LAMMPS), then one JSON line with the summary
    (also written to --summary FILE).

Usage: bin_front_layer.py LOG DUMP RESULT_JSON PROFILE_OUT [OURS_DIR] [--dr-cm 0.2]
         [--r-first-cm 0.15] [--dtheta-deg 2] [--min-angles 3] [--summary FILE] [--wall-s S]
RESULT_JSON is our result.json for the case (geometry, resolved range); the measuring window
is read from the log (its first and last mass-flow bins).
"""

import argparse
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


CONTACT_CMDS = ("pair_style", "pair_coeff", "fix         wR", "fix         wL", "fix         glass")


def read_lammps_setup(path):
    """The LAMMPS version (the log's first line) and the contact commands as LAMMPS ran
    them (the echoed lines with every variable substituted)."""
    version, cmds = None, {}
    for line in open(path):
        line = line.rstrip("\n")
        if version is None and line.startswith("LAMMPS ("):
            version = line[len("LAMMPS ("):].rstrip(")")
        if line.startswith(CONTACT_CMDS) and "$" not in line:
            key = " ".join(line.split()[:2]) if line.startswith("fix") else line.split()[0]
            cmds[key] = " ".join(line.split())
    return version, list(cmds.values())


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
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log")
    ap.add_argument("dump")
    ap.add_argument("result_json")
    ap.add_argument("profile_out")
    ap.add_argument("ours", nargs="?")
    ap.add_argument("--dr-cm", type=float, default=0.2, help="r bin width (cm)")
    ap.add_argument("--r-first-cm", type=float, default=0.15,
                    help="centre of the first r bin (cm); bins at r_first + k dr")
    ap.add_argument("--dtheta-deg", type=float, default=2.0, help="theta bin width (deg)")
    ap.add_argument("--min-angles", type=int, default=3,
                    help="radii with fewer kept angles are left out")
    ap.add_argument("--summary", help="also write the summary JSON here")
    ap.add_argument("--wall-s", type=float, help="LAMMPS wall time (s), for the summary")
    opt = ap.parse_args()
    log, dump, result_json, profile_out = opt.log, opt.dump, opt.result_json, opt.profile_out
    ours = opt.ours
    res = json.load(open(result_json))
    spec = res["spec"]
    dt = res["dt_s"]
    d0 = spec["d0_cm"] * 1e-2
    b = spec["b_cm"] * 1e-2
    tw = math.radians(spec["theta_w_deg"])
    height = spec["height_cm"] * 1e-2
    d_mean = spec["d_mean_mm"] * 1e-3
    y_apex = -0.5 * d0 / math.tan(tw)
    dr, dth, nbatch = opt.dr_cm * 1e-2, math.radians(opt.dtheta_deg), 10
    r_off = opt.r_first_cm * 1e-2 - 0.5 * dr  # the lower edge of the first r bin
    if r_off < 0:
        sys.exit(f"--r-first-cm {opt.r_first_cm} is less than half a bin (--dr-cm {opt.dr_cm})")
    nt = round(tw / dth)
    if abs(nt * dth - tw) > 1e-9:
        sys.exit(f"--dtheta-deg {opt.dtheta_deg} does not divide theta_w = {spec['theta_w_deg']} deg")
    ours_grid = abs(opt.dr_cm - 0.2) < 1e-12 and abs(opt.r_first_cm - 0.15) < 1e-12 and \
        abs(opt.dtheta_deg - 2.0) < 1e-12

    start, m0, mbins, atoms_end = read_log(log)
    # The measuring window and the mass-flow bins, as LAMMPS ran them.
    meas_steps = mbins[-1][0] - start
    bin_steps = meas_steps // len(mbins)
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
    # Radii with fewer than three angles are left out (as ours; --min-angles).
    per_r = {}
    for (r_c, th_c) in bins:
        per_r.setdefault(r_c, []).append(th_c)
    keep = {k: v for k, v in bins.items() if len(per_r[k[0]]) >= opt.min_angles}
    few = sorted(r for r, th in per_r.items() if len(th) < 3 and len(th) >= opt.min_angles)
    with open(profile_out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["r_cm", "theta_deg", "vr_cm_s", "vr_se_cm_s", "vtheta_cm_s",
                    "vtheta_se_cm_s", "samples"])
        for (r_c, th_c) in sorted(keep):
            v = keep[(r_c, th_c)]
            w.writerow([r_c, th_c, f"{v[0]:.5f}", f"{v[1]:.5f}", f"{v[2]:.5f}", f"{v[3]:.5f}", v[4]])
    radii = sorted({k[0] for k in keep})
    print(f"LAMMPS: {nframes} frames, {len(keep)} bins at {len(radii)} radii"
          f"{f' (r = {radii[0]}-{radii[-1]} cm)' if radii else ''}, atoms at the end "
          f"{atoms_end}; grid dr = {opt.dr_cm} cm from {opt.r_first_cm} cm, dtheta = "
          f"{opt.dtheta_deg} deg; profile written to {profile_out}")
    print(f"radii keeping fewer than 3 angles: {len(few)}"
          f"{' (' + ', '.join(f'{r} cm: {len(per_r[r])}' for r in few) + ')' if few else ''}"
          f"{'' if opt.min_angles < 3 else ' (left out)'}")
    version, cmds = read_lammps_setup(log)
    summary = {"lammps_mass_flow_g_s": round(m_mean, 2),
               "lammps_mass_flow_se_g_s": None if math.isnan(m_se) else round(m_se, 2),
               "mass_flow_bins": len(mdot), "measure_steps": meas_steps, "frames": nframes,
               "atoms_end": atoms_end, "bins": len(keep), "radii": len(radii),
               "r_range_cm": [radii[0], radii[-1]] if radii else None,
               "radii_fewer_than_3_angles": len(few),
               "grid": {"dr_cm": opt.dr_cm, "r_first_cm": opt.r_first_cm,
                        "dtheta_deg": opt.dtheta_deg, "theta_w_deg": spec["theta_w_deg"],
                        "min_samples": 20, "min_angles": opt.min_angles, "batches": nbatch},
               "lammps_version": version, "lammps_contact_commands": cmds}
    if opt.wall_s is not None:
        summary["lammps_wall_s"] = opt.wall_s
    if ours and not ours_grid:
        print("(not our grid: no per-bin comparison with OURS)")
        ours = None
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
    if opt.summary:
        with open(opt.summary, "w") as f:
            json.dump(summary, f, indent=1)
            f.write("\n")


if __name__ == "__main__":
    main()
