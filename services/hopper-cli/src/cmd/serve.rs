//! `hopper serve`: the calibration API with its workers: local processes, or Slurm job
//! arrays (`--launcher slurm`).

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use anyhow::Context;

#[derive(clap::Args)]
pub struct ServeArgs {
    /// Address to listen on (port 0: any free port; the address is printed).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// SQLite database file.
    #[arg(long, default_value = "hopper.db")]
    pub db: PathBuf,
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Where workers come from: `local` processes, or `slurm` job arrays (one per job).
    #[arg(long, value_enum, default_value_t = LauncherKind::Local)]
    pub launcher: LauncherKind,
    #[command(flatten)]
    pub slurm: SlurmArgs,
    /// Listen on a non-loopback address without both tokens. Anyone who can reach the
    /// address can then create, delete and forge jobs; logged as insecure at start.
    #[arg(long)]
    pub insecure_no_auth: bool,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum LauncherKind {
    Local,
    Slurm,
}

/// The Slurm launcher's settings: a `[slurm]` table in `--slurm-config FILE` (every field of
/// `api::SlurmConfig`), and flags that override it.
#[derive(clap::Args, Clone, Debug)]
pub struct SlurmArgs {
    /// TOML file with a `[slurm]` table (array_size, cpus_per_task, time, partition, account,
    /// extra_sbatch, setup, api_url, worker_command, bed_dir, script_dir, poll_secs, …).
    #[arg(long, value_name = "FILE")]
    pub slurm_config: Option<PathBuf>,
    /// Most array tasks live at once per job.
    #[arg(long)]
    pub slurm_array_size: Option<usize>,
    /// CPUs per task (the threads of each worker's case).
    #[arg(long)]
    pub slurm_cpus_per_task: Option<usize>,
    /// Walltime per task (`--time`), e.g. 04:00:00.
    #[arg(long)]
    pub slurm_time: Option<String>,
    #[arg(long)]
    pub slurm_partition: Option<String>,
    #[arg(long)]
    pub slurm_account: Option<String>,
    /// One more `#SBATCH` line, e.g. `--mem=4G` (repeatable).
    #[arg(
        long = "slurm-extra",
        value_name = "SBATCH_OPTION",
        allow_hyphen_values = true
    )]
    pub slurm_extra: Vec<String>,
    /// A shell line run before the worker, e.g. `module load gcc` (repeatable).
    #[arg(long = "slurm-setup", value_name = "LINE", allow_hyphen_values = true)]
    pub slurm_setup: Vec<String>,
    /// The URL compute nodes reach this API at (default: the bound address).
    #[arg(long)]
    pub slurm_api_url: Option<String>,
    /// The worker program on the compute nodes (default: this executable), then `worker`.
    #[arg(long)]
    pub slurm_worker_bin: Option<PathBuf>,
    /// Batch scripts and task logs (default: `slurm/` next to the database).
    #[arg(long)]
    pub slurm_script_dir: Option<PathBuf>,
    /// Seconds between checks of squeue against the open cases.
    #[arg(long)]
    pub slurm_poll_secs: Option<f64>,
    /// Seconds a worker waits for a case before it exits.
    #[arg(long)]
    pub slurm_idle_secs: Option<f64>,
    /// Seconds kept free at the end of a task's walltime.
    #[arg(long)]
    pub slurm_walltime_margin_secs: Option<f64>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SlurmFile {
    #[serde(default)]
    slurm: api::SlurmConfig,
}

