//! The calibration service's orchestration, free of HTTP: a job's grid stored as cases, the
//! objectives and the ranking as results arrive ([`jobs`]), the diagnosis state machine
//! ([`diagnosis`]), what the figures are drawn from ([`figures`]), the housekeeping loop that
//! expires leases and advances jobs and diagnoses ([`housekeeping`]), a job's cases as one
//! table for pandas ([`table`]), and the worker
//! launchers: local processes ([`local`]) or Slurm job arrays ([`slurm`]).
//!
//! Every decision is a row in the store, so a restarted scheduler picks up where it stopped;
//! [`Scheduler`] holds only the store, the settings and what the launchers are told now.
//! Failures are [`Error`]s, domain facts that the API maps to status codes in one place.
//! CPU work (fits, objectives, attribution, drawing) runs on the blocking pool
//! ([`off_async`]).

pub mod diagnosis;
mod error;
pub mod figures;
pub mod housekeeping;
pub mod jobs;
mod launcher;
pub mod local;
pub mod slurm;
pub mod table;
pub mod views;

use std::collections::{HashMap, HashSet};
use std::sync::atomic::AtomicU64;
use std::sync::{Arc, Mutex};

pub use error::{off_async, Error, Result};
pub use jobs::{job_view, ranking_of, submit, JobView, Submitted};
pub use launcher::Launcher;
pub use local::{worker_environment, LocalLauncher, WORKER_ENV};
pub use slurm::{SlurmConfig, SlurmError};

/// The default refinement batch: the two cores of the machine the project is built on.
pub const DEFAULT_REFINE_BATCH: usize = 2;

/// The limits the scheduler keeps.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    /// A lease not renewed within this many seconds expires and the case is queued again.
    pub lease_secs: f64,
    /// Largest grid a job may expand to.
    pub max_cases: usize,
    /// Most cases queued or running over all jobs: a job that would take the queue past it
    /// is refused ([`Error::QueueFull`]) until the queue drains.
    pub max_open_cases: usize,
    /// Cases per refinement round when a job does not say (issue 19): the workers that will
    /// be free when a round is proposed, since every case of the job has then finished.
    pub refine_batch: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            lease_secs: 30.0,
            max_cases: calib::DEFAULT_MAX_CASES,
            max_open_cases: 10 * calib::DEFAULT_MAX_CASES,
            refine_batch: DEFAULT_REFINE_BATCH,
        }
    }
}

/// The scheduler: the store it decides in, its settings, and what the launchers are told.
pub struct Scheduler {
    pub store: store::Store,
    pub settings: Settings,
    /// Poked when a job is created, cancelled or deleted, so a launcher that sizes its
    /// capacity per job (Slurm) acts now rather than at its next periodic check.
    pub wake: tokio::sync::Notify,
    /// Slurm job ids whose workers asked for a lease (since this scheduler started): an array
    /// that ends without ever asking had workers that could not start or reach the API.
    pub slurm_contacts: Mutex<HashSet<String>>,
    /// Jobs created since start (users' and diagnoses' child jobs), for `/metrics`.
    pub jobs_created: AtomicU64,
    /// Each job's measured field, parsed once ([`jobs::measured`]): a stored job never
    /// changes its measured data.
    measured: Mutex<HashMap<String, Arc<profile::Profile>>>,
    /// Each job's posterior with the finished cases it was drawn from ([`jobs::posterior`]):
    /// the dashboard's three posterior figures and the report share one MCMC run until
    /// another case finishes.
    posteriors: Mutex<HashMap<String, (usize, Arc<calib::PosteriorReport>)>>,
}

impl Scheduler {
    pub fn new(store: store::Store, settings: Settings) -> Self {
        Self {
            store,
            settings,
            wake: Default::default(),
            slurm_contacts: Default::default(),
            jobs_created: AtomicU64::new(0),
            measured: Default::default(),
            posteriors: Default::default(),
        }
    }

    /// Records that a worker of Slurm job `slurm_job_id` asked for a lease.
    pub fn slurm_contact(&self, slurm_job_id: &str) {
        if let Ok(mut seen) = self.slurm_contacts.lock() {
            seen.insert(slurm_job_id.to_string());
        }
    }
}
