//! From the residual to the effect: each candidate's signature (how the observables respond
//! to its parameter, measured by probe runs around the best case) and a regression of the
//! residual on it.
//!
//! Everything is whitened by σ = √(se_measured² + se_best²) per observable, so that the
//! residual vector z = (y_measured − y_best)/σ has unit variance per entry when the model is
//! right. The alternative every candidate must beat is "friction only": the residual regressed
//! on the friction directions the grid already ran (finite differences between the best case
//! and its grid neighbours), since a calibrated grid point is only as good as the grid's
//! spacing. A candidate's Δχ² is what adding its signature to those directions removes; its
//! Bayesian information criterion ΔBIC = −Δχ² + ln N charges it for the extra parameter; its
//! p-value is that of Δχ² under χ²₁ (what a signature unrelated to the residual would give),
//! Bonferroni-corrected for the number of candidates.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::candidates::{round_sig, Candidate, Effect};
use crate::residual::{chi2_sf, Layout, Observation};
use crate::Error;

/// A direction in parameter space with its observation: a friction neighbour on the grid.
#[derive(Clone, Copy, Debug)]
pub struct Direction<'a> {
    /// Spec key of the parameter that differs from the best case (e.g. `mu_p`).
    pub param: &'a str,
    /// Its value minus the best case's.
    pub delta: f64,
    pub obs: Observation<'a>,
}

/// A probe run: the best case with one candidate switched on at `probe_value`.
#[derive(Clone, Copy)]
pub struct Probe<'a> {
    pub candidate: &'static Candidate,
    pub base_value: f64,
    pub probe_value: f64,
    pub obs: Observation<'a>,
}

/// One row of the candidate table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateScore {
    pub effect: Effect,
    pub param: String,
    pub unit: String,
    pub base_value: f64,
    pub probe_value: f64,
    /// χ² that adding this signature removes beyond friction alone.
    pub delta_chi2: f64,
    /// Share of the friction-only χ² that it removes.
    pub explained_fraction: f64,
    /// ΔBIC = −Δχ² + ln N (negative: worth its parameter).
    pub delta_bic: f64,
    /// P(Δχ² this large | no relation), under χ²₁.
    pub p_value: f64,
    /// `p_value` × number of candidates, capped at 1.
    pub p_value_adjusted: f64,
    /// The parameter value the linear response points to, before clipping.
    pub estimate_raw: f64,
    /// Its standard error from the regression.
    pub estimate_se: f64,
    /// The estimate clipped to the candidate's range.
    pub estimate: f64,
    /// The estimate points the physical way (above the base for an effect switched on).
    pub physical: bool,
    /// Significant, worth its parameter and physical.
    pub significant: bool,
    /// How strongly the probe moved the observables: |signature| × probe step (in σ units).
    pub probe_response: f64,
    pub why: String,
}

/// The diagnosis's attribution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Attribution {
    /// Observables (bins and ṁ).
    pub n_observables: usize,
    /// χ² of the best case.
    pub chi2_best: f64,
    /// χ² left after the friction directions alone.
    pub chi2_friction_only: f64,
    /// The friction directions used.
    pub friction_axes: Vec<String>,
    /// Significance level.
    pub alpha: f64,
    /// Candidates, best first (lowest ΔBIC).
    pub candidates: Vec<CandidateScore>,
    /// The chosen effect (`none` when no candidate is significant).
    pub effect: Effect,
}

/// Whitened residual z and signatures on the layout.
struct Whitened {
    z: DVector<f64>,
    sigma: Vec<f64>,
    best: Vec<f64>,
}

fn whiten(
    layout: &Layout,
    measured: &Observation<'_>,
    best: &Observation<'_>,
) -> Result<Whitened, Error> {
    let ym = layout.values(measured)?;
    let yb = layout.values(best)?;
    let sigma: Vec<f64> = ym
        .iter()
        .zip(&yb)
        .map(|(a, b)| (a.se * a.se + b.se * b.se).sqrt())
        .collect();
    if let Some(i) = sigma.iter().position(|s| !(*s > 0.0)) {
        return Err(Error::ZeroError { index: i });
    }
    let z = DVector::from_iterator(
        ym.len(),
        ym.iter()
            .zip(&yb)
            .zip(&sigma)
            .map(|((a, b), s)| (a.v - b.v) / s),
    );
    Ok(Whitened {
        z,
        sigma,
        best: yb.iter().map(|v| v.v).collect(),
    })
}

/// Signature per unit parameter, whitened.
fn signature(
    layout: &Layout,
    w: &Whitened,
    obs: &Observation<'_>,
    delta: f64,
) -> Result<DVector<f64>, Error> {
    let y = layout.values(obs)?;
    Ok(DVector::from_iterator(
        y.len(),
        y.iter()
            .zip(&w.best)
            .zip(&w.sigma)
            .map(|((p, b), s)| (p.v - b) / (delta * s)),
    ))
}

