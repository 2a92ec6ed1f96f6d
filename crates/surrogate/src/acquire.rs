//! Which cases to run next: the paper's two stages as an acquisition rule.
//!
//! The paper calibrates first by ṁ (a case counts only within the tolerance of the measured
//! rate), then by the velocity field among those. The rule follows it:
//! - **Stage ṁ** — while no observed case meets the tolerance: the probability of meeting it,
//!   P(|e(x)| ≤ tol) under the GP of the relative ṁ error e.
//! - **Stage field** — once one does: the expected improvement of the field misfit
//!   (ln χ²/dof) over the best case within the tolerance, times that probability
//!   (constrained EI, Gardner et al. 2014).
//!
//! A batch (one point per free worker) by the kriging believer: each chosen point joins both
//! GPs with its predicted mean as a fantasy, which shrinks their variance there, before the
//! next is chosen; a point also keeps a minimum distance from every case and from the batch.
//! Refinement has converged when the best constrained EI falls below `min_improvement` (in
//! ln χ²/dof: 0.01 is an expected improvement of 1 %), or when in stage ṁ no point of the box
//! has a 1 % chance of meeting the tolerance.

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::{cdf, halton, phi, Domain, Error, Gp, Observation};

/// The objectives of a job as the acquisition sees them.
pub struct Problem<'a> {
    pub domain: &'a Domain,
    /// Relative ṁ error (ṁ − ṁ_measured)/ṁ_measured of each case, with (SE(ṁ)/ṁ_measured)².
    pub mass: &'a [Observation],
    /// ln(χ²/dof) of the field of each case whose field was compared, with its variance.
    pub field: &'a [Observation],
    /// The ṁ tolerance, relative.
    pub tolerance: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AcquireOptions {
    /// Points to propose (the free workers).
    pub batch: usize,
    /// Constrained EI (in ln χ²/dof) below which refinement has converged.
    pub min_improvement: f64,
    /// No two cases closer than this, in box widths (Euclidean on the unit cube).
    pub min_distance: f64,
    /// Seed of the local candidates around the best cases.
    pub seed: u64,
}

