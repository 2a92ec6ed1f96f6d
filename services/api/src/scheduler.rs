//! The scheduler: jobs → cases in the store, objectives and rankings as results arrive,
//! expired leases back to the queue, and the local worker launcher. Every decision is a row in
//! the store, so a restarted API picks up where it stopped.

use std::time::{Duration, Instant};

use calib::{JobRequest, Objectives, RankInput, Ranking};
use hopper::Preset;
use serde::Serialize;
use serde_json::{Map, Value};
use store::{Counts, JobAgg, JobCaseRow, JobRow, NewJob, NewJobCase, ObjectiveCols};
use tokio::sync::watch;

use crate::{ApiError, LocalLauncher, SharedState};

/// A job as the API shows it.
#[derive(Clone, Debug, Serialize)]
pub struct JobView {
    pub id: String,
    pub name: Option<String>,
    pub state: String,
    pub created_at: f64,
    pub finished_at: Option<f64>,
    pub counts: Counts,
    pub total: i64,
    /// Fraction of the job's work done, 0…1 (running cases count by their progress).
    pub progress: f64,
    /// Seconds to go, from the mean wall time of the finished cases and the workers busy now.
    pub eta_s: Option<f64>,
    pub preset: String,
    pub request: Value,
    /// Why housekeeping could not refresh the job last time (its objectives or ranking are
    /// then missing); absent once a refresh succeeds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The Slurm job arrays submitted for the job (single-job views; none with local workers).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub slurm_arrays: Vec<store::SlurmArrayRow>,
}

/// The state of a job from its counts.
pub fn job_state(job: &JobRow, c: &Counts) -> &'static str {
    if job.cancelled {
        "cancelled"
    } else if c.finished() {
        if c.failed > 0 {
            "failed"
        } else {
            "done"
        }
    } else if c.running > 0 || c.done + c.failed > 0 {
        "running"
    } else {
        "queued"
    }
}

pub(crate) fn request_of(job: &JobRow) -> Result<JobRequest, ApiError> {
    serde_json::from_str(&job.spec_json).map_err(ApiError::internal)
}

pub(crate) fn preset_of(req: &JobRequest) -> Preset {
    req.preset
        .as_deref()
        .and_then(|p| Preset::parse(p).ok())
        .unwrap_or(Preset::Quick)
}

pub async fn job_view(state: &SharedState, id: &str) -> Result<JobView, ApiError> {
    let job = state.store.get_job(id).await?;
    let agg = state
        .store
        .job_aggregates(std::slice::from_ref(&job.id))
        .await?
        .remove(&job.id)
        .unwrap_or_default();
    let mut view = view_from_agg(&job, &agg);
    view.slurm_arrays = state.store.job_slurm_arrays(id).await?;
    Ok(view)
}

/// A job's view from its aggregated cases (see [`store::Store::job_aggregates`]), so a page
/// of jobs is drawn without reading their cases.
pub fn view_from_agg(job: &JobRow, agg: &JobAgg) -> JobView {
    let c = agg.counts;
    // Failed cases count as finished work.
    let work = agg.running_progress + (c.done + c.failed) as f64;
    let total = c.total();
    // A job reads done (or failed) only once its ranking is stored, so whoever sees the end
    // state also sees every objective.
    let st = match job_state(job, &c) {
        "done" | "failed" if job.ranking_json.is_none() => "running",
        st => st,
    };
    let eta_s = if st == "running" || st == "queued" {
        (agg.done_wall_n > 0).then(|| {
            let mean = agg.done_wall_sum_s / agg.done_wall_n as f64;
            let remaining = (total - c.cancelled) as f64 - work;
            remaining.max(0.0) * mean / (c.running.max(1) as f64)
        })
    } else {
        Some(0.0)
    };
    let req: Value = serde_json::from_str(&job.spec_json).unwrap_or(Value::Null);
    JobView {
        id: job.id.clone(),
        name: req.get("name").and_then(|v| v.as_str()).map(String::from),
        state: st.into(),
        created_at: job.created_at,
        finished_at: job.finished_at,
        counts: c,
        total,
        progress: if total > 0 { work / total as f64 } else { 1.0 },
        eta_s,
        preset: req
            .get("preset")
            .and_then(|v| v.as_str())
            .unwrap_or("quick")
            .into(),
        request: req,
        error: job.error.clone(),
        slurm_arrays: Vec::new(),
    }
}

