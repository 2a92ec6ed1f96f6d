//! The paper's ranking: ṁ within the tolerance first, then the velocity-field metric.

use hopper::Preset;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use wire::CaseState;

use crate::{r_range, Metric, Objectives, RankingOptions};

/// One case as the ranking sees it.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct RankInput {
    pub case_id: String,
    pub ord: i64,
    pub params: Map<String, Value>,
    pub state: CaseState,
    pub mu_g: f64,
    pub mu_p: f64,
    pub mu_w: f64,
    pub mass_flow_g_s: Option<f64>,
    #[serde(default)]
    pub mass_flow_se_g_s: Option<f64>,
    /// 0 for a grid case, k for one added by the k-th refinement round (issue 19).
    #[serde(default)]
    pub round: u32,
    pub a0: Option<f64>,
    pub a1: Option<f64>,
    pub b0: Option<f64>,
    pub b1: Option<f64>,
    pub fit_error: Option<String>,
    pub objectives: Option<Objectives>,
    pub error_kind: Option<String>,
    pub error: Option<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RankEntry {
    /// 1 = best; absent for cases without a result.
    pub rank: Option<usize>,
    pub case_id: String,
    pub state: CaseState,
    /// The friction of the case's spec (every case has it, whatever the grid varies; the
    /// axes the grid varies are `params`).
    pub mu_g: f64,
    pub mu_p: f64,
    pub mu_w: f64,
    pub params: Map<String, Value>,
    /// Added by refinement (issue 19), in round `round`; grid cases are round 0.
    #[serde(default)]
    pub refined: bool,
    #[serde(default)]
    pub round: u32,
    pub mass_flow_g_s: Option<f64>,
    pub mass_flow_rel_err: Option<f64>,
    pub within_tolerance: Option<bool>,
    pub a0: Option<f64>,
    pub a1: Option<f64>,
    pub b0: Option<f64>,
    pub b1: Option<f64>,
    pub vr_rmse_cm_s: Option<f64>,
    pub vr_rel_rmse: Option<f64>,
    pub chi2_per_dof: Option<f64>,
    /// Measured bins compared, and why the others were not (see [`Objectives`]).
    pub n_bins: Option<usize>,
    pub n_bins_outside_range: Option<usize>,
    pub n_bins_outside_model: Option<usize>,
    pub n_bins_interpolated: Option<usize>,
    pub score: Option<f64>,
    /// Flow diagnostics of the run (see [`Objectives`]): a flagged case is ranked as usual.
    pub steady: Option<bool>,
    pub reentry_blocked: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fit_error: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field_error: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error_kind: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Ranking {
    /// All cases have finished; otherwise the ranking is partial.
    pub complete: bool,
    pub procedure: String,
    pub metric: Metric,
    pub mass_flow_tolerance: f64,
    pub measured_mass_flow_g_s: f64,
    /// The r range (cm) whose bins were compared.
    pub r_range_cm: (f64, f64),
    pub entries: Vec<RankEntry>,
    /// How refinement ended, for a job that asked for it (issue 19).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refinement: Option<crate::RefinementEnd>,
}

fn metric_value(o: &Objectives, m: Metric) -> Option<f64> {
    match m {
        Metric::Rmse => o.vr_rmse_cm_s,
        Metric::Chi2 => o.chi2_per_dof.or(o.vr_rmse_cm_s),
        Metric::Score => o.score,
    }
}

/// The paper's procedure: cases whose ṁ is within the tolerance first, then by the
/// velocity-field error (the metric), ties by the combined score; cases without a result last.
pub fn rank(
    inputs: Vec<RankInput>,
    preset: Preset,
    measured_mass_flow_g_s: f64,
    opts: &RankingOptions,
    complete: bool,
) -> Ranking {
    let key = |i: &RankInput| {
        let o = i.objectives.as_ref();
        let has = o.is_some() && i.state == CaseState::Done;
        let within = o.is_some_and(|o| o.within_tolerance);
        let m = o
            .and_then(|o| metric_value(o, opts.metric))
            .unwrap_or(f64::INFINITY);
        let s = o.and_then(|o| o.score).unwrap_or(f64::INFINITY);
        let dm = o.map_or(f64::INFINITY, |o| o.mass_flow_rel_err.abs());
        (!has, !within, m, s, dm, i.ord)
    };
    let mut inputs = inputs;
    inputs.sort_by(|a, b| {
        let (ka, kb) = (key(a), key(b));
        ka.0.cmp(&kb.0)
            .then(ka.1.cmp(&kb.1))
            .then(ka.2.total_cmp(&kb.2))
            .then(ka.3.total_cmp(&kb.3))
            .then(ka.4.total_cmp(&kb.4))
            .then(ka.5.cmp(&kb.5))
    });
    let mut next = 1;
    let entries = inputs
        .into_iter()
        .map(|i| {
            let o = i.objectives.clone();
            let rank = (i.state == CaseState::Done && o.is_some()).then(|| {
                next += 1;
                next - 1
            });
            RankEntry {
                rank,
                case_id: i.case_id,
                state: i.state,
                mu_g: i.mu_g,
                mu_p: i.mu_p,
                mu_w: i.mu_w,
                params: i.params,
                refined: i.round > 0,
                round: i.round,
                mass_flow_g_s: i.mass_flow_g_s,
                mass_flow_rel_err: o.as_ref().map(|o| o.mass_flow_rel_err),
                within_tolerance: o.as_ref().map(|o| o.within_tolerance),
                a0: i.a0,
                a1: i.a1,
                b0: i.b0,
                b1: i.b1,
                vr_rmse_cm_s: o.as_ref().and_then(|o| o.vr_rmse_cm_s),
                vr_rel_rmse: o.as_ref().and_then(|o| o.vr_rel_rmse),
                chi2_per_dof: o.as_ref().and_then(|o| o.chi2_per_dof),
                n_bins: o.as_ref().and_then(|o| o.n_bins),
                n_bins_outside_range: o.as_ref().and_then(|o| o.n_bins_outside_range),
                n_bins_outside_model: o.as_ref().and_then(|o| o.n_bins_outside_model),
                n_bins_interpolated: o.as_ref().and_then(|o| o.n_bins_interpolated),
                score: o.as_ref().and_then(|o| o.score),
                steady: o.as_ref().and_then(|o| o.steady),
                reentry_blocked: o.as_ref().and_then(|o| o.reentry_blocked),
                fit_error: i.fit_error,
                field_error: o.and_then(|o| o.field_error),
                error_kind: i.error_kind,
                error: i.error,
            }
        })
        .collect();
    Ranking {
        complete,
        procedure: format!(
            "cases with |ṁ − ṁ_measured| ≤ {:.1} % first, then by {:?} of v_r over the measured bins in the preset's resolved r range, ties by the combined score",
            100.0 * opts.mass_flow_tolerance,
            opts.metric
        )
        .to_lowercase(),
        metric: opts.metric,
        mass_flow_tolerance: opts.mass_flow_tolerance,
        measured_mass_flow_g_s,
        r_range_cm: r_range(preset, opts),
        entries,
        refinement: None,
    }
}
