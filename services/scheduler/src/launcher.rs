//! Where the workers come from: local processes ([`crate::local`]) or Slurm job arrays
//! ([`crate::slurm`]).

use crate::local::LocalLauncher;
use crate::slurm::SlurmConfig;

/// Where the workers come from.
#[derive(Clone, Debug)]
pub enum Launcher {
    /// Worker processes on this machine, restarted when they exit.
    Local(LocalLauncher),
    /// Slurm job arrays of workers, one per job, sized by its open cases, topped up when
    /// capacity is lost and scancelled with the job.
    Slurm(Box<SlurmConfig>),
}

impl Launcher {
    /// `workers` local copies of this executable's `worker` subcommand.
    pub fn current_exe(
        workers: usize,
        threads: usize,
        bed_dir: std::path::PathBuf,
    ) -> std::io::Result<Self> {
        Ok(Self::Local(LocalLauncher::current_exe(
            workers, threads, bed_dir,
        )?))
    }
}
