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
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use store::{OpenCase, SlurmArrayRow};
use tokio::sync::watch;

use crate::SharedState;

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
        let walltime = calib::wire::slurm_duration_secs(&self.time).ok_or_else(|| {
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

    fn idle_secs(&self, lease_secs: f64) -> f64 {
        self.idle_secs
            .unwrap_or(lease_secs + 2.0 * self.poll_secs + 5.0)
    }
}

/// The URL of a bound address as another machine would reach it.
pub fn reachable_url(addr: SocketAddr) -> String {
    if addr.ip().is_unspecified() {
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .ok()
            .map(|h| h.trim().to_string())
            .filter(|h| !h.is_empty())
            .unwrap_or_else(|| "localhost".into());
        format!("http://{host}:{}", addr.port())
    } else {
        format!("http://{addr}")
    }
}

/// Quotes a word for a POSIX shell.
fn sh_quote(s: &str) -> String {
    if !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-_./:=@,+".contains(&b))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// What a batch script needs besides the settings.
pub struct ScriptParams<'a> {
    pub job_id: &'a str,
    pub tasks: usize,
    pub api_url: &'a str,
    pub worker_command: &'a [String],
    pub lease_secs: f64,
}

/// The batch script of one array of workers for a job. The token is not in it: it travels
/// in sbatch's environment (exported to the tasks by name), out of the script and of `ps`.
pub fn batch_script(cfg: &SlurmConfig, p: &ScriptParams<'_>) -> String {
    let name = job_name(p.job_id);
    let logs = cfg.script_dir.join("logs");
    let mut s = String::from("#!/bin/bash\n");
    let mut directive = |line: String| {
        s.push_str("#SBATCH ");
        s.push_str(&line);
        s.push('\n');
    };
    directive(format!("--job-name={name}"));
    directive(format!("--array=0-{}", p.tasks.saturating_sub(1)));
    directive("--ntasks=1".into());
    directive(format!("--cpus-per-task={}", cfg.cpus_per_task));
    directive(format!("--time={}", cfg.time.trim()));
    if let Some(part) = &cfg.partition {
        directive(format!("--partition={part}"));
    }
    if let Some(acct) = &cfg.account {
        directive(format!("--account={acct}"));
    }
    directive(format!("--output={}/%x-%A_%a.out", logs.display()));
    directive(format!("--chdir={}", cfg.script_dir.display()));
    for line in &cfg.extra_sbatch {
        let line = line.trim();
        match line.strip_prefix("#SBATCH") {
            Some(rest) => directive(rest.trim().to_string()),
            None => directive(line.to_string()),
        }
    }
    s.push_str(&format!(
        "# hopper-calib job {}: workers that lease its cases until none remain.\n",
        p.job_id
    ));
    s.push_str("set -e\nexport RUST_LOG=\"${RUST_LOG:-info}\" NO_COLOR=1\n");
    for line in &cfg.setup {
        s.push_str(line);
        s.push('\n');
    }
    let mut cmd: Vec<String> = p.worker_command.iter().map(|w| sh_quote(w)).collect();
    let poll = (p.lease_secs / 3.0).clamp(0.2, 5.0);
    for (k, v) in [
        ("--api", p.api_url.to_string()),
        ("--job", p.job_id.to_string()),
        ("--idle-secs", format!("{}", cfg.idle_secs(p.lease_secs))),
        ("--poll-secs", format!("{poll:.2}")),
        (
            "--walltime-margin-secs",
            format!("{}", cfg.walltime_margin_secs),
        ),
    ] {
        cmd.push(k.into());
        cmd.push(sh_quote(&v));
    }
    cmd.push("--threads".into());
    cmd.push(format!(
        "\"${{SLURM_CPUS_PER_TASK:-{}}}\"",
        cfg.cpus_per_task
    ));
    if let Some(b) = &cfg.bed_dir {
        cmd.push("--bed-dir".into());
        cmd.push(sh_quote(&b.display().to_string()));
    }
    s.push_str("exec ");
    s.push_str(&cmd.join(" "));
    s.push('\n');
    s
}

/// The Slurm job name of a job's arrays (squeue shows it).
pub fn job_name(job_id: &str) -> String {
    format!("hopper-{}", job_id.chars().take(12).collect::<String>())
}

/// Squeue states of a task that is, or will be, a worker.
const LIVE_STATES: [&str; 8] = [
    "PENDING",
    "RUNNING",
    "CONFIGURING",
    "SUSPENDED",
    "REQUEUED",
    "REQUEUE_HOLD",
    "REQUEUE_FED",
    "RESIZING",
];

/// Live tasks per Slurm job id (the array's): `%F|%K|%T` lines of `squeue -r`.
pub fn parse_squeue(text: &str) -> HashMap<String, HashSet<Option<i64>>> {
    let mut live: HashMap<String, HashSet<Option<i64>>> = HashMap::new();
    for line in text.lines() {
        let mut f = line.trim().split('|');
        let (Some(job), Some(task), Some(st)) = (f.next(), f.next(), f.next()) else {
            continue;
        };
        if job.is_empty() || !LIVE_STATES.contains(&st.trim()) {
            continue;
        }
        live.entry(job.trim().to_string())
            .or_default()
            .insert(task.trim().parse().ok());
    }
    live
}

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
    state: SharedState,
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
            _ = l.state.launcher_state.wake.notified() => {}
        }
    }
}