impl Default for AcquireOptions {
    fn default() -> Self {
        Self {
            batch: 2,
            min_improvement: 0.01,
            min_distance: 0.05,
            seed: 1,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// No case meets the ṁ tolerance yet: P(within tolerance).
    MassFlow,
    /// EI of the field misfit × P(within tolerance).
    Field,
}

/// What [`propose`] answers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    pub stage: Stage,
    /// New points, in the parameters' units (empty when converged).
    pub points: Vec<Vec<f64>>,
    /// The acquisition value of each point when it was chosen.
    pub acquisition: Vec<f64>,
    /// The best acquisition value before any point was chosen.
    pub best_acquisition: f64,
    /// Why no (more) point was proposed, when that is so.
    pub stop: Option<String>,
}

/// P(|e| ≤ tol) for e ~ N(m, v).
pub fn p_within(m: f64, v: f64, tol: f64) -> f64 {
    let s = v.sqrt();
    if s < 1e-12 {
        return f64::from(m.abs() <= tol);
    }
    (cdf((tol - m) / s) - cdf((-tol - m) / s)).clamp(0.0, 1.0)
}

/// Expected improvement below `best` of f ~ N(m, v).
pub fn expected_improvement(m: f64, v: f64, best: f64) -> f64 {
    let s = v.sqrt();
    if s < 1e-12 {
        return (best - m).max(0.0);
    }
    let z = (best - m) / s;
    ((best - m) * cdf(z) + s * phi(z)).max(0.0)
}

/// The best field misfit among the observed cases within the ṁ tolerance, by the field GP's
/// mean at them (noisy cases: the mean, not the raw value, is what improvement is over).
fn best_feasible(p: &Problem, field: &Gp) -> Option<f64> {
    p.field
        .iter()
        .filter(|f| {
            p.mass
                .iter()
                .any(|m| m.x == f.x && m.y.abs() <= p.tolerance)
        })
        .map(|f| field.predict(&f.x).0)
        .min_by(f64::total_cmp)
}

/// Candidates on the unit cube: a Halton set, and Gaussian clouds about the given centres.
fn candidates(dim: usize, centres: &[Vec<f64>], seed: u64) -> Vec<Vec<f64>> {
    let mut out = halton(512 * dim.max(1), dim);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let normal = Normal::new(0.0, 0.04).unwrap_or_else(|_| unreachable!("0.04 is a valid SD"));
    for c in centres {
        for _ in 0..96 {
            out.push(
                c.iter()
                    .map(|v| (v + normal.sample(&mut rng)).clamp(0.0, 1.0))
                    .collect(),
            );
        }
    }
    // A few uniform points as well, so the set is not only where the sequence falls.
    for _ in 0..64 {
        out.push((0..dim).map(|_| rng.gen::<f64>()).collect());
    }
    out
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Proposes up to `opts.batch` new points; `existing` are every case's points (run or queued),
/// in the parameters' units.
pub fn propose(
    p: &Problem,
    existing: &[Vec<f64>],
    opts: &AcquireOptions,
) -> Result<Proposal, Error> {
    let mut mass = Gp::fit(p.domain, p.mass)?;
    let mut field = if p.field.len() >= 3 {
        Some(Gp::fit(p.domain, p.field)?)
    } else {
        None
    };
    let best = field.as_ref().and_then(|f| best_feasible(p, f));
    let stage = match (&field, best) {
        (Some(_), Some(_)) => Stage::Field,
        _ => Stage::MassFlow,
    };
    // Local clouds about the three best cases of the stage.
    let mut ranked: Vec<(f64, Vec<f64>)> = match (stage, &field) {
        (Stage::Field, Some(f)) => p
            .field
            .iter()
            .map(|o| {
                let (m, v) = mass.predict(&o.x);
                (
                    f.predict(&o.x).0 - p_within(m, v, p.tolerance).ln().max(-50.0),
                    o.x.clone(),
                )
            })
            .collect(),
        _ => p.mass.iter().map(|o| (o.y.abs(), o.x.clone())).collect(),
    };
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
    let centres: Vec<Vec<f64>> = ranked
        .iter()
        .take(3)
        .map(|(_, x)| p.domain.to_unit(x))
        .collect();
    let cands = candidates(p.domain.dim(), &centres, opts.seed);
    let mut taken: Vec<Vec<f64>> = existing.iter().map(|x| p.domain.to_unit(x)).collect();

    let acq = |mass: &Gp, field: &Option<Gp>, u: &[f64]| -> f64 {
        let (m, v) = mass.predict_unit(u);
        let pw = p_within(m, v, p.tolerance);
        match (stage, field, best) {
            (Stage::Field, Some(f), Some(b)) => {
                let (fm, fv) = f.predict_unit(u);
                expected_improvement(fm, fv, b) * pw
            }
            _ => pw,
        }
    };
    let threshold = match stage {
        Stage::Field => opts.min_improvement,
        Stage::MassFlow => 0.01,
    };
    let mut out = Proposal {
        stage,
        points: Vec::new(),
        acquisition: Vec::new(),
        best_acquisition: f64::NAN,
        stop: None,
    };
    for k in 0..opts.batch {
        let pick = cands
            .iter()
            .filter(|u| taken.iter().all(|t| dist(t, u) >= opts.min_distance))
            .map(|u| (acq(&mass, &field, u), u))
            .max_by(|a, b| a.0.total_cmp(&b.0));
        let Some((a, u)) = pick else {
            out.stop = Some("no candidate is far enough from the cases already run".into());
            break;
        };
        if k == 0 {
            out.best_acquisition = a;
        }
        if a < threshold {
            out.stop = Some(match stage {
                Stage::Field => format!(
                    "converged: the best expected improvement of ln χ²/dof within the ṁ \
                     tolerance is {a:.2e}, below {threshold}"
                ),
                Stage::MassFlow => format!(
                    "no point of the box meets the ṁ tolerance with probability {threshold} \
                     (best {a:.2e})"
                ),
            });
            break;
        }
        let u = u.clone();
        let (mm, _) = mass.predict_unit(&u);
        mass = mass.with_fantasy(&u, mm)?;
        if let Some(f) = &field {
            let (fm, _) = f.predict_unit(&u);
            field = Some(f.with_fantasy(&u, fm)?);
        }
        out.points.push(p.domain.from_unit(&u));
        out.acquisition.push(a);
        taken.push(u);
    }
    Ok(out)
}
