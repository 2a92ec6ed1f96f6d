//! The Slurm launcher's settings (`hopper serve --launcher slurm`, the `[slurm]` table of
//! `--slurm-config FILE`), checked before anything is submitted.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::error::SlurmError;

/// Settings of the Slurm launcher (`hopper serve --launcher slurm`, the `[slurm]` table of
/// `--slurm-config FILE`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmConfig {
    /// Most tasks live at once per job (the first array has min(open cases, this) tasks).
    pub array_size: usize,
    /// `--cpus-per-task`; each worker runs its case on this many threads.
    pub cpus_per_task: usize,
    /// `--time`, the walltime of each task (`MM`, `HH:MM:SS`, `D-HH:MM:SS`, …).
    pub time: String,
    pub partition: Option<String>,
    pub account: Option<String>,
    /// More `#SBATCH` lines (`--mem=4G`, `--qos=long`, `#SBATCH --constraint=avx2`).
    pub extra_sbatch: Vec<String>,
    /// Shell lines run before the worker starts (`module load …`, `export …`).
    pub setup: Vec<String>,
    /// The URL compute nodes reach the API at (default: the bound address, with this host's
    /// name for an unspecified one).
    pub api_url: Option<String>,
    /// The worker program and the arguments before `--api` (default: this executable,
    /// `worker`); it must exist at that path on the compute nodes.
    pub worker_command: Vec<String>,
    /// Bed cache on a file system the compute nodes share.
    pub bed_dir: Option<PathBuf>,
    /// Where the batch scripts and the tasks' logs (`logs/`) are written.
    pub script_dir: PathBuf,
    /// Seconds between checks of squeue against the open cases.
    pub poll_secs: f64,
    /// A worker exits after this long without a case (default: a lease and two checks, so a
    /// task submitted for a lost case waits for its lease to expire).
    pub idle_secs: Option<f64>,
    /// Seconds kept free at the end of a task's walltime for posting a result.
    pub walltime_margin_secs: f64,
    /// The Slurm commands (a wrapper may run them on a head node).
    pub sbatch: String,
    pub squeue: String,
    pub scancel: String,
}

impl Default for SlurmConfig {
    fn default() -> Self {
        Self {
            array_size: 16,
            cpus_per_task: 1,
            time: "01:00:00".into(),
            partition: None,
            account: None,
            extra_sbatch: Vec::new(),
            setup: Vec::new(),
            api_url: None,
            worker_command: Vec::new(),
            bed_dir: None,
            script_dir: PathBuf::from("slurm"),
            poll_secs: 30.0,
            idle_secs: None,
            walltime_margin_secs: 60.0,
            sbatch: "sbatch".into(),
            squeue: "squeue".into(),
            scancel: "scancel".into(),
        }
    }
}

fn invalid(field: &'static str, reason: impl Into<String>) -> SlurmError {
    SlurmError::Invalid {
        field,
        reason: reason.into(),
    }
}

impl SlurmConfig {
    /// Checks the settings before anything is submitted, naming the field at fault.
    pub fn validate(&self) -> Result<(), SlurmError> {
        if self.array_size == 0 {
            return Err(invalid("array_size", "must be at least 1"));
        }
        if self.cpus_per_task == 0 {
            return Err(invalid("cpus_per_task", "must be at least 1"));
        }
        let walltime = wire::slurm_duration_secs(&self.time).ok_or_else(|| {
            invalid(
                "time",
                format!("{:?} is not a Slurm duration (e.g. 01:00:00)", self.time),
            )
        })?;
        if walltime <= self.walltime_margin_secs {
            return Err(invalid(
                "time",
                format!(
                    "{walltime} s leaves nothing after walltime_margin_secs = {}",
                    self.walltime_margin_secs
                ),
            ));
        }
        if !(self.poll_secs > 0.0) {
            return Err(invalid("poll_secs", "must be > 0"));
        }
        if self.idle_secs.is_some_and(|s| !(s >= 0.0)) {
            return Err(invalid("idle_secs", "must be ≥ 0"));
        }
        for (field, v) in [("partition", &self.partition), ("account", &self.account)] {
            if v.as_deref()
                .is_some_and(|v| v.is_empty() || v.contains(char::is_whitespace))
            {
                return Err(invalid(field, "must be one word"));
            }
        }
        for (field, lines) in [("extra_sbatch", &self.extra_sbatch), ("setup", &self.setup)] {
            if lines.iter().any(|l| l.contains(['\n', '\r'])) {
                return Err(invalid(field, "one line per entry"));
            }
        }
        if self.extra_sbatch.iter().any(|l| l.trim().is_empty()) {
            return Err(invalid("extra_sbatch", "an entry is empty"));
        }
        Ok(())
    }

    pub(super) fn idle_secs(&self, lease_secs: f64) -> f64 {
        self.idle_secs
            .unwrap_or(lease_secs + 2.0 * self.poll_secs + 5.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_settings_name_their_field() {
        let bad = |c: SlurmConfig| match c.validate() {
            Err(SlurmError::Invalid { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        let d = SlurmConfig::default;
        assert_eq!(
            bad(SlurmConfig {
                array_size: 0,
                ..d()
            }),
            "array_size"
        );
        assert_eq!(
            bad(SlurmConfig {
                time: "soon".into(),
                ..d()
            }),
            "time"
        );
        assert_eq!(
            bad(SlurmConfig {
                time: "1".into(),
                ..d()
            }),
            "time"
        );
        assert_eq!(
            bad(SlurmConfig {
                partition: Some("a b".into()),
                ..d()
            }),
            "partition"
        );
        assert_eq!(
            bad(SlurmConfig {
                extra_sbatch: vec!["--a\n--b".into()],
                ..d()
            }),
            "extra_sbatch"
        );
        assert!(d().validate().is_ok());
    }
}