impl SlurmArgs {
    /// The file's settings with the flags on top; relative paths made absolute (the batch
    /// scripts run elsewhere), the bed cache and script directory defaulted next to `db`.
    pub fn config(&self, db: &Path, bed_dir: PathBuf) -> anyhow::Result<api::SlurmConfig> {
        let mut c = match &self.slurm_config {
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .with_context(|| format!("reading {}", p.display()))?;
                toml::from_str::<SlurmFile>(&text)
                    .with_context(|| format!("Slurm settings {}", p.display()))?
                    .slurm
            }
            None => api::SlurmConfig {
                script_dir: PathBuf::new(),
                ..Default::default()
            },
        };
        macro_rules! flag {
            ($flag:ident => $field:ident) => {
                if let Some(v) = &self.$flag {
                    c.$field = v.clone();
                }
            };
            ($flag:ident => Some $field:ident) => {
                if let Some(v) = &self.$flag {
                    c.$field = Some(v.clone());
                }
            };
        }
        flag!(slurm_array_size => array_size);
        flag!(slurm_cpus_per_task => cpus_per_task);
        flag!(slurm_time => time);
        flag!(slurm_partition => Some partition);
        flag!(slurm_account => Some account);
        flag!(slurm_api_url => Some api_url);
        flag!(slurm_script_dir => script_dir);
        flag!(slurm_poll_secs => poll_secs);
        flag!(slurm_idle_secs => Some idle_secs);
        flag!(slurm_walltime_margin_secs => walltime_margin_secs);
        c.extra_sbatch.extend(self.slurm_extra.iter().cloned());
        c.setup.extend(self.slurm_setup.iter().cloned());
        if let Some(bin) = &self.slurm_worker_bin {
            c.worker_command = vec![absolute(bin)?.display().to_string(), "worker".into()];
        }
        if c.script_dir.as_os_str().is_empty() {
            c.script_dir = db_dir(db).join("slurm");
        }
        c.script_dir = absolute(&c.script_dir)?;
        c.bed_dir = Some(absolute(c.bed_dir.as_deref().unwrap_or(&bed_dir))?);
        c.validate()?;
        Ok(c)
    }
}

fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("resolving {}", p.display()))
}