struct Reconciler {
    state: SharedState,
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
            match c.state.as_str() {
                "queued" => n.queued += 1,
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
            .launcher_state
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
                lease_secs: self.state.config.lease_secs,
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
        .filter(|c| c.state == "running")
        .filter_map(|c| Some((c.slurm_job_id.clone()?, c.slurm_array_task_id)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squeue_lines_count_live_tasks_only() {
        let live = parse_squeue("7|2|PENDING\n7|0|RUNNING\n7|1|COMPLETING\n8|N/A|PENDING\nbad\n");
        assert_eq!(live["7"], HashSet::from([Some(0), Some(2)]));
        assert_eq!(live["8"], HashSet::from([None]));
    }

    #[test]
    fn script_has_the_settings_and_no_token() {
        let cfg = SlurmConfig {
            partition: Some("debug".into()),
            account: Some("proj1".into()),
            extra_sbatch: vec!["--mem=2G".into(), "#SBATCH --qos=long".into()],
            setup: vec!["module load gcc".into()],
            bed_dir: Some("/shared/beds".into()),
            script_dir: "/shared/slurm".into(),
            ..Default::default()
        };
        let cmd = vec!["/opt/hopper".to_string(), "worker".to_string()];
        let s = batch_script(
            &cfg,
            &ScriptParams {
                job_id: "0123456789abcdef",
                tasks: 3,
                api_url: "http://head:8080",
                worker_command: &cmd,
                lease_secs: 30.0,
            },
        );
        for want in [
            "#SBATCH --job-name=hopper-0123456789ab\n",
            "#SBATCH --array=0-2\n",
            "#SBATCH --cpus-per-task=1\n",
            "#SBATCH --time=01:00:00\n",
            "#SBATCH --partition=debug\n",
            "#SBATCH --account=proj1\n",
            "#SBATCH --mem=2G\n",
            "#SBATCH --qos=long\n",
            "#SBATCH --output=/shared/slurm/logs/%x-%A_%a.out\n",
            "module load gcc\n",
            "exec /opt/hopper worker --api http://head:8080 --job 0123456789abcdef",
            "--threads \"${SLURM_CPUS_PER_TASK:-1}\" --bed-dir /shared/beds\n",
        ] {
            assert!(s.contains(want), "{want:?} missing in\n{s}");
        }
        assert!(!s.to_lowercase().contains("token"), "{s}");
        // Every directive comes before the first command.
        let first_cmd = s.find("set -e").unwrap_or(0);
        assert!(s.rfind("#SBATCH").unwrap_or(0) < first_cmd);
    }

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

    #[test]
    fn quoting() {
        assert_eq!(sh_quote("/a/b-c_d.e"), "/a/b-c_d.e");
        assert_eq!(sh_quote("a b"), "'a b'");
        assert_eq!(sh_quote("it's"), "'it'\\''s'");
        assert_eq!(sh_quote(""), "''");
    }
}
