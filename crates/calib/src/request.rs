//! The job request: what a client posts, every field optional, and the bundled data it
//! refers to by default.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::DEFAULT_DATASET;
use wire::json::{integer, object};

/// A bundled measured dataset.
pub struct Dataset {
    pub id: &'static str,
    pub csv: &'static str,
    pub mass_flow_g_s: f64,
    pub provenance: &'static str,
}

/// The datasets that ship inside the binary.
pub fn datasets() -> Vec<Dataset> {
    vec![Dataset {
        id: DEFAULT_DATASET,
        csv: profile::datasets::GS15_D25_SMOOTH,
        mass_flow_g_s: profile::datasets::GS15_D25_SMOOTH_MEASURED_MASS_FLOW_G_S,
        provenance: profile::datasets::GS15_D25_SMOOTH_PROVENANCE,
    }]
}

/// The system of a job: particles, hopper, walls. Every field is optional and overrides the
/// preset's value.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct System {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d_mean_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d_sd_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rho_kg_m3: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub theta_w_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub b_cm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d0_cm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub height_cm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub front_back_walls: Option<bool>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "integer::option"
    )]
    pub grit: Option<u32>,
}

/// The measured data: a bundled dataset or an inline profile CSV, and the measured ṁ.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measured {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile_csv: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_flow_g_s: Option<f64>,
}

/// Which velocity-field error orders the cases after the ṁ tolerance.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// Weighted RMSE of v_r over the common bins.
    #[default]
    Rmse,
    /// χ² per degree of freedom over the common bins.
    Chi2,
    /// The combined score.
    Score,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RankingOptions {
    /// |ṁ − ṁ_measured| / ṁ_measured within which a case counts as matching (default 0.05).
    pub mass_flow_tolerance: f64,
    pub metric: Metric,
    /// Narrow the compared r range further (it is always cut to the preset's resolved range).
    pub r_min_cm: Option<f64>,
    pub r_max_cm: Option<f64>,
    /// Relative v_r RMSE that counts as one unit of the combined score (default 0.05).
    pub field_tolerance: f64,
}

impl Default for RankingOptions {
    fn default() -> Self {
        Self {
            mass_flow_tolerance: 0.05,
            metric: Metric::Rmse,
            r_min_cm: None,
            r_max_cm: None,
            field_tolerance: 0.05,
        }
    }
}

/// What a client posts to create a job. Everything is optional: the empty request is the
/// paper's 27-case grid at the default preset on the bundled data.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobRequest {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    #[serde(default, deserialize_with = "object::required")]
    pub system: System,
    /// Any case-spec parameter by its paper name (see `hopper simulate --set`).
    #[serde(default)]
    pub overrides: Map<String, Value>,
    /// Values per parameter; the cases are the Cartesian product. Any spec parameter may be an
    /// axis. Default: μg ∈ {0.10, 0.15, 0.20} × μp ∈ {0.4, 0.5, 0.6} × μw ∈ {0.4, 0.5, 0.6}.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<BTreeMap<String, Vec<Value>>>,
    #[serde(default, deserialize_with = "object::required")]
    pub measured: Measured,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "integer::option"
    )]
    pub seed: Option<u64>,
    #[serde(default, deserialize_with = "object::required")]
    pub ranking: RankingOptions,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "integer::option"
    )]
    pub max_attempts: Option<u32>,
    /// Start every case from the flowing state of the grid's centre instead of the bed at rest
    /// (issue 18; [`hopper::WarmStart`]). Default true; ignored when `overrides` gives a
    /// `warm_start` of its own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<bool>,
    /// Measure each case only as long as its standard errors need (issue 18;
    /// [`hopper::MeasureTargets::default_for`]), at most `measure_s`. Default true; ignored
    /// when `overrides` give `measure_targets` of their own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adaptive: Option<bool>,
    /// After the grid, propose and run new cases between its points (issue 19;
    /// [`crate::refine`]). Absent or a budget of 0: the grid only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refine: Option<crate::RefineOptions>,
}

/// The paper's 27-case grid.
pub fn paper_grid() -> BTreeMap<String, Vec<Value>> {
    let f = |v: &[f64]| v.iter().map(|x| Value::from(*x)).collect::<Vec<_>>();
    BTreeMap::from([
        ("mu_g".to_string(), f(&[0.10, 0.15, 0.20])),
        ("mu_p".to_string(), f(&[0.4, 0.5, 0.6])),
        ("mu_w".to_string(), f(&[0.4, 0.5, 0.6])),
    ])
}
