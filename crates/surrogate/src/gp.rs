//! Gaussian-process regression with known, per-observation noise.
//!
//! Why by hand: the GP crates at hand (egobox-gp, friedrich) take one noise level (a nugget)
//! for all observations, but a DEM case's noise is its own — a case measured twice as long
//! has half the variance of ṁ — and that is what must weigh the observations. What is
//! generic (Cholesky, the optimiser) comes from nalgebra and argmin.
//!
//! The model, on the unit cube u and standardised outputs z = (y − ȳ)/s:
//! z ~ GP(0, σ² k(u, u')) with k the Matérn-5/2 kernel of lengths ℓ_i, observed with noise
//! variance n_j/s² + τ² (n_j the observation's own, τ² a fitted nugget for the scatter the SEs
//! do not carry: a chaotic flow's case-to-case noise, the regridding). σ², ℓ and τ² maximise
//! the log marginal likelihood within bounds that keep the kernel sane on a few dozen points.

use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};
use serde::Serialize;

use crate::{Domain, Error, Observation};

/// Bounds of the hyperparameters, in natural logs: lengths from 0.05 to 5 box widths,
/// signal variance from 0.01 to 100 (outputs are standardised), nugget from 1e-6 to 1.
const LN_LEN: (f64, f64) = (-2.995_732_273_553_991, 1.609_437_912_434_100_3);
const LN_SIG2: (f64, f64) = (-4.605_170_185_988_091, 4.605_170_185_988_091);
const LN_NUG: (f64, f64) = (-13.815_510_557_964_274, 0.0);

/// The fitted hyperparameters.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Hyper {
    /// Correlation length per axis, in box widths.
    pub lengths: Vec<f64>,
    /// Signal variance, in units of the outputs' variance.
    pub signal_var: f64,
    /// The fitted nugget, in units of the outputs' variance.
    pub nugget: f64,
    /// Log marginal likelihood at the optimum (standardised outputs).
    pub log_marginal_likelihood: f64,
}

/// A fitted Gaussian process.
#[derive(Clone, Debug)]
pub struct Gp {
    domain: Domain,
    u: Vec<Vec<f64>>,
    /// The standardised noise of each observation (own + nugget).
    noise: Vec<f64>,
    z: DVector<f64>,
    chol: Cholesky<f64, Dyn>,
    alpha: DVector<f64>,
    mean: f64,
    scale: f64,
    hyper: Hyper,
}

fn matern52(a: &[f64], b: &[f64], lengths: &[f64]) -> f64 {
    let r2: f64 = a
        .iter()
        .zip(b)
        .zip(lengths)
        .map(|((x, y), l)| ((x - y) / l).powi(2))
        .sum();
    let s = (5.0 * r2).sqrt();
    (1.0 + s + 5.0 * r2 / 3.0) * (-s).exp()
}

fn covariance(u: &[Vec<f64>], noise: &[f64], lengths: &[f64], sig2: f64) -> DMatrix<f64> {
    let n = u.len();
    DMatrix::from_fn(n, n, |i, j| {
        sig2 * matern52(&u[i], &u[j], lengths) + if i == j { noise[i] } else { 0.0 }
    })
}

/// The negative log marginal likelihood of standardised outputs for log-hyperparameters
/// `p = [ln ℓ_1 … ln ℓ_d, ln σ², ln τ²]`; out of bounds it is clamped and penalised, so the
/// unconstrained simplex stays inside.
struct Likelihood<'a> {
    u: &'a [Vec<f64>],
    z: &'a DVector<f64>,
    own: &'a [f64],
}

impl Likelihood<'_> {
    fn split(p: &[f64]) -> (Vec<f64>, f64, f64, f64) {
        let d = p.len() - 2;
        let mut pen = 0.0;
        let mut clamp = |v: f64, (lo, hi): (f64, f64)| {
            let c = v.clamp(lo, hi);
            pen += (v - c).powi(2);
            c
        };
        let lengths: Vec<f64> = p[..d].iter().map(|v| clamp(*v, LN_LEN).exp()).collect();
        let sig2 = clamp(p[d], LN_SIG2).exp();
        let nug = clamp(p[d + 1], LN_NUG).exp();
        (lengths, sig2, nug, pen)
    }

    fn neg_lml(&self, p: &[f64]) -> f64 {
        let (lengths, sig2, nug, pen) = Self::split(p);
        let noise: Vec<f64> = self.own.iter().map(|n| n + nug).collect();
        match Cholesky::new(covariance(self.u, &noise, &lengths, sig2)) {
            Some(ch) => {
                let alpha = ch.solve(self.z);
                let logdet: f64 = ch.l_dirty().diagonal().iter().map(|v| v.ln()).sum();
                0.5 * self.z.dot(&alpha) + logdet + 1e3 * pen
            }
            None => 1e12,
        }
    }
}

impl CostFunction for Likelihood<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok(self.neg_lml(p))
    }
}

