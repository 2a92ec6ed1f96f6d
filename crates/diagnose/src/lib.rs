//! Closing the loop (issue 6): once a grid is ranked, what does the best calibrated case still
//! get wrong, which physical effect that the model lacks does the residual point to, and how
//! much does adding it help.
//!
//! The steps, each a module:
//! 1. [`residual`]: the best case against the measured profile and ṁ on their common bins —
//!    per bin, in ṁ, in the paper's terms (Δa0 … Δb1, ΔF(r), Δv_r0(r)) — and its χ² against
//!    the measurement error, so "fits within noise" is an answer;
//! 2. [`candidates`]: the effects the DEM core can add (rolling resistance, cohesion, glass
//!    friction, rough sidewalls, polydispersity), each with a parameter, range and probe;
//! 3. [`attribute`]: probe runs give each candidate's signature; the residual is regressed on
//!    it beside the friction directions, and the candidates are ranked by ΔBIC with a
//!    significance test;
//! 4. the caller recalibrates with each contender's parameter as a new axis, on the grid
//!    [`grid`] draws; [`verdict`] decides between the contenders, and [`conclude`] builds the
//!    [`Report`] of the error before and after, with its conclusion in words.
//!
//! Nothing here runs the DEM or touches a database: the service runs the probes and the
//! recalibration as ordinary cases and hands the results in.

pub mod attribute;
pub mod candidates;
pub mod conclude;
pub mod grid;
pub mod residual;
pub mod verdict;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

pub use attribute::{
    attribute, recalibration_values, Attribution, CandidateScore, Direction, Probe,
};
pub use candidates::{applicable, candidate, Candidate, Effect, CANDIDATES};
pub use conclude::{conclude, Case, Recalibration};
pub use grid::{friction_neighbours, is_adjacent, recalibration_grid};
pub use residual::{Layout, Observation, Residual};
pub use verdict::{contenders, verdict, Decided, CONTENDER_SHARE, MAX_CONTENDERS};

/// Why a diagnosis cannot be computed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("the measured profile has no vr_se_cm_s column: a residual cannot be judged against noise that is not stated")]
    NoMeasurementError,
    #[error("the measured profile and the cases share no bin in r = {r_min_cm}–{r_max_cm} cm")]
    NoCommonBins { r_min_cm: f64, r_max_cm: f64 },
    #[error("a profile lacks the bin r = {r_cm} cm, θ = {theta_deg}° of the common layout")]
    LayoutMismatch { r_cm: f64, theta_deg: f64 },
    #[error("observable {index} has zero standard error in both the measurement and the case")]
    ZeroError { index: usize },
}

/// One side of the before/after comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub case_id: String,
    /// The case's parameters that the grid varied (and the effect's, after).
    pub params: Map<String, Value>,
    pub chi2_dof_vr: f64,
    pub vr_rmse_cm_s: f64,
    pub mass_flow_g_s: f64,
    /// (model − measured) / measured.
    pub mass_flow_rel_err: f64,
    /// Measured − model fitted constants.
    pub d_a0: Option<f64>,
    pub d_a1: Option<f64>,
    pub d_b0: Option<f64>,
    pub d_b1: Option<f64>,
    pub within_noise: bool,
}

impl Summary {
    pub fn of(case_id: &str, params: Map<String, Value>, r: &Residual) -> Self {
        Summary {
            case_id: case_id.to_string(),
            params,
            chi2_dof_vr: r.chi2_dof_vr,
            vr_rmse_cm_s: r.vr_rmse_cm_s,
            mass_flow_g_s: r.mass_flow.model_g_s,
            mass_flow_rel_err: r.mass_flow.rel_err,
            d_a0: r.paper.d_a0,
            d_a1: r.paper.d_a1,
            d_b0: r.paper.d_b0,
            d_b1: r.paper.d_b1,
            within_noise: r.within_noise,
        }
    }
}

/// The fitted parameter of the chosen effect.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fitted {
    pub param: String,
    pub value: f64,
    pub unit: String,
}

/// The answer of a diagnosis. Serialised flat: `effect` (a stable key), `parameter`,
/// `chi2_dof_before`, `chi2_dof_after` and `candidates` (the table) at the top level.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The attribution: `effect` and the candidate table, with the χ² they came from.
    #[serde(flatten)]
    pub attribution: Attribution,
    /// The chosen effect's parameter at the recalibrated best case.
    pub parameter: Option<Fitted>,
    /// v_r χ²/dof of the best case before and (when an effect was added) after.
    pub chi2_dof_before: f64,
    pub chi2_dof_after: Option<f64>,
    /// In words: what was found and why.
    pub conclusion: String,
    pub before: Summary,
    pub after: Option<Summary>,
    pub residual_before: Residual,
    pub residual_after: Option<Residual>,
}
