#!/usr/bin/env python3
"""Case-by-case comparison of two calibration databases of the same grid (e.g. cold full-length
vs warm-started adaptive): ṁ difference in units of the combined SE, and the front-layer field
compared with `hopper compare` (χ²/dof with both SEs) over the preset's resolved range.
usage: compare_dbs.py REF.db[,REF2.db…] NEW.db HOPPER_BIN R_MIN R_MAX
(several reference databases, comma-separated, are read as one: e.g. cold runs of a few cases
made as separate jobs)"""
import json, math, os, sqlite3, subprocess, sys, tempfile

ref, new, hopper, rmin, rmax = sys.argv[1:6]

def cases(db):
    c = sqlite3.connect(db)
    out = {}
    for spec, m, se, prof, res in c.execute(
            "select spec_json, mass_flow_g_s, mass_flow_se_g_s, profile_csv, result_json from cases where state='done'"):
        s = json.loads(spec)
        r = json.loads(res)
        out[(s['mu_g'], s['mu_p'], s['mu_w'])] = (m, se, prof, r)
    return out

a = {k: v for db in ref.split(',') for k, v in cases(db).items()}
b = cases(new)
tmp = tempfile.mkdtemp()
zs, chis, steps_a, steps_b, wall_a, wall_b = [], [], 0, 0, 0.0, 0.0
print(f"{'mu_g':>5} {'mu_p':>4} {'mu_w':>4} | {'ref g/s':>13} | {'new g/s':>13} | {'z':>5} | field chi2/dof  mean|rel|")
for k in sorted(set(a) & set(b)):
    (ma, sa, pa, ra), (mb, sb, pb, rb) = a[k], b[k]
    z = (mb - ma) / math.hypot(sa, sb)
    fa, fb = os.path.join(tmp, 'a.csv'), os.path.join(tmp, 'b.csv')
    open(fa, 'w').write(pa); open(fb, 'w').write(pb)
    cmp = json.loads(subprocess.run([hopper, 'compare', fa, fb, '--json', '--r-min-cm', rmin, '--r-max-cm', rmax],
                                    capture_output=True, text=True, check=True).stdout)
    zs.append(z); chis.append(cmp['chi2_per_dof'])
    steps_a += ra['steps']; steps_b += rb['steps']; wall_a += ra['wall_time_s']; wall_b += rb['wall_time_s']
    print(f"{k[0]:5.2f} {k[1]:4.1f} {k[2]:4.1f} | {ma:7.1f} ± {sa:4.2f} | {mb:7.1f} ± {sb:4.2f} | {z:+5.2f} | {cmp['chi2_per_dof']:6.2f}  {100*cmp['mean_abs_rel_err']:5.2f} %")
n = len(zs)
mz = sum(zs) / n
sdz = math.sqrt(sum((z - mz) ** 2 for z in zs) / (n - 1))
print(f"{n} cases: z mean {mz:+.2f} (SE {sdz/math.sqrt(n):.2f}), sd {sdz:.2f}, |z|>2: {sum(abs(z)>2 for z in zs)}; "
      f"field chi2/dof median {sorted(chis)[n//2]:.2f}, mean {sum(chis)/n:.2f}")
print(f"steps: ref {steps_a}, new {steps_b} ({steps_b/steps_a:.3f}); summed case wall: ref {wall_a:.0f} s, new {wall_b:.0f} s ({wall_b/wall_a:.3f})")
rel = [(b[k][0] - a[k][0]) / a[k][0] for k in sorted(set(a) & set(b))]
print(f"mean relative ṁ difference new − ref: {100*sum(rel)/n:+.2f} % (sd {100*math.sqrt(sum((x-sum(rel)/n)**2 for x in rel)/(n-1)):.2f} %)")
