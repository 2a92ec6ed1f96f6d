//! From the residual to the effect: each candidate's signature (how the observables respond
//! to its parameter, measured by a probe run around the best case) and how much of the
//! residual it explains.
//!
//! The measurement m is fitted by the family of DEM runs around the best case b,
//! ŷ(γ) = b + Σ γ_i (y_i − b), where each run y_i changes one parameter by Δ_i (so γ_i Δ_i is
//! the parameter change), weighting each observable by the variance of the measurement and of
//! the prediction (see [`fit_family`]). The alternative every candidate must beat is
//! "friction only": the family of the friction neighbours the grid already ran, since a
//! calibrated grid point is only as good as the grid's spacing — and only that far: each
//! friction move is bounded by one grid step (|γ| ≤ [`FRICTION_REACH`]), because a neighbour's
//! linear signature is not evidence about friction two or three steps beyond the grid (at the
//! grid's edge an unbounded fit would let an extrapolated friction "explain" any effect that
//! slows the flow, rolling resistance first). A candidate's Δχ² is what
//! adding its probe to that family removes; ΔBIC = −Δχ² + ln N charges it for the extra
//! parameter; its p-value is that of Δχ² under χ²₁, Bonferroni-corrected for the number of
//! candidates.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::candidates::{round_sig, Candidate, Effect};
use crate::error::Error;
use crate::residual::{chi2_sf, Layout, Observation};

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
    /// v_r χ²/dof of this effect's best recalibrated case, for the contenders the service
    /// recalibrated (the DEM's verdict between candidates the linear screen cannot separate).
    #[serde(default)]
    pub chi2_dof_recalibrated: Option<f64>,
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

impl Attribution {
    /// Closes the gate of the two-stage test: when the best case already fits within noise
    /// (the omnibus χ² test does not reject), the candidates are not tested, so none may be
    /// called significant. The scores stay, for the record, with the reason. Testing the
    /// candidates only once the omnibus test rejects keeps the family-wise error at α.
    pub fn close_gate(&mut self, reason: &str) {
        self.effect = Effect::None;
        for c in &mut self.candidates {
            if c.significant {
                c.significant = false;
                c.why = format!("not tested: {reason} (would be Δχ² = {:.1})", c.delta_chi2);
            }
        }
    }
}

/// How far a friction direction may move the best case, in units of its grid step: one step,
/// the spacing the grid vouches for.
pub const FRICTION_REACH: f64 = 1.0;

/// Weighted least squares a γ ≈ z with |γ_i| ≤ `reach` for the first `n_bounded` columns:
/// an active set (the worst violator fixed at its bound, the rest solved again) — the
/// columns are few.
fn bounded_solve(a: &DMatrix<f64>, z: &DVector<f64>, n_bounded: usize, reach: f64) -> DVector<f64> {
    let k = a.ncols();
    let mut fixed: Vec<Option<f64>> = vec![None; k];
    loop {
        let free: Vec<usize> = (0..k).filter(|i| fixed[*i].is_none()).collect();
        let mut rhs = z.clone();
        for (i, g) in fixed.iter().enumerate() {
            if let Some(g) = g {
                rhs -= a.column(i) * *g;
            }
        }
        let mut gamma = DVector::from_iterator(k, fixed.iter().map(|g| g.unwrap_or(0.0)));
        if !free.is_empty() {
            let af = a.select_columns(free.iter());
            let x = af
                .svd(true, true)
                .solve(&rhs, 1e-12)
                .unwrap_or_else(|_| DVector::zeros(free.len()));
            for (j, &i) in free.iter().enumerate() {
                gamma[i] = x[j];
            }
        }
        let worst = free
            .iter()
            .filter(|&&i| i < n_bounded && gamma[i].abs() > reach)
            .max_by(|&&i, &&j| gamma[i].abs().total_cmp(&gamma[j].abs()));
        match worst {
            Some(&i) => fixed[i] = Some(reach.copysign(gamma[i])),
            None => return gamma,
        }
    }
}

/// One DEM run of the family around the best case: its values and their standard errors.
struct Run {
    y: Vec<f64>,
    se: Vec<f64>,
}

fn run_of(layout: &Layout, obs: &Observation<'_>) -> Result<Run, Error> {
    let v = layout.values(obs)?;
    Ok(Run {
        y: v.iter().map(|x| x.v).collect(),
        se: v.iter().map(|x| x.se).collect(),
    })
}

/// The fit of the measurement by the family ŷ(γ) = b + Σ γ_i (y_i − b): the best case moved
/// along the directions the runs span (γ_i Δ_i is the parameter change).
struct FamilyFit {
    chi2: f64,
    gamma: DVector<f64>,
    cov: Option<DMatrix<f64>>,
}