/// Every case of a live job has reached an end state (whether or not the ranking is stored).
fn raw_finished(job: &JobRow, rows: &[JobCaseRow]) -> bool {
    !job.cancelled
        && rows
            .iter()
            .all(|r| r.state == "done" || r.state == "failed")
}

/// What `POST /v1/jobs` answers.
#[derive(Clone, Debug, Serialize)]
pub struct Submitted {
    pub id: String,
    pub cases: usize,
    /// Cases that were already stored (run, running or queued by another job).
    pub reused: usize,
    #[serde(flatten)]
    pub job: JobView,
}

/// Validates and stores a job; cases already stored are reused.
pub async fn submit(state: &SharedState, req: &JobRequest) -> Result<Submitted, ApiError> {
    let plan = calib::plan(req, state.config.max_cases)?;
    let mut reused = 0;
    for c in &plan.cases {
        if state.store.get_case(&c.id).await.is_ok() {
            reused += 1;
        }
    }
    let open: i64 = state
        .store
        .case_state_totals()
        .await?
        .iter()
        .filter(|(st, _)| st == "queued" || st == "running")
        .map(|(_, n)| n)
        .sum();
    let adding = (plan.cases.len() - reused) as i64;
    let cap = state.config.max_open_cases as i64;
    if adding > 0 && open + adding > cap {
        return Err(ApiError::new(
            axum::http::StatusCode::TOO_MANY_REQUESTS,
            "queue_full",
            Some("grid".into()),
            format!(
                "{open} cases are queued or running and this job adds {adding}: more than the \
                 limit of {cap}; retry once the queue drains"
            ),
        ));
    }
    let id = store::random_token();
    let new = NewJob {
        id: id.clone(),
        spec_json: serde_json::to_string(&plan.request).map_err(ApiError::internal)?,
        measured_csv: plan.measured_csv.clone(),
        measured_mass_flow_g_s: plan.measured_mass_flow_g_s,
        max_attempts: plan.max_attempts as i64,
        cases: plan
            .cases
            .iter()
            .map(|c| NewJobCase {
                case_id: c.id.clone(),
                spec_json: serde_json::to_string(&c.spec).unwrap_or_default(),
                params_json: Value::Object(c.params.clone()).to_string(),
            })
            .collect(),
    };
    state.store.create_job(&new).await?;
    state
        .metrics
        .jobs_created
        .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    tracing::info!(job = %id, cases = plan.cases.len(), reused, "job created");
    refresh_job(state, &id).await?;
    let job = job_view(state, &id).await?;
    Ok(Submitted {
        id,
        cases: plan.cases.len(),
        reused,
        job,
    })
}

/// Computes the objectives of the job's finished cases that lack them and, when the last case
/// has finished, stores the ranking.
pub async fn refresh_job(state: &SharedState, job_id: &str) -> Result<(), ApiError> {
    let job = state.store.get_job(job_id).await?;
    let req = request_of(&job)?;
    let preset = preset_of(&req);
    let rows = state.store.job_cases(job_id).await?;
    let pending: Vec<&JobCaseRow> = rows
        .iter()
        .filter(|r| r.state == "done" && r.objectives_json.is_none())
        .collect();
    if !pending.is_empty() {
        let measured = measured_of(&job, &req)?;
        for r in pending {
            let case = state.store.get_case(&r.case_id).await?;
            let mut o = calib::evaluate(
                &measured,
                job.measured_mass_flow_g_s,
                case.profile_csv.as_deref().unwrap_or(""),
                case.mass_flow_g_s.unwrap_or(f64::NAN),
                preset,
                &req.ranking,
            );
            if let Some(v) = case
                .result_json
                .as_deref()
                .and_then(|t| serde_json::from_str::<Value>(t).ok())
            {
                o.steady = v["mass_flow"]["steady"].as_bool();
                o.reentry_blocked = v["reentry"]["blocked"].as_bool();
            }
            state
                .store
                .set_objectives(job_id, &r.case_id, &objective_cols(&o))
                .await?;
        }
    }
    // The ranking is a function of the stored objectives: it is stored only once every case
    // has finished *and* every done case has its objectives, read back after this call wrote
    // its own. Two last results refreshing the job together each see the other's case either
    // with objectives (and rank it) or without (and store nothing); whichever sees all of them
    // stores the ranking, and `set_ranking` keeps the first one stored. Housekeeping calls this
    // again for every job without a ranking, so a job is never left with a partial one.
    let rows = state.store.job_cases(job_id).await?;
    if job.ranking_json.is_none() && ranking_complete(&job, &rows) {
        let ranking = rank_rows(&job, &req, &rows, true);
        let text = serde_json::to_string(&ranking).map_err(ApiError::internal)?;
        if state.store.set_ranking(job_id, &text).await? {
            tracing::info!(job = %job_id, "job finished, ranking stored");
        }
    }
    Ok(())
}