/// Least squares of z on the columns of `a`: (χ² left, coefficients, their covariance).
fn lsq(a: &DMatrix<f64>, z: &DVector<f64>) -> (f64, DVector<f64>, Option<DMatrix<f64>>) {
    if a.ncols() == 0 {
        return (z.norm_squared(), DVector::zeros(0), None);
    }
    let svd = a.clone().svd(true, true);
    let beta = svd
        .solve(z, 1e-12)
        .unwrap_or_else(|_| DVector::zeros(a.ncols()));
    let chi2 = (z - a * &beta).norm_squared();
    let cov = (a.transpose() * a).try_inverse();
    (chi2, beta, cov)
}

/// Ranks the candidates by how much of the residual their signatures explain.
pub fn attribute(
    layout: &Layout,
    measured: &Observation<'_>,
    best: &Observation<'_>,
    friction: &[Direction<'_>],
    probes: &[Probe<'_>],
    alpha: f64,
) -> Result<Attribution, Error> {
    let w = whiten(layout, measured, best)?;
    let n = layout.len();
    let mut cols: Vec<DVector<f64>> = Vec::new();
    let mut axes = Vec::new();
    for d in friction {
        cols.push(signature(layout, &w, &d.obs, d.delta)?);
        axes.push(format!("{} {:+}", d.param, d.delta));
    }
    let a0 = DMatrix::from_columns(&cols);
    let (chi2_0, _, _) = lsq(&a0, &w.z);
    let m = probes.len().max(1) as f64;
    let mut rows = Vec::with_capacity(probes.len());
    for p in probes {
        let step = p.probe_value - p.base_value;
        let s = signature(layout, &w, &p.obs, step)?;
        let mut c = cols.clone();
        c.push(s.clone());
        let a = DMatrix::from_columns(&c);
        let (chi2_c, beta, cov) = lsq(&a, &w.z);
        let k = c.len() - 1;
        let coef = beta[k];
        let coef_se = cov
            .as_ref()
            .map(|cv| cv[(k, k)].max(0.0).sqrt())
            .unwrap_or(f64::INFINITY);
        let delta_chi2 = (chi2_0 - chi2_c).max(0.0);
        let p_value = chi2_sf(delta_chi2, 1.0);
        let p_adj = (p_value * m).min(1.0);
        let delta_bic = -delta_chi2 + (n as f64).ln();
        let estimate_raw = p.base_value + coef;
        let physical = if p.candidate.one_sided {
            coef > 0.0
        } else {
            estimate_raw >= p.candidate.min
        };
        let significant = physical && p_adj < alpha && delta_bic < 0.0;
        let probe_response = s.norm() * step.abs();
        let why = if significant {
            format!(
                "explains {:.0} % of the residual beyond friction (Δχ² = {delta_chi2:.1}, p = {p_adj:.1e})",
                100.0 * delta_chi2 / chi2_0.max(f64::MIN_POSITIVE)
            )
        } else if !physical {
            format!(
                "the residual points to {} = {estimate_raw:.3}, which is not physical",
                p.candidate.param
            )
        } else if p_adj >= alpha {
            format!("not significant (p = {p_adj:.2} ≥ {alpha})")
        } else {
            "not worth its parameter (ΔBIC ≥ 0)".to_string()
        };
        rows.push(CandidateScore {
            effect: p.candidate.effect,
            param: p.candidate.param.into(),
            unit: p.candidate.unit.into(),
            base_value: p.base_value,
            probe_value: p.probe_value,
            delta_chi2,
            explained_fraction: if chi2_0 > 0.0 {
                delta_chi2 / chi2_0
            } else {
                0.0
            },
            delta_bic,
            p_value,
            p_value_adjusted: p_adj,
            estimate_raw,
            estimate_se: coef_se,
            estimate: p.candidate.clip(estimate_raw),
            physical,
            significant,
            probe_response,
            why,
        });
    }
    rows.sort_by(|a, b| {
        b.significant
            .cmp(&a.significant)
            .then(a.delta_bic.total_cmp(&b.delta_bic))
    });
    let effect = rows
        .first()
        .filter(|r| r.significant)
        .map_or(Effect::None, |r| r.effect);
    Ok(Attribution {
        n_observables: n,
        chi2_best: w.z.norm_squared(),
        chi2_friction_only: chi2_0,
        friction_axes: axes,
        alpha,
        candidates: rows,
        effect,
    })
}

/// The values of the chosen parameter to recalibrate over: the estimate and a step either
/// side (30 % of the estimate's distance from the base, at least 5 % of the candidate's
/// range), clipped to the range, deduplicated; for an effect switched on, only values above
/// the base.
pub fn recalibration_values(c: &Candidate, score: &CandidateScore) -> Vec<f64> {
    let est = score.estimate;
    let step = (0.3 * (est - score.base_value).abs()).max(0.05 * (c.max - c.min));
    let mut v: Vec<f64> = [est - step, est, est + step]
        .into_iter()
        .map(|x| round_sig(c.clip(x)))
        .filter(|x| !c.one_sided || *x > score.base_value)
        .collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    if v.is_empty() {
        v.push(round_sig(c.clip(est.max(score.base_value + step))));
    }
    v
}
