//! The Slurm launcher: for each job with open cases it writes and `sbatch`es a job array of
//! workers (`hopper worker --api URL --job ID`, the token in the environment) that lease the
//! job's cases until none remain. Every `poll_secs` (and at once when a job is created,
//! cancelled or deleted) it compares what each job needs with what squeue has: cases queued
//! or running on a task that is gone need a worker, idle live tasks supply one, and only the
//! difference is submitted. A cancelled or deleted job's arrays are scancelled; a finished
//! job's idle tasks too.
//!
//! The API stays the one writer of the database: workers on compute nodes talk HTTP. A task
//! killed by its walltime, a failed node or a preemption loses no case: its lease expires,
//! the case is queued again and the next check submits a task for it (at most the job's
//! `max_attempts` times per case). Arrays are tracked in the store, so a restarted API goes
//! on managing the arrays it submitted; stopping the API leaves them running (their workers
//! wait for it to come back).

use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use store::{OpenCase, SlurmArrayRow};
use tokio::sync::watch;

use std::sync::Arc;

use wire::CaseState;

use crate::Scheduler;

mod config;
mod error;
mod script;

pub use config::SlurmConfig;
pub use error::SlurmError;
pub use script::{batch_script, job_name, parse_squeue, reachable_url, ScriptParams};

