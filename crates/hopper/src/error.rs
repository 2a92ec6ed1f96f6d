//! Errors of the hopper crate. A run that fails says why as data the service can store.

use serde::Serialize;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is out of range or malformed; `field` is its key.
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
    #[error(transparent)]
    Dem(#[from] dem::Error),
    /// The run went wrong physically; retrying the same case would fail the same way.
    #[error("{kind}: {detail}")]
    Failed { kind: FailureKind, detail: String },
    #[error("{context}: {source}")]
    Io {
        context: String,
        #[source]
        source: std::io::Error,
    },
    /// A bed or flowing-state file that cannot be read as one.
    #[error("state file {path}: {reason}")]
    StateFile { path: String, reason: String },
    /// Stopped on request (`RunOptions::cancel`) at simulated time `sim_time_s`.
    #[error("cancelled at t = {sim_time_s:.3} s")]
    Cancelled { sim_time_s: f64 },
}

/// Why a run failed, as a stable key.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    NonFinite,
    BlownUpOverlap,
    NotSettled,
    NoFlow,
}

impl std::fmt::Display for FailureKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FailureKind::NonFinite => "non_finite",
            FailureKind::BlownUpOverlap => "blown_up_overlap",
            FailureKind::NotSettled => "not_settled",
            FailureKind::NoFlow => "no_flow",
        })
    }
}

impl Error {
    pub fn invalid(field: &str, reason: impl Into<String>) -> Self {
        Error::Invalid {
            field: field.to_string(),
            reason: reason.into(),
        }
    }

    pub fn invalid_owned(field: String, reason: String) -> Self {
        Error::Invalid { field, reason }
    }

    pub fn io(context: impl Into<String>, source: std::io::Error) -> Self {
        Error::Io {
            context: context.into(),
            source,
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
