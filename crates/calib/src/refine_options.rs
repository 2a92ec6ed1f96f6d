//! The job option `refine` (issue 19), the box it refines over, and how a job's refinement
//! ended: what a request, its plan and a ranking know of refinement, apart from the
//! refinement itself (`refine`).

use std::collections::BTreeMap;

use hopper::{CaseSpec, Preset};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use surrogate::{AcquireOptions, Domain};

use crate::{Invalid, Result};

/// The job option `refine`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RefineOptions {
    /// Most cases refinement may add to the job (0: the grid only).
    pub budget: u32,
    /// Cases per round; default the scheduler's free workers.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batch: Option<u32>,
    /// Refinement has converged when the best expected improvement of ln χ²/dof (times the
    /// probability of meeting the ṁ tolerance) falls below this (0.01 ≈ 1 %).
    pub min_improvement: f64,
    /// No new case closer than this to another, in widths of the box (Euclidean).
    pub min_distance: f64,
    /// Relative SD of the measured ṁ in the posterior; default half the ranking's tolerance
    /// (the tolerance band is then ≈ 95 %).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass_flow_rel_sd: Option<f64>,
}

impl Default for RefineOptions {
    fn default() -> Self {
        let a = AcquireOptions::default();
        Self {
            budget: 0,
            batch: None,
            min_improvement: a.min_improvement,
            min_distance: a.min_distance,
            mass_flow_rel_sd: None,
        }
    }
}

/// The most cases one job's refinement may add.
pub const MAX_REFINE_BUDGET: u32 = 200;
/// The most cases of one refinement round.
pub const MAX_REFINE_BATCH: u32 = 64;

/// Checks the options field by field.
pub fn validate_refine(o: &RefineOptions) -> Result<()> {
    if o.budget > MAX_REFINE_BUDGET {
        return Err(Invalid::new(
            "refine.budget",
            format!("must be at most {MAX_REFINE_BUDGET}, got {}", o.budget),
        ));
    }
    if let Some(b) = o.batch {
        if !(1..=MAX_REFINE_BATCH).contains(&b) {
            return Err(Invalid::new(
                "refine.batch",
                format!("must be in 1..={MAX_REFINE_BATCH}, got {b}"),
            ));
        }
    }
    if !(o.min_improvement.is_finite() && o.min_improvement > 0.0) {
        return Err(Invalid::new(
            "refine.min_improvement",
            format!("must be a positive number, got {}", o.min_improvement),
        ));
    }
    if !(o.min_distance.is_finite() && (0.0..=0.5).contains(&o.min_distance)) {
        return Err(Invalid::new(
            "refine.min_distance",
            format!("must be in [0, 0.5] box widths, got {}", o.min_distance),
        ));
    }
    if let Some(s) = o.mass_flow_rel_sd {
        if !(s.is_finite() && s > 0.0 && s < 1.0) {
            return Err(Invalid::new(
                "refine.mass_flow_rel_sd",
                format!("must be in (0, 1), got {s}"),
            ));
        }
    }
    Ok(())
}

/// How refinement of a job ended, stored with its ranking.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RefinementEnd {
    pub rounds: u32,
    pub cases: usize,
    pub budget: u32,
    pub reason: String,
}

/// The continuous box of a job: every grid axis of two or more numbers whose parameter takes
/// a fraction (a friction, a diameter; not the seed or the grit count), from its least to its
/// greatest value. The other axes are held at the best case's value in refined cases.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RefineBox {
    pub domain: Domain,
    pub held: Vec<String>,
}

pub fn refine_box(
    grid: &BTreeMap<String, Vec<Value>>,
    preset: Preset,
    base: &Map<String, Value>,
) -> Result<RefineBox> {
    let mut axes = Vec::new();
    let mut held = Vec::new();
    for (k, vals) in grid {
        let nums: Option<Vec<f64>> = vals.iter().map(Value::as_f64).collect();
        let range = nums.and_then(|v| {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (lo < hi).then_some((lo, hi))
        });
        let continuous = range.is_some_and(|(lo, hi)| {
            let mut over = base.clone();
            over.insert(k.clone(), Value::from(lo + 0.371 * (hi - lo)));
            CaseSpec::from_overrides(preset, &over).is_ok()
        });
        match (continuous, range) {
            (true, Some((lo, hi))) => axes.push((k.clone(), lo, hi)),
            _ => held.push(k.clone()),
        }
    }
    if axes.is_empty() {
        return Err(Invalid::new(
            "refine",
            "the grid has no axis of two or more numbers between which to refine",
        ));
    }
    let domain = Domain::new(axes).map_err(|e| Invalid::new("refine", e.to_string()))?;
    Ok(RefineBox { domain, held })
}