/// The folder of the database file (`.` for a bare name).
fn db_dir(db: &Path) -> PathBuf {
    db.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

/// Settings shared by `serve` and `calibrate`.
#[derive(clap::Args, Clone)]
pub struct ServiceArgs {
    /// Local worker processes (default: cores / threads).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Threads per case.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Seconds a lease lasts unless renewed.
    #[arg(long, default_value_t = 30.0)]
    pub lease_secs: f64,
    /// Largest grid a job may have.
    #[arg(long, default_value_t = calib::DEFAULT_MAX_CASES)]
    pub max_cases: usize,
    /// Most cases queued or running over all jobs (a job past it is refused with 429).
    #[arg(long, default_value_t = 10 * calib::DEFAULT_MAX_CASES)]
    pub max_open_cases: usize,
    /// Largest request body on user routes, bytes.
    #[arg(long, default_value_t = 4 << 20)]
    pub body_limit: usize,
    /// Bearer token required on user routes.
    #[arg(long, env = "HOPPER_USER_TOKEN", hide_env_values = true)]
    pub user_token: Option<String>,
    /// Bearer token required on worker routes.
    #[arg(long, env = "HOPPER_WORKER_TOKEN", hide_env_values = true)]
    pub worker_token: Option<String>,
    /// Bed cache of the local workers (default: $HOPPER_BED_DIR, else `.hopper-beds` next to
    /// the database).
    #[arg(long)]
    pub bed_dir: Option<PathBuf>,
}

impl ServiceArgs {
    pub fn config(&self) -> api::Config {
        api::Config {
            lease_secs: self.lease_secs,
            max_cases: self.max_cases,
            max_open_cases: self.max_open_cases,
            body_limit: self.body_limit,
            // An empty variable (compose's `${X:-}`) means no token.
            user_token: self.user_token.clone().filter(|t| !t.is_empty()),
            worker_token: self.worker_token.clone().filter(|t| !t.is_empty()),
            // A refinement round is proposed when every case has finished: the local
            // workers are then all free.
            refine_batch: self.local_workers(),
            ..Default::default()
        }
    }

    /// The local workers `launcher` starts: `--workers`, else cores / threads.
    pub fn local_workers(&self) -> usize {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        self.workers.unwrap_or((cores / self.threads.max(1)).max(1))
    }

    pub fn launcher(&self, db: &Path) -> anyhow::Result<api::Launcher> {
        let threads = self.threads.max(1);
        api::Launcher::current_exe(self.local_workers(), threads, self.bed_dir(db))
            .context("locating this executable")
    }

    /// As `simulate`: `--bed-dir`, else $HOPPER_BED_DIR, else `.hopper-beds` next to the
    /// database.
    pub fn bed_dir(&self, db: &Path) -> PathBuf {
        self.bed_dir.clone().unwrap_or_else(|| {
            std::env::var_os("HOPPER_BED_DIR")
                .map_or_else(|| db_dir(db).join(".hopper-beds"), PathBuf::from)
        })
    }
}

pub fn run(args: ServeArgs) -> anyhow::Result<std::process::ExitCode> {
    let rt = tokio::runtime::Runtime::new().context("tokio runtime")?;
    rt.block_on(async move {
        let (launcher, what) = match args.launcher {
            LauncherKind::Local => {
                let l = args.service.launcher(&args.db)?;
                let n = match &l {
                    api::Launcher::Local(l) => l.workers,
                    api::Launcher::Slurm(_) => 0,
                };
                (l, format!("{n} local worker(s)"))
            }
            LauncherKind::Slurm => {
                let c = args
                    .slurm
                    .config(&args.db, args.service.bed_dir(&args.db))?;
                let what = format!(
                    "Slurm arrays of up to {} task(s) per job, {} CPU(s) and {} each, scripts in {}",
                    c.array_size,
                    c.cpus_per_task,
                    c.time,
                    c.script_dir.display()
                );
                (api::Launcher::Slurm(Box::new(c)), what)
            }
        };
        let config = api::Config {
            insecure_no_auth: args.insecure_no_auth,
            ..args.service.config()
        };
        if args.insecure_no_auth && !args.bind.ip().is_loopback() {
            eprintln!(
                "hopper serve: WARNING: --insecure-no-auth on {}: anyone who can reach it can \
                 create, delete and forge jobs",
                args.bind
            );
        }
        let server = api::start(&args.db, args.bind, config, Some(launcher)).await?;
        println!("listening on {}", server.url());
        eprintln!("hopper serve: {what}, database {}", args.db.display());
        shutdown_signal().await;
        eprintln!("hopper serve: shutting down");
        server.shutdown().await;
        Ok(std::process::ExitCode::SUCCESS)
    })
}

async fn shutdown_signal() {
    #[cfg(unix)]
    {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(s) => s,
                Err(_) => {
                    let _ = tokio::signal::ctrl_c().await;
                    return;
                }
            };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        slurm: SlurmArgs,
    }

    /// The deploy example parses and validates, and flags override it.
    #[test]
    fn deploy_example_and_flags() {
        let file = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../deploy/slurm/hopper-slurm.toml"
        );
        let cli = Cli::try_parse_from([
            "t",
            "--slurm-config",
            file,
            "--slurm-time",
            "02:00:00",
            "--slurm-extra",
            "--gres=gpu:0",
        ])
        .unwrap();
        let c = cli
            .slurm
            .config(Path::new("/data/h.db"), "/beds".into())
            .unwrap();
        assert_eq!(c.array_size, 27);
        assert_eq!(c.cpus_per_task, 8);
        assert_eq!(c.time, "02:00:00");
        assert_eq!(c.partition.as_deref(), Some("compute"));
        assert_eq!(
            c.extra_sbatch.last().map(String::as_str),
            Some("--gres=gpu:0")
        );
        assert_eq!(c.bed_dir, Some(PathBuf::from("/shared/hopper/beds")));
        assert_eq!(c.script_dir, PathBuf::from("/shared/hopper/slurm"));
        // Without a file: defaults, the script directory next to the database.
        let c = Cli::try_parse_from(["t"])
            .unwrap()
            .slurm
            .config(Path::new("/data/h.db"), "/beds".into())
            .unwrap();
        assert_eq!(c.script_dir, PathBuf::from("/data/slurm"));
        assert_eq!(c.bed_dir, Some(PathBuf::from("/beds")));
        // A bad value names its field.
        let err = Cli::try_parse_from(["t", "--slurm-time", "soon"])
            .unwrap()
            .slurm
            .config(Path::new("h.db"), "/beds".into())
            .unwrap_err();
        assert!(format!("{err:#}").contains("slurm.time"), "{err:#}");
    }
}
