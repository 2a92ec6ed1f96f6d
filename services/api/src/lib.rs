//! The calibration service's HTTP API (axum, under `/v1`): users submit jobs and read their
//! state, ranking, diagnosis and figures; workers lease cases and post results. Only this
//! crate knows HTTP. What happens to a job — its cases, objectives, ranking, diagnosis and
//! workers — is the [`scheduler`] crate's; a route parses, checks bounds, calls it and maps
//! its [`scheduler::Error`] to a status code (in `error.rs`, the one place that does).
//! It also serves the dashboard at `/` and the figures as SVG.

pub mod auth;
pub mod bounds;
mod dashboard;
mod error;
mod guard;
mod routes;
pub mod serve;
mod server;

use std::sync::atomic::AtomicU64;
use std::sync::Arc;

pub use error::ApiError;
pub use routes::{router, routes, Access};
pub use scheduler::{
    worker_environment, Launcher, LocalLauncher, Scheduler, SlurmConfig, SlurmError, WORKER_ENV,
};
pub use server::{start, Server, SHUTDOWN_GRACE};

/// Settings of the API.
#[derive(Clone, Debug)]
pub struct Config {
    /// A lease not renewed within this many seconds expires and the case is queued again.
    pub lease_secs: f64,
    /// Largest grid a job may expand to.
    pub max_cases: usize,
    /// Most cases queued or running over all jobs: a job that would take the queue past it
    /// is refused (429 `queue_full`) until the queue drains.
    pub max_open_cases: usize,
    /// Largest request body on user routes (bytes).
    pub body_limit: usize,
    /// Largest request body on worker routes (results carry the whole run).
    pub result_body_limit: usize,
    /// Bearer token for user routes (none: open only if there is no worker token either;
    /// see [`auth`]).
    pub user_token: Option<String>,
    /// Bearer token for worker routes (the user token is accepted there too).
    pub worker_token: Option<String>,
    /// Listen beyond loopback without tokens (logged as insecure at start).
    pub insecure_no_auth: bool,
    /// Answer only to loopback `Host` names (set by [`start`] for a loopback bind: DNS
    /// rebinding cannot reach the API through a browser).
    pub loopback_hosts_only: bool,
    /// Header and body read timeouts and the connection cap of the server loop.
    pub limits: serve::Limits,
    /// Cases per refinement round when a job does not say (the local workers).
    pub refine_batch: usize,
}

impl Config {
    /// The limits the scheduler keeps, from these settings.
    pub fn scheduler_settings(&self) -> scheduler::Settings {
        scheduler::Settings {
            lease_secs: self.lease_secs,
            max_cases: self.max_cases,
            max_open_cases: self.max_open_cases,
            refine_batch: self.refine_batch,
        }
    }
}

impl Default for Config {
    fn default() -> Self {
        Self {
            lease_secs: 30.0,
            max_cases: calib::DEFAULT_MAX_CASES,
            max_open_cases: 10 * calib::DEFAULT_MAX_CASES,
            body_limit: 4 << 20,
            result_body_limit: 64 << 20,
            user_token: None,
            worker_token: None,
            insecure_no_auth: false,
            loopback_hosts_only: false,
            limits: serve::Limits::default(),
            refine_batch: scheduler::DEFAULT_REFINE_BATCH,
        }
    }
}

/// Counters for `/metrics`.
#[derive(Debug, Default)]
pub struct Metrics {
    pub http_requests: AtomicU64,
    pub leases: AtomicU64,
    pub heartbeats: AtomicU64,
    pub results_accepted: AtomicU64,
    pub results_duplicate: AtomicU64,
    pub results_requeued: AtomicU64,
    pub results_stale: AtomicU64,
    pub results_refused: AtomicU64,
    pub bad_requests: AtomicU64,
    /// Answers with a 5xx status (each is also logged as `server error`).
    pub server_errors: AtomicU64,
}

/// What the routes share: the scheduler (and through it the store), the API's settings and
/// its counters.
pub struct AppState {
    pub sched: Arc<Scheduler>,
    pub config: Config,
    pub metrics: Metrics,
}

impl AppState {
    /// The API over `store` with `config`; the scheduler takes its settings from it.
    pub fn new(store: store::Store, config: Config) -> Self {
        let sched = Scheduler::new(store, config.scheduler_settings());
        Self {
            sched: Arc::new(sched),
            config,
            metrics: Metrics::default(),
        }
    }
}

pub type SharedState = Arc<AppState>;
