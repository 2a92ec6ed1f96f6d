//! The scheduler's loop: expired leases back to the queue, jobs refreshed and diagnoses
//! advanced every few seconds, and the local worker launcher.

use std::time::{Duration, Instant};

use tokio::sync::watch;

use crate::jobs::refresh_job;
use crate::{LocalLauncher, SharedState};

/// Expires leases and finishes jobs whose last case failed by expiry, every few seconds.
pub async fn housekeeping(state: SharedState, mut stop: watch::Receiver<bool>) {
    let every = Duration::from_secs_f64((state.config.lease_secs / 3.0).clamp(0.2, 5.0));
    loop {
        tokio::select! {
            _ = stop.wait_for(|s| *s) => return,
            _ = tokio::time::sleep(every) => {}
        }
        tick(&state).await;
    }
}

/// One round of housekeeping. Each step and each job stands alone: a job whose refresh
/// fails is logged and recorded on the job (`error`, shown by `GET /v1/jobs/{id}`), and
/// the others are refreshed all the same.
pub async fn tick(state: &SharedState) {
    if let Err(e) = state.store.reap(store::now()).await {
        tracing::warn!("housekeeping: reaping leases: {e:?}");
    }
    match state.store.unranked_jobs().await {
        Ok(ids) => {
            for id in ids {
                let outcome = refresh_job(state, &id).await;
                let error = outcome.as_ref().err().map(|e| e.to_string());
                if let Some(e) = &error {
                    tracing::warn!(job = %id, "housekeeping: refreshing the job: {e}");
                }
                if let Err(e) = state.store.set_job_error(&id, error.as_deref()).await {
                    tracing::warn!(job = %id, "housekeeping: recording the job's error: {e:?}");
                }
            }
        }
        Err(e) => tracing::warn!("housekeeping: listing jobs: {e:?}"),
    }
    if let Err(e) = crate::diagnosis::advance_all(state).await {
        tracing::warn!("housekeeping: diagnoses: {e:?}");
    }
}

/// Starts `launcher.workers` worker processes against `api` and restarts any that exits, until
/// `stop`.
pub async fn launch_local_workers(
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
            .envs(crate::worker_environment());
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
