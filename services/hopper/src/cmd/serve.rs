//! `hopper serve`: the calibration API with its local worker processes.

use std::net::SocketAddr;
use std::path::PathBuf;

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
            body_limit: self.body_limit,
            // An empty variable (compose's `${X:-}`) means no token.
            user_token: self.user_token.clone().filter(|t| !t.is_empty()),
            worker_token: self.worker_token.clone().filter(|t| !t.is_empty()),
            ..Default::default()
        }
    }

    pub fn launcher(&self, db: &std::path::Path) -> anyhow::Result<api::Launcher> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads = self.threads.max(1);
        let workers = self.workers.unwrap_or((cores / threads).max(1));
        // As `simulate`: $HOPPER_BED_DIR, else `.hopper-beds` next to the database.
        let bed_dir = self.bed_dir.clone().unwrap_or_else(|| {
            std::env::var_os("HOPPER_BED_DIR").map_or_else(
                || {
                    db.parent()
                        .filter(|p| !p.as_os_str().is_empty())
                        .map_or_else(|| PathBuf::from(".hopper-beds"), |p| p.join(".hopper-beds"))
                },
                PathBuf::from,
            )
        });
        api::Launcher::current_exe(workers, threads, bed_dir)
    }
}

pub fn run(args: ServeArgs) -> anyhow::Result<std::process::ExitCode> {
    let rt = tokio::runtime::Runtime::new().context("tokio runtime")?;
    rt.block_on(async move {
        let launcher = args.service.launcher(&args.db)?;
        let workers = launcher.workers;
        let server = api::start(&args.db, args.bind, args.service.config(), Some(launcher)).await?;
        println!("listening on {}", server.url());
        eprintln!(
            "hopper serve: {} local worker(s), database {}",
            workers,
            args.db.display()
        );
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
