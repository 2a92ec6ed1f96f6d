//! Starting and stopping the API: the database and its lock, the HTTP loop, housekeeping and
//! the launcher's workers, and a bounded shutdown.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use tokio::sync::watch;

use crate::{auth, router, serve, AppState, Config, Launcher, SharedState};

/// How long a shutdown waits for open requests and the local workers.
pub const SHUTDOWN_GRACE: Duration = Duration::from_secs(10);

/// A running API server.
pub struct Server {
    pub addr: SocketAddr,
    pub state: SharedState,
    stop: watch::Sender<bool>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
    /// The exclusive lock on `<db>.lock`, held while the server runs (released by the OS
    /// however the process ends).
    _db_lock: std::fs::File,
}

impl Server {
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// Stops accepting requests, stops the local workers and closes the database. Bounded:
    /// requests still open after [`SHUTDOWN_GRACE`] (a client that never reads its answer)
    /// are dropped rather than holding the process up.
    pub async fn shutdown(self) {
        let _ = self.stop.send(true);
        let until = tokio::time::Instant::now() + SHUTDOWN_GRACE;
        for mut t in self.tasks {
            if tokio::time::timeout_at(until, &mut t).await.is_err() {
                tracing::warn!("shutdown: a task outlived the grace period; aborted");
                t.abort();
            }
        }
        self.state.sched.store.close().await;
    }
}

/// Opens the store at `db`, binds `bind` (port 0: any free port), serves the API and, with a
/// launcher, starts and supervises its workers (local processes or Slurm arrays).
pub async fn start(
    db: &std::path::Path,
    bind: SocketAddr,
    config: Config,
    launcher: Option<Launcher>,
) -> anyhow::Result<Server> {
    let mut config = config;
    auth::check_exposure(bind, &config)?;
    config.loopback_hosts_only = bind.ip().is_loopback();
    if let Some(Launcher::Slurm(cfg)) = &launcher {
        cfg.validate()?;
    }
    if config.user_token.is_some() && config.worker_token.is_none() && launcher.is_some() {
        // The server's own workers must not carry the user token: they get one of their own.
        tracing::info!(
            "no worker token configured: this server's workers get a fresh one; workers \
             started elsewhere need HOPPER_WORKER_TOKEN"
        );
        config.worker_token = Some(auth::fresh_token());
    }
    let db_lock = lock_database(db)?;
    let store = store::Store::open(db)
        .await
        .with_context(|| format!("opening {}", db.display()))?;
    // A restart must not cost the cases that ran on through it: their workers kept computing
    // while the API was down and will heartbeat again within a lease, so every running lease
    // gets one lease of grace from now before the reaper may take it.
    let held = store
        .extend_running_leases(store::now() + config.lease_secs)
        .await?;
    if held > 0 {
        tracing::info!(
            cases = held,
            "running leases kept for one lease period after the restart"
        );
    }
    let state = Arc::new(AppState::new(store, config));
    let listener = tokio::net::TcpListener::bind(bind)
        .await
        .with_context(|| format!("binding {bind}"))?;
    let addr = listener.local_addr()?;
    let (stop, stop_rx) = watch::channel(false);
    let app = router(state.clone());
    let limits = state.config.limits;
    let http = tokio::spawn(serve::serve(listener, app, limits, stop_rx.clone()));
    let mut tasks = vec![http];
    tasks.push(tokio::spawn(scheduler::housekeeping::run(
        state.sched.clone(),
        stop_rx.clone(),
    )));
    // Workers are handed the worker token only, never the user token.
    let token = state.config.worker_token.clone();
    match launcher {
        Some(Launcher::Local(l)) if l.workers > 0 => {
            tasks.push(tokio::spawn(scheduler::local::run(
                l,
                format!("http://{addr}"),
                token,
                stop_rx.clone(),
            )));
        }
        Some(Launcher::Slurm(cfg)) => {
            let url = cfg
                .api_url
                .clone()
                .unwrap_or_else(|| scheduler::slurm::reachable_url(addr));
            tracing::info!(api = %url, "Slurm launcher");
            tasks.push(tokio::spawn(scheduler::slurm::run(
                state.sched.clone(),
                *cfg,
                url,
                token,
                stop_rx.clone(),
            )));
        }
        _ => {}
    }
    tracing::info!(%addr, "listening");
    Ok(Server {
        addr,
        state,
        stop,
        tasks,
        _db_lock: db_lock,
    })
}

/// Takes the exclusive lock on `<db>.lock` beside the database, so a second API on the same
/// file is refused rather than running two schedulers (and two reapers) over one queue.
fn lock_database(db: &std::path::Path) -> anyhow::Result<std::fs::File> {
    let mut name = db.as_os_str().to_owned();
    name.push(".lock");
    let path = PathBuf::from(name);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => anyhow::bail!(
            "another hopper API is serving {} (it holds {}); stop it first or give another --db",
            db.display(),
            path.display()
        ),
        Err(std::fs::TryLockError::Error(e)) => {
            Err(e).with_context(|| format!("locking {}", path.display()))
        }
    }
}