/// Runs a Slurm command (with a timeout: a controller that does not answer must not stall
/// the launcher) and returns its standard output.
async fn slurm_cmd(
    program: &str,
    args: &[String],
    cwd: Option<&Path>,
    token: Option<&str>,
) -> Result<String, SlurmError> {
    let shown = format!("{program} {}", args.join(" "));
    let mut cmd = tokio::process::Command::new(program);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .kill_on_drop(true);
    if let Some(dir) = cwd {
        cmd.current_dir(dir);
    }
    // Slurm's commands keep their own configuration variables; the user token is removed
    // all the same, in case a site's sbatch wrapper exports more than it is told.
    cmd.env_remove("HOPPER_USER_TOKEN");
    if let Some(t) = token {
        cmd.env("HOPPER_WORKER_TOKEN", t);
    }
    let err = |reason: String| SlurmError::Command {
        command: shown.clone(),
        reason,
    };
    let out = tokio::time::timeout(Duration::from_secs(60), cmd.output())
        .await
        .map_err(|_| err("no answer within 60 s".into()))?
        .map_err(|e| err(e.to_string()))?;
    if !out.status.success() {
        return Err(err(format!(
            "{}: {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Why a job gets no new array for a while: submissions that failed or arrays that ran
/// nothing (a worker that cannot start, an API URL the nodes cannot reach).
#[derive(Debug, Default)]
struct Backoff {
    failures: u32,
    until: Option<Instant>,
}

impl Backoff {
    fn fail(&mut self, poll_secs: f64) -> f64 {
        self.failures = self.failures.saturating_add(1);
        let wait = (poll_secs * 2f64.powi(self.failures.min(16) as i32)).min(600.0);
        self.until = Some(Instant::now() + Duration::from_secs_f64(wait));
        wait
    }
    fn ready(&self) -> bool {
        self.until.is_none_or(|t| Instant::now() >= t)
    }
}

/// The Slurm launcher's loop: a check every `poll_secs` or when woken, until `stop`.
pub async fn run(
    state: Arc<Scheduler>,
    cfg: SlurmConfig,
    api_url: String,
    token: Option<String>,
    mut stop: watch::Receiver<bool>,
) {
    let worker_command = if cfg.worker_command.is_empty() {
        match std::env::current_exe() {
            Ok(p) => vec![p.display().to_string(), "worker".into()],
            Err(e) => {
                tracing::error!("Slurm launcher: locating this executable: {e}");
                return;
            }
        }
    } else {
        cfg.worker_command.clone()
    };
    let mut l = Reconciler {
        state,
        cfg,
        api_url,
        token,
        worker_command,
        backoff: HashMap::new(),
    };
    loop {
        if let Err(e) = l.check().await {
            tracing::warn!("Slurm launcher: {e}");
        }
        tokio::select! {
            _ = stop.wait_for(|s| *s) => return,
            _ = tokio::time::sleep(Duration::from_secs_f64(l.cfg.poll_secs)) => {}
            _ = l.state.wake.notified() => {}
        }
    }
}

struct Reconciler {
    state: Arc<Scheduler>,
    cfg: SlurmConfig,
    api_url: String,
    token: Option<String>,
    worker_command: Vec<String>,
    backoff: HashMap<String, Backoff>,
}

/// A job's open cases as the launcher counts them.
#[derive(Default)]
struct Need {
    queued: usize,
    /// Running cases whose current attempt is on a Slurm task (array id, index).
    running_on: Vec<(String, Option<i64>)>,
}

impl Reconciler {
    async fn check(&mut self) -> Result<(), SlurmError> {
        let state = self.state.clone();
        let store = &state.store;
        let arrays = store.active_slurm_arrays().await?;
        // squeue before the cases: a task that leaves the queue after this has posted its
        // result, so no case reads as running on a task that is gone when it is not.
        let live = if arrays.is_empty() {
            HashMap::new()
        } else {
            self.squeue().await?
        };
        let open = store.open_cases().await?;
        let mut needs: HashMap<String, Need> = HashMap::new();
        for c in &open {
            let n = needs.entry(c.job_id.clone()).or_default();
            match c.state {
                CaseState::Queued => n.queued += 1,
                _ => {
                    if let Some(j) = &c.slurm_job_id {
                        n.running_on.push((j.clone(), c.slurm_array_task_id));
                    }
                }
            }
        }
        if arrays.is_empty() && needs.is_empty() {
            return Ok(());
        }
        let busy = busy_tasks(&open);
        // Arrays first: end, cancel or count each.
        let mut live_per_job: HashMap<String, (usize, usize)> = HashMap::new();
        for a in &arrays {
            let tasks = live.get(&a.slurm_job_id).map_or(0, HashSet::len);
            if !needs.contains_key(&a.job_id) {
                self.retire(a, tasks).await?;
                continue;
            }
            if tasks == 0 {
                self.ended(a).await?;
                continue;
            }
            store.update_slurm_array(a.id, tasks as i64, None).await?;
            let idle = live.get(&a.slurm_job_id).map_or(0, |set| {
                set.iter()
                    .filter(|t| !busy.contains(&(a.slurm_job_id.clone(), **t)))
                    .count()
            });
            let e = live_per_job.entry(a.job_id.clone()).or_default();
            e.0 += tasks;
            e.1 += idle;
        }
        // Then capacity: cases queued or running on a task that is gone need a worker; idle
        // live tasks supply one; submit the difference, up to `array_size` live per job.
        for (job, n) in &needs {
            let lost = n
                .running_on
                .iter()
                .filter(|(j, t)| !live.get(j).is_some_and(|set| set.contains(t)))
                .count();
            let (live_tasks, idle) = live_per_job.get(job).copied().unwrap_or((0, 0));
            let want = (n.queued + lost).saturating_sub(idle);
            let room = self.cfg.array_size.saturating_sub(live_tasks);
            let count = want.min(room);
            if count == 0 || !self.backoff.get(job).is_none_or(Backoff::ready) {
                continue;
            }
            match self.submit(job, count).await {
                Ok(id) => {
                    tracing::info!(job = %job, slurm_job = %id, tasks = count, queued = n.queued, lost, "submitted a worker array");
                }
                Err(e) => {
                    let wait = self
                        .backoff
                        .entry(job.clone())
                        .or_default()
                        .fail(self.cfg.poll_secs);
                    tracing::error!(job = %job, "sbatch failed (next try in {wait:.0} s): {e}");
                }
            }
        }
        self.backoff.retain(|job, _| needs.contains_key(job));
        Ok(())
    }

    async fn squeue(&self) -> Result<HashMap<String, HashSet<Option<i64>>>, SlurmError> {
        let args: Vec<String> = ["--me", "-h", "-r", "-o", "%F|%K|%T"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        Ok(parse_squeue(
            &slurm_cmd(&self.cfg.squeue, &args, None, None).await?,
        ))
    }

    /// An array of a job with nothing left to run: scancelled with a cancelled or deleted
    /// job; a finished job's idle tasks are scancelled too, and the array ends.
    async fn retire(&self, a: &SlurmArrayRow, tasks: usize) -> Result<(), SlurmError> {
        let store = &self.state.store;
        let cancelled = !matches!(store.job_cancelled(&a.job_id).await?, Some(false));
        if tasks > 0 || cancelled {
            slurm_cmd(
                &self.cfg.scancel,
                std::slice::from_ref(&a.slurm_job_id),
                None,
                None,
            )
            .await?;
            tracing::info!(job = %a.job_id, slurm_job = %a.slurm_job_id, cancelled, "scancelled");
        }
        let end = if cancelled { "cancelled" } else { "ended" };
        store.update_slurm_array(a.id, 0, Some(end)).await?;
        Ok(())
    }

    /// An array whose tasks have all left the queue. One whose workers never asked the API
    /// for a case means they cannot start or cannot reach it: the job waits longer for the
    /// next array, so a broken setup does not submit arrays without end.
    async fn ended(&mut self, a: &SlurmArrayRow) -> Result<(), SlurmError> {
        let store = &self.state.store;
        store.update_slurm_array(a.id, 0, Some("ended")).await?;
        let contacted = self
            .state
            .slurm_contacts
            .lock()
            .is_ok_and(|seen| seen.contains(&a.slurm_job_id));
        if !contacted && store.attempts_on_slurm_job(&a.slurm_job_id).await? == 0 {
            let wait = self
                .backoff
                .entry(a.job_id.clone())
                .or_default()
                .fail(self.cfg.poll_secs);
            tracing::error!(
                job = %a.job_id, slurm_job = %a.slurm_job_id,
                "the array's tasks ended without reaching the API (see {}/logs); next array in {wait:.0} s",
                self.cfg.script_dir.display()
            );
        } else if let Some(b) = self.backoff.get_mut(&a.job_id) {
            *b = Backoff::default();
        }
        Ok(())
    }

    /// Writes the batch script of `tasks` workers for `job` and submits it.
    async fn submit(&self, job: &str, tasks: usize) -> Result<String, SlurmError> {
        let dir = &self.cfg.script_dir;
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| SlurmError::Io { path, source }
        };
        tokio::fs::create_dir_all(dir.join("logs"))
            .await
            .map_err(io(&dir.join("logs")))?;
        let script = batch_script(
            &self.cfg,
            &ScriptParams {
                job_id: job,
                tasks,
                api_url: &self.api_url,
                worker_command: &self.worker_command,
                lease_secs: self.state.settings.lease_secs,
            },
        );
        let stamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_millis());
        let path = dir.join(format!("{}-{stamp}.sh", job_name(job)));
        tokio::fs::write(&path, script).await.map_err(io(&path))?;
        // The tasks get these variables and SLURM_*, not sbatch's whole environment (its
        // default, `--export=ALL`, would hand them the user token and whatever else the
        // server's shell holds).
        let mut export: Vec<&str> = crate::worker_environment()
            .into_iter()
            .map(|(k, _)| k)
            .collect();
        if self.token.is_some() {
            export.push("HOPPER_WORKER_TOKEN");
        }
        let export = if export.is_empty() {
            "--export=NIL".to_string()
        } else {
            format!("--export={}", export.join(","))
        };
        let out = slurm_cmd(
            &self.cfg.sbatch,
            &["--parsable".into(), export, path.display().to_string()],
            Some(dir),
            self.token.as_deref(),
        )
        .await?;
        // `--parsable` prints `ID` or `ID;CLUSTER`.
        let id = out
            .lines()
            .next()
            .and_then(|l| l.split(';').next())
            .map(str::trim)
            .filter(|id| !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit()))
            .ok_or_else(|| SlurmError::Command {
                command: format!("{} --parsable {}", self.cfg.sbatch, path.display()),
                reason: format!("no job id in its answer {out:?}"),
            })?
            .to_string();
        self.state
            .store
            .add_slurm_array(job, &id, tasks as i64)
            .await?;
        Ok(id)
    }
}

/// The Slurm tasks (array id, index) running a case now.
fn busy_tasks(open: &[OpenCase]) -> HashSet<(String, Option<i64>)> {
    open.iter()
        .filter(|c| c.state == CaseState::Running)
        .filter_map(|c| Some((c.slurm_job_id.clone()?, c.slurm_array_task_id)))
        .collect()
}
