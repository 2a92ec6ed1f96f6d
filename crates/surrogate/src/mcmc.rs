//! The affine-invariant ensemble sampler (Goodman & Weare 2010, the stretch move): walkers
//! propose along the line to another walker, so a posterior stretched along a trade-off (the
//! μg–μp ridge) is sampled as easily as a round one, with one tuning constant (a = 2).
//! Walkers are updated one after another (each against the current others), which keeps the
//! chain a function of the seed alone.

use rand::Rng;

/// Runs `steps` sweeps of the ensemble from `init` (one point per walker, at least 3 and of
/// finite density) and returns the points after `burn` sweeps, walker after walker per sweep,
/// with the fraction of proposals accepted.
pub(crate) fn stretch<R: Rng>(
    log_p: impl Fn(&[f64]) -> f64,
    init: Vec<Vec<f64>>,
    steps: usize,
    burn: usize,
    rng: &mut R,
) -> (Vec<Vec<f64>>, f64) {
    const A: f64 = 2.0;
    let w = init.len();
    let dim = init.first().map_or(0, Vec::len);
    let mut pos = init;
    let mut lp: Vec<f64> = pos.iter().map(|x| log_p(x)).collect();
    let mut out = Vec::with_capacity(steps.saturating_sub(burn) * w);
    let (mut accepted, mut proposed) = (0usize, 0usize);
    for step in 0..steps {
        for k in 0..w {
            let mut j = rng.gen_range(0..w - 1);
            if j >= k {
                j += 1;
            }
            // z ~ g(z) ∝ 1/√z on [1/a, a].
            let z = ((A - 1.0) * rng.gen::<f64>() + 1.0).powi(2) / A;
            let y: Vec<f64> = (0..dim)
                .map(|i| pos[j][i] + z * (pos[k][i] - pos[j][i]))
                .collect();
            let ly = log_p(&y);
            let log_accept = (dim as f64 - 1.0) * z.ln() + ly - lp[k];
            proposed += 1;
            if ly.is_finite() && rng.gen::<f64>().ln() < log_accept {
                pos[k] = y;
                lp[k] = ly;
                accepted += 1;
            }
            if step >= burn {
                out.push(pos[k].clone());
            }
        }
    }
    (out, accepted as f64 / proposed.max(1) as f64)
}