/// Weighted least squares of the measurement on the family, with each observable's variance
/// that of the measurement *and of the prediction*: var ŷ = se_b² (1 − Σγ)² + Σ γ_i² se_i².
///
/// Why not an ordinary regression of (m − b)/σ on (y_i − b)/σ: the best case's sampling noise
/// is in both sides, so a regression on any probe "explains" part of it — under no effect at
/// all, Δχ² comes out near N/4 instead of χ²₁. Counting the prediction's own noise in the
/// weights (iteratively reweighted, the weights depend on γ) restores the χ²₁ null.
///
/// The first `n_friction` runs are friction directions, bounded by [`FRICTION_REACH`].
fn fit_family(m: &Run, b: &Run, runs: &[&Run], n_friction: usize) -> FamilyFit {
    let n = m.y.len();
    let k = runs.len();
    let mut gamma = DVector::zeros(k);
    let sigma_of = |g: &DVector<f64>| -> Vec<f64> {
        let sum: f64 = g.iter().sum();
        (0..n)
            .map(|r| {
                let mut v = m.se[r].powi(2) + (b.se[r] * (1.0 - sum)).powi(2);
                for (i, run) in runs.iter().enumerate() {
                    v += (g[i] * run.se[r]).powi(2);
                }
                v.max(f64::MIN_POSITIVE).sqrt()
            })
            .collect()
    };
    let mut cov = None;
    for _ in 0..if k == 0 { 1 } else { 12 } {
        let sigma = sigma_of(&gamma);
        if k == 0 {
            break;
        }
        let a = DMatrix::from_fn(n, k, |r, i| (runs[i].y[r] - b.y[r]) / sigma[r]);
        let z = DVector::from_fn(n, |r, _| (m.y[r] - b.y[r]) / sigma[r]);
        let next = bounded_solve(&a, &z, n_friction, FRICTION_REACH);
        cov = (a.transpose() * &a).try_inverse();
        let done = (&next - &gamma).amax() < 1e-10;
        gamma = next;
        if done {
            break;
        }
    }
    let sigma = sigma_of(&gamma);
    let chi2 = (0..n)
        .map(|r| {
            let pred = b.y[r]
                + runs
                    .iter()
                    .enumerate()
                    .map(|(i, run)| gamma[i] * (run.y[r] - b.y[r]))
                    .sum::<f64>();
            ((m.y[r] - pred) / sigma[r]).powi(2)
        })
        .sum();
    FamilyFit { chi2, gamma, cov }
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
    let m = run_of(layout, measured)?;
    let b = run_of(layout, best)?;
    if let Some(i) = (0..m.y.len()).position(|r| !(m.se[r].hypot(b.se[r]) > 0.0)) {
        return Err(Error::ZeroError { index: i });
    }
    let n = layout.len();
    let mut fr = Vec::new();
    let mut axes = Vec::new();
    for d in friction {
        fr.push(run_of(layout, &d.obs)?);
        axes.push(format!("{} {:+}", d.param, d.delta));
    }
    let base_runs: Vec<&Run> = fr.iter().collect();
    let nf = base_runs.len();
    let chi2_best = fit_family(&m, &b, &[], 0).chi2;
    let chi2_0 = fit_family(&m, &b, &base_runs, nf).chi2.min(chi2_best);
    let n_cand = probes.len().max(1) as f64;
    let mut rows = Vec::with_capacity(probes.len());
    for p in probes {
        let step = p.probe_value - p.base_value;
        let run = run_of(layout, &p.obs)?;
        let mut runs = base_runs.clone();
        runs.push(&run);
        let fit = fit_family(&m, &b, &runs, nf);
        let k = runs.len() - 1;
        // γ scales the probe's change: the parameter moves by γ Δ.
        let coef = fit.gamma[k] * step;
        let coef_se = fit
            .cov
            .as_ref()
            .map(|cv| cv[(k, k)].max(0.0).sqrt() * step.abs())
            .unwrap_or(f64::INFINITY);
        let delta_chi2 = (chi2_0 - fit.chi2).max(0.0);
        let p_value = chi2_sf(delta_chi2, 1.0);
        let p_adj = (p_value * n_cand).min(1.0);
        let delta_bic = -delta_chi2 + (n as f64).ln();
        let estimate_raw = p.base_value + coef;
        let physical = if p.candidate.one_sided {
            coef > 0.0
        } else {
            estimate_raw >= p.candidate.min
        };
        let significant = physical && p_adj < alpha && delta_bic < 0.0;
        let probe_response = (0..n)
            .map(|r| ((run.y[r] - b.y[r]) / m.se[r].hypot(b.se[r])).powi(2))
            .sum::<f64>()
            .sqrt();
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
            chi2_dof_recalibrated: None,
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
        chi2_best,
        chi2_friction_only: chi2_0,
        friction_axes: axes,
        alpha,
        candidates: rows,
        effect,
    })
}

