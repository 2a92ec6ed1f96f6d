//! `Error`: every way a scheduler operation fails, as a domain fact. The API turns each into a
//! status code in one place (`api::ApiError: From<scheduler::Error>`); the CLI prints it.

use thiserror::Error;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, Error)]
pub enum Error {
    /// A request field is wrong (the job request, the diagnosis options).
    #[error("invalid_request: {field}: {reason}")]
    Invalid { field: String, reason: String },
    /// Accepting the job would take the queue past its limit; retry once it drains.
    #[error("queue_full: {reason}")]
    QueueFull { reason: String },
    /// Something asked for does not exist (a job, a case, a figure).
    #[error("not_found: {0}")]
    NotFound(String),
    /// The job is valid but not in a state the operation needs (not finished, nothing
    /// ranked).
    #[error("not_ready: {0}")]
    NotReady(String),
    /// The job's own stored data cannot be diagnosed (no measurement error, no residual).
    #[error("not_diagnosable: {field}: {reason}")]
    Undiagnosable { field: String, reason: String },
    /// A diagnosis step failed; the reason is stored as the diagnosis's `error`.
    #[error("diagnosis_failed: {0}")]
    DiagnosisFailed(String),
    #[error(transparent)]
    Store(#[from] store::Error),
    /// A figure could not be drawn.
    #[error(transparent)]
    Draw(report::Error),
    /// Stored data that does not read back (a corrupt spec or plan) or a task that panicked:
    /// never the caller's fault.
    #[error("internal: {0}")]
    Internal(String),
}

impl Error {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }

    pub fn undiagnosable(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Undiagnosable {
            field: field.into(),
            reason: reason.into(),
        }
    }

    pub fn internal(e: impl std::fmt::Display) -> Self {
        Self::Internal(e.to_string())
    }

    /// The reason without the code: what a diagnosis stores as its `error` and what the
    /// client reads beside the field.
    pub fn reason(&self) -> String {
        match self {
            Self::Invalid { reason, .. }
            | Self::QueueFull { reason }
            | Self::Undiagnosable { reason, .. } => reason.clone(),
            Self::NotFound(r)
            | Self::NotReady(r)
            | Self::DiagnosisFailed(r)
            | Self::Internal(r) => r.clone(),
            Self::Store(e) => e.to_string(),
            Self::Draw(e) => e.to_string(),
        }
    }
}

impl From<calib::Invalid> for Error {
    fn from(e: calib::Invalid) -> Self {
        Self::Invalid {
            field: e.field,
            reason: e.reason,
        }
    }
}

impl From<report::Error> for Error {
    fn from(e: report::Error) -> Self {
        match e {
            report::Error::UnknownFigure(k) => Self::NotFound(format!("figure {k}")),
            e => Self::Draw(e),
        }
    }
}

impl From<serde_json::Error> for Error {
    /// Only stored JSON is read or written by the scheduler (requests arrive parsed), so a
    /// JSON failure is an internal one.
    fn from(e: serde_json::Error) -> Self {
        Self::Internal(format!("stored JSON: {e}"))
    }
}

/// Runs CPU work — a fit, the objectives of a case, an attribution, a figure — on tokio's
/// blocking pool, so that it does not hold up the async threads that serve requests and
/// leases.
pub async fn off_async<T: Send + 'static>(work: impl FnOnce() -> T + Send + 'static) -> Result<T> {
    tokio::task::spawn_blocking(work)
        .await
        .map_err(|e| Error::Internal(format!("blocking task: {e}")))
}
