//! Calibration jobs: the job request and its validation, the grid expanded into case specs
//! with deterministic ids, each case's objectives against the measured data, and the paper's
//! ranking (ṁ within a tolerance first, then the velocity-field error).
//!
//! No IO, no async: the API and the CLI call this; the store keeps what it returns.

mod objectives;
mod plan;
mod ranking;
mod refine;
mod refine_options;
mod request;

pub use objectives::*;
pub use plan::*;
pub use ranking::*;
pub use refine::*;
pub use refine_options::*;
pub use request::*;
pub use wire::json::{integer, object};

use serde::Serialize;

/// The bundled dataset id, the default measured data.
pub const DEFAULT_DATASET: &str = "gs15-d25-smooth";
/// The preset a job runs at unless it says otherwise: `standard`, the hopper that resolves the
/// field the paper compares (r up to 9 cm), since warm starts and adaptive measuring brought
/// its 27 cases within an hour on two cores (issue 18).
pub const DEFAULT_PRESET: &str = "standard";
/// Default cap on the cases of one job (the API may configure another).
pub const DEFAULT_MAX_CASES: usize = 1000;
pub const DEFAULT_MAX_ATTEMPTS: u32 = 3;

/// A bad request: the field (a dotted path into the job JSON) and why.
#[derive(Clone, Debug, PartialEq, Serialize, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct Invalid {
    pub field: String,
    pub reason: String,
}

impl Invalid {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

pub type Result<T, E = Invalid> = std::result::Result<T, E>;

#[cfg(test)]
mod tests;
