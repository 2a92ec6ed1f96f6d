//! What can go wrong in the Slurm launcher.

use std::path::PathBuf;

/// A bad Slurm launcher setting, or a Slurm command that failed.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    #[error("slurm.{field}: {reason}")]
    Invalid { field: &'static str, reason: String },
    #[error("{command}: {reason}")]
    Command { command: String, reason: String },
    #[error("writing {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Store(#[from] store::Error),
}
