//! The local worker launcher: `workers` processes of the worker program next to the
//! scheduler, each restarted when it exits (with a back-off for one that keeps exiting), and
//! stopped with SIGTERM so that it releases its lease.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use tokio::sync::watch;

/// How to start local worker processes.
#[derive(Clone, Debug)]
pub struct LocalLauncher {
    /// How many worker processes.
    pub workers: usize,
    /// Threads per case.
    pub threads: usize,
    /// The program and the arguments before `--api URL` (default: this executable, `worker`).
    pub program: PathBuf,
    pub args: Vec<String>,
    /// Bed cache shared by the local workers.
    pub bed_dir: PathBuf,
}

impl LocalLauncher {
    /// `workers` copies of this executable's `worker` subcommand.
    pub fn current_exe(workers: usize, threads: usize, bed_dir: PathBuf) -> std::io::Result<Self> {
        Ok(Self {
            workers,
            threads,
            program: std::env::current_exe()?,
            args: vec!["worker".into()],
            bed_dir,
        })
    }
}

/// The variables of the server's environment that a worker inherits; nothing else does (the
/// user token, credentials and whatever else the server's shell holds stay behind). The
/// worker token is added by the launcher.
pub const WORKER_ENV: &[&str] = &[
    "PATH",
    "HOME",
    "USER",
    "LOGNAME",
    "TMPDIR",
    "LANG",
    "LC_ALL",
    "LC_CTYPE",
    "TZ",
    "RUST_LOG",
    "RUST_BACKTRACE",
    "NO_COLOR",
    "LD_LIBRARY_PATH",
];

/// The [`WORKER_ENV`] variables this process has, with their values.
pub fn worker_environment() -> Vec<(&'static str, std::ffi::OsString)> {
    WORKER_ENV
        .iter()
        .filter_map(|k| std::env::var_os(k).map(|v| (*k, v)))
        .collect()
}

/// Starts `launcher.workers` worker processes against `api` and restarts any that exits, until
/// `stop`.
pub async fn run(
    launcher: LocalLauncher,
    api: String,
    token: Option<String>,
    mut stop: watch::Receiver<bool>,
) {
    let spawn = |slot: usize| -> Option<tokio::process::Child> {
        let mut cmd = tokio::process::Command::new(&launcher.program);
        cmd.args(&launcher.args)
            .arg("--api")
            .arg(&api)
            .arg("--threads")
            .arg(launcher.threads.to_string())
            .arg("--bed-dir")
            .arg(&launcher.bed_dir)
            .arg("--name")
            .arg(format!("local-{slot}"))
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .kill_on_drop(true)
            .env_clear()
            .envs(worker_environment());
        if let Some(t) = &token {
            cmd.env("HOPPER_WORKER_TOKEN", t);
        }
        match cmd.spawn() {
            Ok(c) => Some(c),
            Err(e) => {
                tracing::error!("starting worker {}: {e}", launcher.program.display());
                None
            }
        }
    };
    let mut slots: Vec<Slot> = (0..launcher.workers)
        .map(|i| Slot::new(spawn(i), Instant::now()))
        .collect();
    loop {
        tokio::select! {
            _ = stop.wait_for(|s| *s) => break,
            _ = tokio::time::sleep(Duration::from_secs(1)) => {}
        }
        let now = Instant::now();
        for (i, slot) in slots.iter_mut().enumerate() {
            if let Some(ch) = &mut slot.child {
                if matches!(ch.try_wait(), Ok(None)) {
                    continue;
                }
                slot.child = None;
                let wait = slot.backoff.exited(now.duration_since(slot.started));
                slot.next_start = now + wait;
                if wait.is_zero() {
                    tracing::warn!(slot = i, "worker exited; restarting");
                } else {
                    tracing::warn!(slot = i, "worker keeps exiting; next start in {wait:?}");
                }
            }
            if now >= slot.next_start {
                slot.child = spawn(i);
                slot.started = now;
                if slot.child.is_none() {
                    slot.next_start = now + slot.backoff.exited(Duration::ZERO);
                }
            }
        }
    }
    let children: Vec<tokio::process::Child> = slots.into_iter().filter_map(|s| s.child).collect();
    // SIGTERM first, so each worker cancels its case and releases its lease (queued again at
    // once, no attempt spent); whoever has not exited within the grace period is killed.
    for ch in &children {
        if let Some(pid) = ch.id() {
            let _ = tokio::process::Command::new("kill")
                .args(["-TERM", &pid.to_string()])
                .status()
                .await;
        }
    }
    for mut ch in children {
        if tokio::time::timeout(WORKER_STOP_GRACE, ch.wait())
            .await
            .is_err()
        {
            let _ = ch.kill().await;
        }
    }
}

/// How long a local worker has after SIGTERM to release its lease and exit.
const WORKER_STOP_GRACE: Duration = Duration::from_secs(5);

/// One local worker slot: its process, when it started, and when it may start again.
struct Slot {
    child: Option<tokio::process::Child>,
    started: Instant,
    next_start: Instant,
    backoff: Backoff,
}

impl Slot {
    fn new(child: Option<tokio::process::Child>, now: Instant) -> Self {
        Self {
            child,
            started: now,
            next_start: now,
            backoff: Backoff::default(),
        }
    }
}

/// Restart back-off of a local worker: a worker that exits soon after starting (a bad
/// binary, an API that refuses it, a full disk) waits 1 s, 2 s, 4 s … up to a minute before
/// the next start, instead of being restarted every second; one that ran for a while is
/// restarted at once and resets the back-off.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Backoff {
    quick_exits: u32,
}

impl Backoff {
    /// A worker that ran at least this long before exiting counts as healthy.
    pub const HEALTHY: Duration = Duration::from_secs(30);
    pub const MAX: Duration = Duration::from_secs(60);

    /// Records an exit after `ran`; returns how long to wait before the next start.
    pub fn exited(&mut self, ran: Duration) -> Duration {
        if ran >= Self::HEALTHY {
            self.quick_exits = 0;
            return Duration::ZERO;
        }
        self.quick_exits = self.quick_exits.saturating_add(1);
        let secs = 1u64 << (self.quick_exits - 1).min(6);
        Duration::from_secs(secs).min(Self::MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quick_exits_back_off_to_a_minute_and_a_healthy_run_resets() {
        let mut b = Backoff::default();
        let waits: Vec<u64> = (0..8)
            .map(|_| b.exited(Duration::from_millis(100)).as_secs())
            .collect();
        assert_eq!(waits, [1, 2, 4, 8, 16, 32, 60, 60]);
        assert_eq!(b.exited(Duration::from_secs(31)), Duration::ZERO);
        assert_eq!(b.exited(Duration::from_millis(1)), Duration::from_secs(1));
    }
}
