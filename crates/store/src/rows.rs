//! The rows the store takes and gives: plain strings and numbers, states as `wire`'s enums,
//! the JSON and CSV as text.

use serde::{Deserialize, Serialize};
use wire::CaseState;

/// A job to insert with its cases.
#[derive(Clone, Debug)]
pub struct NewJob {
    pub id: String,
    pub spec_json: String,
    pub measured_csv: String,
    pub measured_mass_flow_g_s: f64,
    pub max_attempts: i64,
    pub cases: Vec<NewJobCase>,
}

#[derive(Clone, Debug)]
pub struct NewJobCase {
    pub case_id: String,
    pub spec_json: String,
    pub params_json: String,
}

#[derive(Clone, Debug, Serialize, Deserialize, sqlx::FromRow)]
pub struct JobRow {
    pub id: String,
    pub created_at: f64,
    pub spec_json: String,
    pub measured_csv: String,
    pub measured_mass_flow_g_s: f64,
    pub cancelled: bool,
    pub finished_at: Option<f64>,
    pub ranking_json: Option<String>,
    /// Why housekeeping last failed to refresh the job; `None` once a refresh succeeds.
    pub error: Option<String>,
}

/// Cases of a job per state (a case of a cancelled job that had not finished counts as
/// cancelled).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    pub queued: i64,
    pub running: i64,
    pub done: i64,
    pub failed: i64,
    pub cancelled: i64,
}

impl Counts {
    pub fn total(&self) -> i64 {
        self.queued + self.running + self.done + self.failed + self.cancelled
    }
    /// Every case has reached an end state.
    pub fn finished(&self) -> bool {
        self.queued == 0 && self.running == 0
    }
}

/// What a job's progress and ETA are computed from, aggregated in SQL so a page of jobs needs
/// no case rows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JobAgg {
    pub counts: Counts,
    /// Σ progress (clamped to 0…1) of the running cases.
    pub running_progress: f64,
    /// Σ and number of the wall times of the done cases that have one.
    pub done_wall_sum_s: f64,
    pub done_wall_n: i64,
}

/// One case of a job, with its result columns and this job's objectives.
#[derive(Clone, Debug, Serialize, Deserialize, sqlx::FromRow)]
pub struct JobCaseRow {
    pub job_id: String,
    pub case_id: String,
    pub ord: i64,
    pub params_json: String,
    pub spec_json: String,
    /// `cancelled` when the job was cancelled before the case finished.
    #[sqlx(try_from = "String")]
    pub state: CaseState,
    pub attempts: i64,
    pub max_attempts: i64,
    pub progress: Option<f64>,
    pub phase: Option<String>,
    pub worker: Option<String>,
    pub error_kind: Option<String>,
    pub error: Option<String>,
    pub started_at: Option<f64>,
    pub finished_at: Option<f64>,
    pub completions: i64,
    pub mass_flow_g_s: Option<f64>,
    pub mass_flow_se_g_s: Option<f64>,
    pub wall_time_s: Option<f64>,
    pub a0: Option<f64>,
    pub a1: Option<f64>,
    pub b0: Option<f64>,
    pub b1: Option<f64>,
    pub fit_error: Option<String>,
    pub mass_flow_rel_err: Option<f64>,
    pub within_tolerance: Option<bool>,
    pub vr_rmse_cm_s: Option<f64>,
    pub vr_rel_rmse: Option<f64>,
    pub chi2_per_dof: Option<f64>,
    pub n_bins: Option<i64>,
    pub r_min_cm: Option<f64>,
    pub r_max_cm: Option<f64>,
    pub score: Option<f64>,
    pub objectives_json: Option<String>,
    /// 0 for a grid case, k for one added by the k-th refinement round.
    pub round: i64,
}

/// A case as stored, whatever job it belongs to.
#[derive(Clone, Debug, Serialize, Deserialize, sqlx::FromRow)]
pub struct CaseRow {
    pub id: String,
    pub spec_json: String,
    #[sqlx(try_from = "String")]
    pub state: CaseState,
    pub attempts: i64,
    pub max_attempts: i64,
    pub error_kind: Option<String>,
    pub error: Option<String>,
    pub completions: i64,
    pub result_json: Option<String>,
    pub profile_csv: Option<String>,
    pub mass_flow_g_s: Option<f64>,
    pub a0: Option<f64>,
    pub a1: Option<f64>,
    pub b0: Option<f64>,
    pub b1: Option<f64>,
    pub fit_error: Option<String>,
}

/// A granted lease.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Lease {
    pub case_id: String,
    pub lease_token: String,
    pub spec_json: String,
    pub attempt: i64,
    pub expires_at: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeartbeatOutcome {
    /// The lease is renewed.
    Renewed,
    /// The lease is no longer this worker's (expired and given away, or the case finished).
    Lost,
    /// Every job of the case was cancelled: the worker may stop.
    Cancelled,
}

/// What a worker reports for a case.
#[derive(Clone, Debug)]
pub enum Outcome {
    Done(DoneResult),
    Failed {
        kind: String,
        error: String,
        /// Retrying gives the same failure (NaN, blown-up overlap, …).
        permanent: bool,
    },
}

#[derive(Clone, Debug, Default)]
pub struct DoneResult {
    pub result_json: String,
    pub profile_csv: String,
    pub mass_flow_g_s: f64,
    pub mass_flow_se_g_s: f64,
    pub wall_time_s: f64,
    pub fit: Option<[f64; 4]>,
    pub fit_error: Option<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CompleteOutcome {
    /// The case is done (or failed for good) with this result.
    Accepted,
    /// A retryable failure: the case is queued again.
    Requeued,
    /// The case already had its result; this one is ignored.
    Duplicate,
    /// A failure from an attempt whose lease expired: recorded on the attempt only.
    Stale,
    /// The lease token is none of this case's attempts: nothing is changed.
    Refused,
}

/// Objectives of one case against one job's measured data.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ObjectiveCols {
    pub mass_flow_rel_err: Option<f64>,
    pub within_tolerance: Option<bool>,
    pub vr_rmse_cm_s: Option<f64>,
    pub vr_rel_rmse: Option<f64>,
    pub chi2_per_dof: Option<f64>,
    pub n_bins: Option<i64>,
    pub r_min_cm: Option<f64>,
    pub r_max_cm: Option<f64>,
    pub score: Option<f64>,
    pub objectives_json: Option<String>,
}
