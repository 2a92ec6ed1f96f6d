//! Why a figure could not be drawn.

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// plotters refused (a degenerate range, a write into the string that failed).
    #[error("drawing {figure}: {reason}")]
    Draw {
        figure: &'static str,
        reason: String,
    },
    /// No figure has this key.
    #[error("no figure named {0:?}")]
    UnknownFigure(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
