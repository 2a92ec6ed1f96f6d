//! The posterior over a job's parameters given the measured ṁ and field, through the
//! surrogates (no DEM in the loop).
//!
//! Prior: uniform on the job's box. Likelihood, two independent parts:
//! - ṁ: the measured rate is the model's with a Gaussian error of relative SD
//!   `mass_rel_sd` (default half the ranking tolerance, so the tolerance band is ≈ 95 %),
//!   widened by the surrogate's own variance there:
//!   ln L_ṁ = −½ e(x)² / (σ² + v_e(x)) − ½ ln(σ² + v_e(x)).
//! - field: the bins' Gaussian errors give ln L_f = −½ χ²(x) = −½ N · (χ²/dof)(x), with
//!   χ²/dof from the field GP (of its log) and N the bins compared. The bins' errors carry
//!   the measurement's and the model's noise but not the model's shortcomings, so the best
//!   case's χ²/dof is usually above 1; the errors are scaled up until it is 1 (the Birge
//!   ratio, `birge` = max(1, best χ²/dof)), which widens the posterior instead of letting a
//!   known misfit pin it.

use nalgebra::{DMatrix, SymmetricEigen};
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::{halton, Domain, Gp};

/// The likelihood's constants.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Likelihood {
    /// Relative SD of the measured ṁ.
    pub mass_rel_sd: f64,
    /// Bins in the field comparison (N).
    pub n_bins: f64,
    /// The factor χ² is divided by (≥ 1).
    pub birge: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SamplerOptions {
    pub walkers: usize,
    pub steps: usize,
    pub burn: usize,
    pub seed: u64,
}

impl Default for SamplerOptions {
    fn default() -> Self {
        Self {
            walkers: 32,
            steps: 2500,
            burn: 700,
            seed: 1,
        }
    }
}

/// One parameter's marginal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Marginal {
    pub name: String,
    pub mean: f64,
    pub sd: f64,
    pub median: f64,
    /// The central 68 % and 95 % credible intervals.
    pub ci68: (f64, f64),
    pub ci95: (f64, f64),
    /// The box (the prior).
    pub prior: (f64, f64),
}

/// One principal direction of the posterior (on the box scaled to the unit cube).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Direction {
    /// Unit vector on the unit cube, one component per parameter; its largest component is
    /// positive.
    pub vector: Vec<f64>,
    /// "+0.71 mu_g − 0.70 mu_p", components below 0.1 left out.
    pub label: String,
    /// Posterior SD along it over the prior's (1/√12 for a uniform box).
    pub sd_ratio: f64,
    /// `pinned` (< 0.2), `weakly pinned` (< 0.5) or `not pinned`.
    pub verdict: String,
}

/// The posterior's summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Posterior {
    pub marginals: Vec<Marginal>,
    /// Correlation matrix, in the order of `marginals`.
    pub correlation: Vec<Vec<f64>>,
    /// Principal directions, least pinned first.
    pub directions: Vec<Direction>,
    /// The sample of highest density (the maximum a posteriori, as sampled).
    pub map: Vec<f64>,
    /// The log density above which 95 % of the samples lie: a point is inside the 95 %
    /// region when its log density reaches this.
    pub log_density_95: f64,
    pub acceptance: f64,
    pub n_samples: usize,
    /// Up to 2000 samples, evenly thinned, in the parameters' units (for the corner plot).
    pub samples: Vec<Vec<f64>>,
    pub likelihood: Likelihood,
}

/// The posterior's log density (unnormalised) at `u` on the unit cube: −∞ outside it.
pub fn log_density(mass: &Gp, field: Option<&Gp>, lik: &Likelihood, u: &[f64]) -> f64 {
    if u.iter().any(|v| !(0.0..=1.0).contains(v)) {
        return f64::NEG_INFINITY;
    }
    let (e, ve) = mass.predict_unit(u);
    let s2 = lik.mass_rel_sd.powi(2) + ve;
    let mut lp = -0.5 * e * e / s2 - 0.5 * s2.ln();
    if let Some(f) = field {
        let (lf, _) = f.predict_unit(u);
        lp -= 0.5 * lik.n_bins * lf.exp() / lik.birge;
    }
    lp
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos.fract());
    let j = (i + 1).min(sorted.len() - 1);
    sorted[i] * (1.0 - f) + sorted[j] * f
}

fn label(v: &[f64], names: &[String]) -> String {
    let mut s = String::new();
    for (c, n) in v.iter().zip(names) {
        if c.abs() < 0.1 {
            continue;
        }
        let sign = if c < &0.0 { "−" } else { "+" };
        if s.is_empty() {
            s.push_str(&format!("{sign}{:.2} {n}", c.abs()));
        } else {
            s.push_str(&format!(" {sign} {:.2} {n}", c.abs()));
        }
    }
    s
}

