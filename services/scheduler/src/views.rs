//! What the service shows of cases: typed views, serialised as the API's JSON (`GET
//! /v1/jobs/{id}/cases`, `GET /v1/cases/{id}`) and read by the report. Field names are the
//! API's promise (`openapi.yaml`): paper units in the names, states as their text.

use serde::Serialize;
use serde_json::Value;
use store::{AttemptRow, CaseRow, JobCaseRow};
use wire::CaseState;

/// Where a case ran: the attempt whose result was taken (else the latest), and every attempt
/// with its outcome.
#[derive(Clone, Debug, Serialize)]
pub struct Placement {
    pub host: Option<String>,
    pub slurm_job_id: Option<String>,
    pub slurm_array_task_id: Option<i64>,
    pub runs: Vec<AttemptRow>,
}

impl Placement {
    /// From the case's attempts, oldest first.
    pub fn of(runs: Vec<AttemptRow>) -> Self {
        let main = runs
            .iter()
            .rev()
            .find(|a| a.outcome == "done" || a.outcome == "failed")
            .or(runs.last());
        Placement {
            host: main.and_then(|a| a.host.clone()),
            slurm_job_id: main.and_then(|a| a.slurm_job_id.clone()),
            slurm_array_task_id: main.and_then(|a| a.slurm_array_task_id),
            runs,
        }
    }
}

/// Stored JSON text as a value (`null` when absent or unreadable: a view never fails on it).
fn json_of(text: Option<&str>) -> Value {
    text.and_then(|t| serde_json::from_str(t).ok())
        .unwrap_or(Value::Null)
}

/// A case of a job, with its result columns and this job's objectives.
#[derive(Clone, Debug, Serialize)]
pub struct JobCaseView {
    pub case_id: String,
    pub ord: i64,
    /// The grid point: the axes the job varies, with this case's values.
    pub params: Value,
    pub state: CaseState,
    pub attempts: i64,
    pub max_attempts: i64,
    pub progress: Option<f64>,
    pub phase: Option<String>,
    pub worker: Option<String>,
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
    pub objectives: Value,
    pub error_kind: Option<String>,
    pub error: Option<String>,
    /// Absent where the caller did not read the attempts (the report).
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub placement: Option<Placement>,
}

impl JobCaseView {
    pub fn of(r: &JobCaseRow, placement: Option<Placement>) -> Self {
        JobCaseView {
            case_id: r.case_id.clone(),
            ord: r.ord,
            params: json_of(Some(&r.params_json)),
            state: r.state,
            attempts: r.attempts,
            max_attempts: r.max_attempts,
            progress: r.progress,
            phase: r.phase.clone(),
            worker: r.worker.clone(),
            started_at: r.started_at,
            finished_at: r.finished_at,
            completions: r.completions,
            mass_flow_g_s: r.mass_flow_g_s,
            mass_flow_se_g_s: r.mass_flow_se_g_s,
            wall_time_s: r.wall_time_s,
            a0: r.a0,
            a1: r.a1,
            b0: r.b0,
            b1: r.b1,
            fit_error: r.fit_error.clone(),
            objectives: json_of(r.objectives_json.as_deref()),
            error_kind: r.error_kind.clone(),
            error: r.error.clone(),
            placement,
        }
    }
}

/// The bulky parts of a stored result that the summary view of a case leaves out (its
/// figures come as SVG).
pub const RESULT_ARRAYS: [&str; 4] = ["profile", "profile_bulk", "maps", "mass_flow_series"];

/// One case, whatever job it belongs to (`GET /v1/cases/{id}`).
#[derive(Clone, Debug, Serialize)]
pub struct CaseView {
    pub case_id: String,
    pub state: CaseState,
    pub attempts: i64,
    pub max_attempts: i64,
    pub completions: i64,
    /// The complete case spec.
    pub spec: Value,
    pub mass_flow_g_s: Option<f64>,
    pub a0: Option<f64>,
    pub a1: Option<f64>,
    pub b0: Option<f64>,
    pub b1: Option<f64>,
    pub fit_error: Option<String>,
    pub error_kind: Option<String>,
    pub error: Option<String>,
    /// The run's result (`hopper::RunResult`), without [`RESULT_ARRAYS`] in the summary view.
    pub result: Value,
    #[serde(flatten)]
    pub placement: Placement,
}

impl CaseView {
    pub fn of(c: &CaseRow, placement: Placement, summary: bool) -> Self {
        let mut result = json_of(c.result_json.as_deref());
        if summary {
            if let Value::Object(m) = &mut result {
                for k in RESULT_ARRAYS {
                    m.remove(k);
                }
            }
        }
        CaseView {
            case_id: c.id.clone(),
            state: c.state,
            attempts: c.attempts,
            max_attempts: c.max_attempts,
            completions: c.completions,
            spec: json_of(Some(&c.spec_json)),
            mass_flow_g_s: c.mass_flow_g_s,
            a0: c.a0,
            a1: c.a1,
            b0: c.b0,
            b1: c.b1,
            fit_error: c.fit_error.clone(),
            error_kind: c.error_kind.clone(),
            error: c.error.clone(),
            result,
            placement,
        }
    }
}

/// A page of a list: the items, how many there are in all, and the page's bounds.
#[derive(Clone, Debug, Serialize)]
pub struct Page<T> {
    #[serde(flatten)]
    pub items: T,
    pub total: i64,
    pub limit: i64,
    pub offset: i64,
}

/// `GET /v1/jobs`'s items.
#[derive(Clone, Debug, Serialize)]
pub struct Jobs {
    pub jobs: Vec<crate::JobView>,
}

/// `GET /v1/jobs/{id}/cases`'s items.
#[derive(Clone, Debug, Serialize)]
pub struct JobCases {
    pub job_id: String,
    pub cases: Vec<JobCaseView>,
}