/// The job's measured field, read against its base hopper ([`calib::base_spec`]) whatever the
/// grid varies, as [`calib::plan`] validated it.
pub(crate) fn measured_of(job: &JobRow, req: &JobRequest) -> Result<profile::Profile, ApiError> {
    let spec = calib::base_spec(req).map_err(|e| ApiError::internal(e.to_string()))?;
    calib::measured_profile(&job.measured_csv, &spec).map_err(ApiError::internal)
}

/// Every case has finished and every done case carries its objectives: the ranking drawn from
/// these rows is final.
pub(crate) fn ranking_complete(job: &JobRow, rows: &[JobCaseRow]) -> bool {
    raw_finished(job, rows)
        && rows
            .iter()
            .all(|r| r.state != "done" || r.objectives_json.is_some())
}

fn objective_cols(o: &Objectives) -> ObjectiveCols {
    ObjectiveCols {
        mass_flow_rel_err: o
            .mass_flow_rel_err
            .is_finite()
            .then_some(o.mass_flow_rel_err),
        within_tolerance: Some(o.within_tolerance),
        vr_rmse_cm_s: o.vr_rmse_cm_s,
        vr_rel_rmse: o.vr_rel_rmse,
        chi2_per_dof: o.chi2_per_dof,
        n_bins: o.n_bins.map(|n| n as i64),
        r_min_cm: Some(o.r_range_cm.0),
        r_max_cm: Some(o.r_range_cm.1),
        score: o.score,
        objectives_json: serde_json::to_string(o).ok(),
    }
}

/// The ranking of a job: the stored one when it has finished, else computed now (partial).
pub async fn ranking_of(state: &SharedState, job_id: &str) -> Result<Ranking, ApiError> {
    let job = state.store.get_job(job_id).await?;
    if let Some(text) = &job.ranking_json {
        if let Ok(r) = serde_json::from_str::<Ranking>(text) {
            return Ok(r);
        }
    }
    let req = request_of(&job)?;
    let rows = state.store.job_cases(job_id).await?;
    let complete = ranking_complete(&job, &rows);
    Ok(rank_rows(&job, &req, &rows, complete))
}

fn rank_rows(job: &JobRow, req: &JobRequest, rows: &[JobCaseRow], complete: bool) -> Ranking {
    calib::rank(
        rows.iter().map(rank_input).collect(),
        preset_of(req),
        job.measured_mass_flow_g_s,
        &req.ranking,
        complete,
    )
}

fn rank_input(r: &JobCaseRow) -> RankInput {
    let spec: Value = serde_json::from_str(&r.spec_json).unwrap_or(Value::Null);
    let f = |k: &str| spec.get(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    RankInput {
        case_id: r.case_id.clone(),
        ord: r.ord,
        params: serde_json::from_str::<Map<String, Value>>(&r.params_json).unwrap_or_default(),
        state: r.state.clone(),
        mu_g: f("mu_g"),
        mu_p: f("mu_p"),
        mu_w: f("mu_w"),
        mass_flow_g_s: r.mass_flow_g_s,
        a0: r.a0,
        a1: r.a1,
        b0: r.b0,
        b1: r.b1,
        fit_error: r.fit_error.clone(),
        objectives: r
            .objectives_json
            .as_deref()
            .and_then(|s| serde_json::from_str(s).ok()),
        error_kind: r.error_kind.clone(),
        error: r.error.clone(),
    }
}

/// After a case finished: refresh every job that holds it.
pub async fn case_finished(state: &SharedState, case_id: &str) -> Result<(), ApiError> {
    for job in state.store.jobs_of_case(case_id).await? {
        refresh_job(state, &job).await?;
    }
    Ok(())
}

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