impl Gp {
    /// Fits a GP to `obs` (at least 3, finite, non-negative noise) over `domain`.
    pub fn fit(domain: &Domain, obs: &[Observation]) -> Result<Self, Error> {
        if obs.len() < 3 {
            return Err(Error::TooFew {
                what: "a Gaussian process",
                need: 3,
                got: obs.len(),
            });
        }
        for (i, o) in obs.iter().enumerate() {
            if o.x.len() != domain.dim() {
                return Err(Error::BadObservation {
                    index: i,
                    reason: format!("{} coordinates for {} axes", o.x.len(), domain.dim()),
                });
            }
            if !o.y.is_finite() || !(o.noise_var >= 0.0) || !o.noise_var.is_finite() {
                return Err(Error::BadObservation {
                    index: i,
                    reason: format!("value {} with noise variance {}", o.y, o.noise_var),
                });
            }
        }
        let n = obs.len() as f64;
        let mean = obs.iter().map(|o| o.y).sum::<f64>() / n;
        let var = obs.iter().map(|o| (o.y - mean).powi(2)).sum::<f64>() / n;
        let scale = if var > 0.0 { var.sqrt() } else { 1.0 };
        let u: Vec<Vec<f64>> = obs.iter().map(|o| domain.to_unit(&o.x)).collect();
        let z = DVector::from_iterator(obs.len(), obs.iter().map(|o| (o.y - mean) / scale));
        let own: Vec<f64> = obs.iter().map(|o| o.noise_var / (scale * scale)).collect();
        let d = domain.dim();
        let problem = Likelihood {
            u: &u,
            z: &z,
            own: &own,
        };
        // A few starts (short, middle and long lengths), each a Nelder–Mead run; the best
        // wins. Deterministic: fixed starts, fixed iteration cap.
        let mut best: Option<(f64, Vec<f64>)> = None;
        for ln_len in [-1.6, -0.7, 0.3] {
            let mut x0 = vec![ln_len; d];
            x0.push(0.0);
            x0.push(-6.0);
            let mut simplex = vec![x0.clone()];
            for k in 0..x0.len() {
                let mut v = x0.clone();
                v[k] += if k == d + 1 { 3.0 } else { 0.8 };
                simplex.push(v);
            }
            let solver = match NelderMead::new(simplex).with_sd_tolerance(1e-7) {
                Ok(s) => s,
                Err(_) => continue,
            };
            let run = Executor::new(
                Likelihood {
                    u: problem.u,
                    z: problem.z,
                    own: problem.own,
                },
                solver,
            )
            .configure(|s| s.max_iters(300))
            .run();
            if let Ok(res) = run {
                let st = res.state();
                if let Some(p) = st.best_param.clone() {
                    let c = st.best_cost;
                    if best.as_ref().is_none_or(|(bc, _)| c < *bc) {
                        best = Some((c, p));
                    }
                }
            }
        }
        let (cost, p) = best.ok_or(Error::NotPositiveDefinite)?;
        let (lengths, sig2, nug, _) = Likelihood::split(&p);
        let hyper = Hyper {
            lengths,
            signal_var: sig2,
            nugget: nug,
            log_marginal_likelihood: -cost - 0.5 * n * (2.0 * std::f64::consts::PI).ln(),
        };
        let noise: Vec<f64> = own.iter().map(|v| v + nug).collect();
        Self::assemble(domain.clone(), u, z, noise, mean, scale, hyper)
    }

    fn assemble(
        domain: Domain,
        u: Vec<Vec<f64>>,
        z: DVector<f64>,
        noise: Vec<f64>,
        mean: f64,
        scale: f64,
        hyper: Hyper,
    ) -> Result<Self, Error> {
        let k = covariance(&u, &noise, &hyper.lengths, hyper.signal_var);
        let chol = Cholesky::new(k).ok_or(Error::NotPositiveDefinite)?;
        let alpha = chol.solve(&z);
        Ok(Self {
            domain,
            u,
            z,
            noise,
            chol,
            alpha,
            mean,
            scale,
            hyper,
        })
    }

    pub fn hyper(&self) -> &Hyper {
        &self.hyper
    }

    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    pub fn len(&self) -> usize {
        self.u.len()
    }

    pub fn is_empty(&self) -> bool {
        self.u.is_empty()
    }

    /// Mean and variance of the latent function (not of a new noisy observation) at `x`, a
    /// point in the parameters' units.
    pub fn predict(&self, x: &[f64]) -> (f64, f64) {
        self.predict_unit(&self.domain.to_unit(x))
    }

    /// [`Gp::predict`] at a point of the unit cube.
    pub fn predict_unit(&self, u: &[f64]) -> (f64, f64) {
        let ks = DVector::from_iterator(
            self.u.len(),
            self.u
                .iter()
                .map(|ui| self.hyper.signal_var * matern52(ui, u, &self.hyper.lengths)),
        );
        let m = ks.dot(&self.alpha);
        let v = self.chol.l_dirty().solve_lower_triangular(&ks);
        let var = v.map_or(0.0, |v| (self.hyper.signal_var - v.norm_squared()).max(0.0));
        (self.mean + self.scale * m, self.scale * self.scale * var)
    }

    /// The same GP (hyperparameters kept) with one more observation at `u` (unit cube) of
    /// value `y` and no noise of its own: the kriging believer's fantasy of a pending case.
    pub fn with_fantasy(&self, u: &[f64], y: f64) -> Result<Self, Error> {
        let mut us = self.u.clone();
        us.push(u.to_vec());
        let mut z: Vec<f64> = self.z.iter().copied().collect();
        z.push((y - self.mean) / self.scale);
        let mut noise = self.noise.clone();
        noise.push(self.hyper.nugget);
        Self::assemble(
            self.domain.clone(),
            us,
            DVector::from_vec(z),
            noise,
            self.mean,
            self.scale,
            self.hyper.clone(),
        )
    }
}