/// Samples the posterior and summarises it.
pub fn posterior(
    domain: &Domain,
    mass: &Gp,
    field: Option<&Gp>,
    lik: &Likelihood,
    opts: &SamplerOptions,
) -> Posterior {
    let d = domain.dim();
    let lp = |u: &[f64]| log_density(mass, field, lik, u);
    // Start the walkers at the densest points of a Halton set, so burn-in is short and no
    // walker starts stranded in a region of negligible density.
    let mut start: Vec<(f64, Vec<f64>)> = halton(400 * d, d)
        .into_iter()
        .map(|u| (lp(&u), u))
        .collect();
    start.sort_by(|a, b| b.0.total_cmp(&a.0));
    let walkers = opts.walkers.max(2 * d + 2);
    let init: Vec<Vec<f64>> = start.into_iter().take(walkers).map(|(_, u)| u).collect();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(opts.seed);
    let (chain, acceptance) = crate::mcmc::stretch(lp, init, opts.steps, opts.burn, &mut rng);
    summarise(domain, &chain, acceptance, |u| lp(u), lik.clone())
}

fn summarise(
    domain: &Domain,
    chain_unit: &[Vec<f64>],
    acceptance: f64,
    lp: impl Fn(&[f64]) -> f64,
    likelihood: Likelihood,
) -> Posterior {
    let d = domain.dim();
    let n = chain_unit.len().max(1) as f64;
    let mean_u: Vec<f64> = (0..d)
        .map(|i| chain_unit.iter().map(|x| x[i]).sum::<f64>() / n)
        .collect();
    let cov = DMatrix::from_fn(d, d, |i, j| {
        chain_unit
            .iter()
            .map(|x| (x[i] - mean_u[i]) * (x[j] - mean_u[j]))
            .sum::<f64>()
            / n
    });
    let correlation = (0..d)
        .map(|i| {
            (0..d)
                .map(|j| cov[(i, j)] / (cov[(i, i)] * cov[(j, j)]).sqrt().max(1e-300))
                .collect()
        })
        .collect();
    let marginals = (0..d)
        .map(|i| {
            let w = domain.hi[i] - domain.lo[i];
            let mut v: Vec<f64> = chain_unit.iter().map(|x| domain.lo[i] + x[i] * w).collect();
            v.sort_by(f64::total_cmp);
            Marginal {
                name: domain.names[i].clone(),
                mean: domain.lo[i] + mean_u[i] * w,
                sd: cov[(i, i)].sqrt() * w,
                median: quantile(&v, 0.5),
                ci68: (quantile(&v, 0.16), quantile(&v, 0.84)),
                ci95: (quantile(&v, 0.025), quantile(&v, 0.975)),
                prior: (domain.lo[i], domain.hi[i]),
            }
        })
        .collect();
    let eig = SymmetricEigen::new(cov);
    let prior_sd = 1.0 / 12f64.sqrt();
    let mut directions: Vec<Direction> = (0..d)
        .map(|k| {
            let mut v: Vec<f64> = eig.eigenvectors.column(k).iter().copied().collect();
            let big = v.iter().copied().max_by(|a, b| a.abs().total_cmp(&b.abs()));
            if big.is_some_and(|b| b < 0.0) {
                v.iter_mut().for_each(|c| *c = -*c);
            }
            let ratio = eig.eigenvalues[k].max(0.0).sqrt() / prior_sd;
            Direction {
                label: label(&v, &domain.names),
                vector: v,
                sd_ratio: ratio,
                verdict: if ratio < 0.2 {
                    "pinned"
                } else if ratio < 0.5 {
                    "weakly pinned"
                } else {
                    "not pinned"
                }
                .into(),
            }
        })
        .collect();
    directions.sort_by(|a, b| b.sd_ratio.total_cmp(&a.sd_ratio));
    let mut dens: Vec<(f64, usize)> = chain_unit
        .iter()
        .enumerate()
        .map(|(i, u)| (lp(u), i))
        .collect();
    let map = dens.iter().max_by(|a, b| a.0.total_cmp(&b.0)).map_or_else(
        || vec![f64::NAN; d],
        |(_, i)| domain.from_unit(&chain_unit[*i]),
    );
    dens.sort_by(|a, b| a.0.total_cmp(&b.0));
    let lds: Vec<f64> = dens.iter().map(|x| x.0).collect();
    let stride = (chain_unit.len() / 2000).max(1);
    Posterior {
        marginals,
        correlation,
        directions,
        map,
        log_density_95: quantile(&lds, 0.05),
        acceptance,
        n_samples: chain_unit.len(),
        samples: chain_unit
            .iter()
            .step_by(stride)
            .map(|u| domain.from_unit(u))
            .collect(),
        likelihood,
    }
}

impl Posterior {
    /// Whether `x` (the parameters' units) lies inside the 95 % highest-density region.
    pub fn inside_95(&self, domain: &Domain, mass: &Gp, field: Option<&Gp>, x: &[f64]) -> bool {
        log_density(mass, field, &self.likelihood, &domain.to_unit(x)) >= self.log_density_95
    }
}

/// The Birge ratio of a field surrogate: max(1, the lowest χ²/dof its mean gives at the
/// observed points). The GP's mean rather than the raw values, so one lucky noisy case does
/// not set it.
pub fn birge_ratio(field: &Gp, observed: &[crate::Observation]) -> f64 {
    observed
        .iter()
        .map(|o| field.predict(&o.x).0.exp())
        .min_by(f64::total_cmp)
        .map_or(1.0, |m| m.max(1.0))
}
