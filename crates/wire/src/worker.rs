//! What workers and the API say to each other (`/v1/worker/...`).
//!
//! Each body is one JSON object; `openapi.yaml` describes the same shapes.

use serde::{Deserialize, Serialize};
use serde_json::Value;

pub use crate::slurm_time::slurm_duration_secs;

/// Where a worker runs: its host and, under Slurm, its job and array index. Sent with
/// every lease, heartbeat and result so the views can say where each attempt ran.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    #[serde(default)]
    pub host: Option<String>,
    /// `SLURM_ARRAY_JOB_ID` for an array task (what `sbatch` printed), else `SLURM_JOB_ID`.
    #[serde(default)]
    pub slurm_job_id: Option<String>,
    /// `SLURM_ARRAY_TASK_ID`.
    #[serde(default, deserialize_with = "crate::json::integer::option")]
    pub slurm_array_task_id: Option<i64>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaseRequest {
    /// A name for the worker (host:pid), shown on the case while it runs.
    pub worker: String,
    /// Lease only this job's cases (the Slurm launcher's workers serve one job each).
    #[serde(default)]
    pub job_id: Option<String>,
    /// Seconds of walltime the worker has left for a case: a case of a job whose finished
    /// cases took longer is not leased (it would be killed mid-run and burn an attempt).
    #[serde(default)]
    pub time_left_s: Option<f64>,
    #[serde(default, deserialize_with = "crate::json::object::option")]
    pub placement: Option<Placement>,
    /// The worker's `hopper::SIMULATOR_VERSION`: an API of another version refuses it.
    #[serde(default)]
    pub simulator_version: Option<String>,
}

/// A worker hands its live lease back unfinished (`POST /v1/worker/cases/{id}/release`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReleaseRequest {
    pub lease_token: String,
}

/// Set on a `204` lease answer when queued cases exist but none fits the worker's
/// `time_left_s`: the longest finished case of the job, in seconds.
pub const EXPECTED_CASE_SECS_HEADER: &str = "hopper-expected-case-secs";

/// Set on a `204` lease answer to a worker bound to a job (`job_id`) that has nothing
/// queued or running any more (done, cancelled or deleted): the worker exits now rather
/// than wait out its idle time on a batch allocation.
pub const JOB_FINISHED_HEADER: &str = "hopper-job-finished";

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LeaseResponse {
    pub case_id: String,
    pub lease_token: String,
    /// The complete case spec, as the API stored it when the job was planned.
    pub spec: hopper::CaseSpec,
    pub attempt: i64,
    /// The lease lasts this long unless renewed; heartbeat every `heartbeat_secs`.
    pub lease_secs: f64,
    pub heartbeat_secs: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeartbeatRequest {
    pub lease_token: String,
    #[serde(default)]
    pub progress: Option<f64>,
    #[serde(default)]
    pub phase: Option<String>,
    #[serde(default, deserialize_with = "crate::json::object::option")]
    pub placement: Option<Placement>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct HeartbeatResponse {
    /// `renewed`, `lost` (the lease is gone) or `cancelled` (no live job wants the case).
    pub status: String,
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct Fit {
    pub a0: f64,
    pub a1: f64,
    pub b0: f64,
    pub b1: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResultRequest {
    pub lease_token: String,
    /// `done` or `failed`.
    pub outcome: String,
    /// The run's `hopper::RunResult` (done).
    #[serde(default)]
    pub result: Option<Value>,
    #[serde(default)]
    pub profile_csv: Option<String>,
    #[serde(default, deserialize_with = "crate::json::object::option")]
    pub fit: Option<Fit>,
    #[serde(default)]
    pub fit_error: Option<String>,
    /// Failed: a stable key (`non_finite`, `blown_up_overlap`, `no_flow`, `io`, …).
    #[serde(default)]
    pub error_kind: Option<String>,
    #[serde(default)]
    pub error: Option<String>,
    /// Failed: retrying would fail the same way.
    #[serde(default)]
    pub permanent: bool,
    #[serde(default, deserialize_with = "crate::json::object::option")]
    pub placement: Option<Placement>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ResultResponse {
    /// `accepted`, `requeued` or `duplicate`.
    pub status: String,
}

/// What the service reads of a run's result (`hopper::RunResult`, posted whole as `result`
/// and stored whole): a typed view of the same JSON, so the result route, the objectives and
/// the diagnosis read one definition instead of picking keys each.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub simulator_version: String,
    pub mass_flow_g_s: f64,
    #[serde(default)]
    pub mass_flow_se_g_s: Option<f64>,
    #[serde(default)]
    pub wall_time_s: Option<f64>,
    #[serde(default)]
    pub mass_flow: FlowFlags,
    #[serde(default)]
    pub reentry: ReentryFlags,
}

/// `result.mass_flow`: whether ṁ(t) passed the steadiness test.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FlowFlags {
    #[serde(default)]
    pub steady: Option<bool>,
}

/// `result.reentry`: whether recycled beads found their landing zone blocked.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReentryFlags {
    #[serde(default)]
    pub blocked: Option<bool>,
}

impl RunSummary {
    /// The summary of a stored or posted result; the error names the field (`result.…`).
    pub fn of(result: &Value) -> Result<Self, (String, String)> {
        if !result.is_object() {
            return Err(("result".into(), "must be a JSON object".into()));
        }
        serde_path_to_error::deserialize(result).map_err(|e| {
            let reason = e.inner().to_string();
            // A missing key is reported at its parent: name the key itself.
            let missing = reason
                .strip_prefix("missing field `")
                .and_then(|r| r.split('`').next());
            let mut field = String::from("result");
            for part in [e.path().to_string(), missing.unwrap_or(".").to_string()] {
                if part != "." {
                    field = format!("{field}.{part}");
                }
            }
            (field, reason)
        })
    }

    /// The summary of stored result text (`None` when it does not read).
    pub fn of_text(text: &str) -> Option<Self> {
        serde_json::from_str(text).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_summary_reads_a_run_result_and_names_a_bad_field() {
        let v = serde_json::json!({
            "simulator_version": "x+6", "mass_flow_g_s": 98.5, "mass_flow_se_g_s": 0.2,
            "wall_time_s": 8.0, "mass_flow": {"steady": true, "series": [1, 2]},
            "reentry": {"blocked": false}, "profile": []
        });
        let s = RunSummary::of(&v).expect("reads");
        assert_eq!(s.mass_flow_g_s, 98.5);
        assert_eq!(
            (s.mass_flow.steady, s.reentry.blocked),
            (Some(true), Some(false))
        );
        let bad = serde_json::json!({"simulator_version": "x", "mass_flow_g_s": "fast"});
        let (field, _) = RunSummary::of(&bad).expect_err("a string ṁ");
        assert_eq!(field, "result.mass_flow_g_s");
        let (field, _) =
            RunSummary::of(&serde_json::json!({"mass_flow_g_s": 1.0})).expect_err("no version");
        assert_eq!(field, "result.simulator_version");
        let (field, _) = RunSummary::of(&serde_json::json!([1])).expect_err("not an object");
        assert_eq!(field, "result");
    }
}
