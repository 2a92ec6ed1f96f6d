#!/usr/bin/env python3
"""The paper's table again (issue 19): from `hopper calibrate --refine N --json` output, which
grid sets fall inside the ṁ tolerance and inside the posterior's 95 % region, beside the
paper's four near-degenerate sets, and the refined optimum with its intervals.

    hopper calibrate --refine 6 --json > run.json && python3 bench/refine/paper_table.py run.json
"""
import json
import sys

PAPER_FOUR = {(0.10, 0.5, 0.5), (0.10, 0.5, 0.6), (0.10, 0.6, 0.4), (0.15, 0.4, 0.4)}
PAPER_BEST = (0.15, 0.4, 0.4)


def key(e):
    return tuple(round(float(e[k]), 4) for k in ("mu_g", "mu_p", "mu_w"))


def main(path):
    doc = json.load(open(path))
    ranking, post = doc["ranking"], doc.get("posterior")
    inside = set()
    if post:
        for c in post["cases"]:
            if c["inside_95"]:
                p = c["params"]
                inside.add(tuple(round(float(p[k]), 4) for k in ("mu_g", "mu_p", "mu_w")))
    print(f"measured ṁ {ranking['measured_mass_flow_g_s']} g/s, tolerance "
          f"{100 * ranking['mass_flow_tolerance']:.0f} %")
    print("| μg, μp, μw | round | ṁ (g/s) | Δṁ (%) | in ṁ tolerance | χ²/dof | rank | in 95 % region | paper |")
    print("|---|---|---|---|---|---|---|---|---|")
    for e in sorted(ranking["entries"], key=lambda e: (e["rank"] is None, e["rank"] or 0)):
        k = key(e)
        paper = "best" if k == PAPER_BEST else ("one of four" if k in PAPER_FOUR else "")
        tol = e.get("within_tolerance")
        if not (tol or k in inside or paper or e.get("refined") or (e["rank"] or 99) <= 5):
            continue
        chi = e.get("chi2_per_dof")
        print(f"| {k[0]:.4g}, {k[1]:.4g}, {k[2]:.4g} | {e.get('round', 0)} | "
              f"{e['mass_flow_g_s']:.1f} | {100 * e['mass_flow_rel_err']:+.1f} | "
              f"{'yes' if tol else 'no'} | {chi:.2f} | {e['rank']} | "
              f"{'yes' if k in inside else 'no'} | {paper} |" if chi is not None else
              f"| {k} | {e.get('round', 0)} | - | - | - | - | {e['rank']} | - | {paper} |")
    grid_tol = {key(e) for e in ranking["entries"] if e.get("within_tolerance") and not e.get("refined")}
    print(f"\ngrid sets within the ṁ tolerance: {len(grid_tol)}; of the paper's four: "
          f"{len(grid_tol & PAPER_FOUR)}; grid sets inside the 95 % region: "
          f"{post['grid_cases_inside_95'] if post else '-'}")
    if post:
        print("\nposterior (median, 68 %, 95 %):")
        for m in post["posterior"]["marginals"]:
            print(f"  {m['name']}: {m['median']:.4f}  [{m['ci68'][0]:.4f}, {m['ci68'][1]:.4f}]"
                  f"  [{m['ci95'][0]:.4f}, {m['ci95'][1]:.4f}]  (box {m['prior']})")
        print("directions:")
        for d in post["posterior"]["directions"]:
            print(f"  {d['label']}: {d['verdict']} ({d['sd_ratio']:.2f})")
        print("correlations:", [[round(x, 2) for x in r] for r in post["posterior"]["correlation"]])
        best = post.get("best")
        if best:
            print(f"best case (refined optimum): {key(best)}, round {best.get('round', 0)}, "
                  f"ṁ {best['mass_flow_g_s']:.1f} g/s, χ²/dof {best.get('chi2_per_dof')}")
        print("MAP:", [round(x, 4) for x in post["posterior"]["map"]])
    end = ranking.get("refinement")
    if end:
        print(f"refinement: {end}")


if __name__ == "__main__":
    main(sys.argv[1])