/// The values of the chosen parameter to recalibrate over: the estimate, a step towards the
/// base and two away from it (a step is 30 % of the estimate's distance from the base, at
/// least 5 % of the candidate's range), clipped to the range, deduplicated; for an effect
/// switched on, only values above the base.
///
/// Why lopsided: the estimate is a regression of the residual on the probe's signature, and
/// that signature carries the probe run's own sampling noise — an error in the regressor,
/// which attenuates the slope towards zero, i.e. the estimate towards the base (hidden
/// μr = 0.1 and Γ = 0.03 J/m² came out at 0.091 and 0.0215 at the smoke preset). A grid
/// symmetric about the estimate then stops short of the truth, and another contender that
/// mimics the effect at its own best value can leave less χ².
pub fn recalibration_values(c: &Candidate, score: &CandidateScore) -> Vec<f64> {
    let est = score.estimate;
    let step = (0.3 * (est - score.base_value).abs()).max(0.05 * (c.max - c.min));
    let away = if est >= score.base_value { step } else { -step };
    let mut v: Vec<f64> = [est - away, est, est + away, est + 2.0 * away]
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

#[cfg(test)]
mod tests {
    use super::*;

    fn score(effect: Effect, base: f64, estimate: f64) -> CandidateScore {
        CandidateScore {
            effect,
            param: String::new(),
            unit: String::new(),
            base_value: base,
            probe_value: 0.0,
            delta_chi2: 0.0,
            explained_fraction: 0.0,
            delta_bic: 0.0,
            p_value: 1.0,
            p_value_adjusted: 1.0,
            estimate_raw: estimate,
            estimate_se: 0.0,
            estimate,
            physical: true,
            significant: true,
            probe_response: 0.0,
            why: String::new(),
            chi2_dof_recalibrated: None,
        }
    }

    /// The contenders are the significant candidates within 80 % of the leader's Δχ², at most
    /// three, in the screen's order (the smoke diagnosis of hidden cohesion: 99.3, 90.8 and
    /// 82.5 are recalibrated, 65.1 is not); none when no effect is named.
    #[test]
    fn contenders_are_the_candidates_near_the_leader() {
        let mut cands = Vec::new();
        for (e, d) in [
            (Effect::Cohesion, 99.3),
            (Effect::RollingResistance, 90.8),
            (Effect::Polydispersity, 82.5),
            (Effect::RoughSidewalls, 65.1),
        ] {
            let mut c = score(e, 0.0, 0.1);
            c.delta_chi2 = d;
            cands.push(c);
        }
        let mut a = Attribution {
            n_observables: 200,
            chi2_best: 1000.0,
            chi2_friction_only: 900.0,
            friction_axes: Vec::new(),
            alpha: 0.05,
            candidates: cands,
            effect: Effect::Cohesion,
        };
        let picked: Vec<Effect> = crate::contenders(&a).iter().map(|c| c.effect).collect();
        assert_eq!(
            picked,
            [
                Effect::Cohesion,
                Effect::RollingResistance,
                Effect::Polydispersity
            ]
        );
        a.candidates[1].significant = false;
        assert_eq!(crate::contenders(&a).len(), 2);
        a.effect = Effect::None;
        assert!(crate::contenders(&a).is_empty());
    }

    /// The recalibration grid reaches further from the base than towards it, far enough to
    /// take in a truth the attenuated estimate undershoots by a quarter: cohesion estimated
    /// at 0.0215 J/m² for a hidden 0.03 (a symmetric grid stopped at 0.028).
    #[test]
    fn recalibration_reaches_past_an_attenuated_estimate() {
        let c = crate::candidate(Effect::Cohesion).expect("cohesion is a candidate");
        let v = recalibration_values(c, &score(Effect::Cohesion, 0.0, 0.0215));
        assert_eq!(v.len(), 4, "{v:?}");
        assert!(v.windows(2).all(|w| w[0] < w[1]), "{v:?}");
        assert!(v.contains(&0.0215), "{v:?}");
        assert!(v[0] < 0.0215 && v[2] < 0.03 && v[3] > 0.03, "{v:?}");
        // Every value of an effect switched on lies above the base.
        let low = recalibration_values(c, &score(Effect::Cohesion, 0.0, 0.001));
        assert!(low.iter().all(|&x| x > 0.0), "{low:?}");
    }

    /// A friction direction moves at most one grid step; the others take up what is left.
    #[test]
    fn friction_moves_are_bounded_by_one_grid_step() {
        // z = 3 a0 + 0.5 a1 with orthogonal columns: unbounded, γ = (3, 0.5).
        let a = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        let z = DVector::from_row_slice(&[3.0, 0.5, 0.0]);
        let free = bounded_solve(&a, &z, 0, FRICTION_REACH);
        assert!((free[0] - 3.0).abs() < 1e-12 && (free[1] - 0.5).abs() < 1e-12);
        let g = bounded_solve(&a, &z, 1, FRICTION_REACH);
        assert_eq!(g[0], 1.0);
        assert!((g[1] - 0.5).abs() < 1e-12);
        let g = bounded_solve(&a, &(-z), 1, FRICTION_REACH);
        assert_eq!(g[0], -1.0);
        // Correlated columns: with the first held at its bound, the second absorbs what it can.
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]);
        let z = DVector::from_row_slice(&[4.0, 1.0]);
        let g = bounded_solve(&a, &z, 1, FRICTION_REACH);
        assert_eq!(g[0], 1.0);
        // Least squares of (3, 1) on (1, 1): 2.
        assert!((g[1] - 2.0).abs() < 1e-12, "{g}");
    }
}
