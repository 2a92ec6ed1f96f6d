//! Pair contacts with the extensions on (rolling resistance, adhesion): one contact at a
//! time through [`hooke_history`], added to the bodies in the order the batched kernel adds
//! its own.

use super::*;

/// The entries `range` of row `i` with the extensions on: eq 3.1 with rolling resistance and
/// adhesion ([`hooke_history`]) for each pair in overlap, the history of pairs apart reset.
/// The force is added to both bodies (to `j` only if it is mobile) contact by contact, in the
/// order [`scatter`] adds the batched ones, so that with the extensions on but of no effect
/// this path gives the plain path's numbers exactly.
#[inline(always)]
pub(super) fn row(
    k: &Kernel<'_>,
    i: usize,
    range: std::ops::Range<usize>,
    out: &mut Out<'_>,
    s: &mut PassStats,
) {
    let bi = k.bodies[i];
    let si = k.spheres[i];
    let cfg = k.cfg;
    let law = Law::new(&cfg.law, cfg.dt);
    let (rolling, adhesion) = (cfg.rolling, cfg.adhesion);
    for e in range {
        let j = k.js[e] as usize;
        let (bj, sj) = (&k.bodies[j], &k.spheres[j]);
        let mut d = si.x - sj.x;
        k.image.apply(&mut d);
        let rsum = si.r + sj.r;
        let dist2 = d.norm_squared();
        let local = e - out.entry_base;
        let shear = &mut out.shear[local];
        if dist2 >= rsum * rsum {
            if *shear != Vec3::zeros() {
                *shear = Vec3::zeros();
            }
            if k.has_roll_hist {
                out.roll[local] = Vec3::zeros();
            }
            continue;
        }
        let dist = dist2.sqrt();
        let inv_dist = 1.0 / dist;
        let delta = rsum - dist;
        let (i_roll, inv_i_sum) = if rolling.is_on() {
            (
                roll_inertia(bi.im, bi.ii, si.r, bj.im, bj.ii, sj.r),
                bi.ii + bj.ii,
            )
        } else {
            (0.0, 0.0)
        };
        let input = ContactInput {
            touch: Touch {
                n: (d * inv_dist).into(),
                delta,
                v: (bi.v - bj.v).into(),
                arm: (si.r * bi.w + sj.r * bj.w).into(),
                m_eff: 1.0 / (bi.im + bj.im),
                mu: cfg.friction.for_pair(bi.im, bj.im),
            },
            w_rel: bi.w - bj.w,
            r_eff: si.r * sj.r / rsum,
            i_roll,
            inv_i_sum,
        };
        let roll = if k.has_roll_hist {
            Some(&mut out.roll[local])
        } else {
            None
        };
        let c = hooke_history(&input, &law, &rolling, &adhesion, shear, roll);
        s.contacts += 1;
        s.max_overlap_over_d = s.max_overlap_over_d.max(delta / rsum);
        let a = &mut out.acc[i - out.acc_base];
        a.f += c.force;
        a.t -= si.r * c.n_cross_ft;
        a.t += c.m_roll;
        if bj.im != 0.0 {
            let a = &mut out.acc[j - out.acc_base];
            a.f -= c.force;
            a.t -= sj.r * c.n_cross_ft;
            a.t -= c.m_roll;
        }
    }
}

/// Reduced rolling inertia 1/(1/I'_i + 1/I'_j) with I' = I + m r² (a fixed body counts as
/// infinitely heavy).
#[inline(always)]
pub(super) fn roll_inertia(imi: f64, iii: f64, ri: f64, imj: f64, iij: f64, rj: f64) -> f64 {
    let inv = |im: f64, ii: f64, r: f64| {
        if im == 0.0 {
            0.0
        } else {
            1.0 / (1.0 / ii + r * r / im)
        }
    };
    1.0 / (inv(imi, iii, ri) + inv(imj, iij, rj))
}
