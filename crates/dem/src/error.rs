//! Errors raised when a DEM system is built (never while it steps).

/// Why a system could not be built. Each variant names the offending parameter.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum Error {
    #[error("{field}: {reason}")]
    Invalid { field: &'static str, reason: String },
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

pub(crate) fn invalid(field: &'static str, reason: impl Into<String>) -> Error {
    Error::Invalid {
        field,
        reason: reason.into(),
    }
}
