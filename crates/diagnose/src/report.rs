//! The answer of a diagnosis: the error before and after, the effect found and its parameter.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::attribute::Attribution;
use crate::residual::Residual;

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
