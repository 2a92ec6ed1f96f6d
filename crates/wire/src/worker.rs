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
    /// The complete case spec (`hopper::CaseSpec`).
    pub spec: Value,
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
