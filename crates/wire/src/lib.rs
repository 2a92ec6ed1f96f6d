//! The service's vocabulary on every seam, free of IO: the states of jobs, cases and
//! diagnoses ([`state`]), shared by the store (its `state` columns), the scheduler, the API's
//! views and the CLI; and what workers and the API say to each other ([`worker`]): a lease
//! carries the typed [`hopper::CaseSpec`], a result a typed summary beside the full run.

pub mod json;
mod slurm_time;
pub mod state;
pub mod worker;

pub use state::{
    CaseState, DiagnosisState, HeartbeatStatus, JobState, Outcome, ResultStatus, UnknownState,
};
pub use worker::*;
