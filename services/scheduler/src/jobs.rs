//! Jobs in the store: a job's view and state, its request, preset and measured data, the
//! submission of its grid as cases, and the objectives and the ranking as results arrive.
//! Every decision is a row in the store, so a restarted API picks up where it stopped.

use calib::{JobRequest, Objectives, RankInput, Ranking};
use hopper::Preset;
use serde::Serialize;
use serde_json::{Map, Value};
use store::{Counts, JobAgg, JobCaseRow, JobRow, NewJob, NewJobCase, ObjectiveCols};
use wire::{CaseState, JobState};

use crate::{off_async, Error, Result, Scheduler};

/// A job as the API shows it.
#[derive(Clone, Debug, Serialize)]
pub struct JobView {
    pub id: String,
    pub name: Option<String>,
    pub state: JobState,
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
pub fn job_state(job: &JobRow, c: &Counts) -> JobState {
    if job.cancelled {
        JobState::Cancelled
    } else if c.finished() {
        if c.failed > 0 {
            JobState::Failed
        } else {
            JobState::Done
        }
    } else if c.running > 0 || c.done + c.failed > 0 {
        JobState::Running
    } else {
        JobState::Queued
    }
}

pub(crate) fn request_of(job: &JobRow) -> Result<JobRequest> {
    Ok(serde_json::from_str(&job.spec_json)?)
}

pub(crate) fn preset_of(req: &JobRequest) -> Preset {
    req.preset
        .as_deref()
        .and_then(|p| Preset::parse(p).ok())
        .unwrap_or(Preset::Quick)
}

pub async fn job_view(state: &Scheduler, id: &str) -> Result<JobView> {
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
        JobState::Done | JobState::Failed if job.ranking_json.is_none() => JobState::Running,
        st => st,
    };
    let eta_s = if matches!(st, JobState::Running | JobState::Queued) {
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
        state: st,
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
    !job.cancelled && rows.iter().all(|r| r.state.is_finished())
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
pub async fn submit(state: &Scheduler, req: &JobRequest) -> Result<Submitted> {
    let plan = calib::plan(req, state.settings.max_cases)?;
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
        .filter(|(st, _)| st.is_open())
        .map(|(_, n)| n)
        .sum();
    let adding = (plan.cases.len() - reused) as i64;
    let cap = state.settings.max_open_cases as i64;
    if adding > 0 && open + adding > cap {
        return Err(Error::QueueFull {
            reason: format!(
                "{open} cases are queued or running and this job adds {adding}: more than the \
                 limit of {cap}; retry once the queue drains"
            ),
        });
    }
    let id = store::random_token();
    let new = NewJob {
        id: id.clone(),
        spec_json: serde_json::to_string(&plan.request)?,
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
pub async fn refresh_job(state: &Scheduler, job_id: &str) -> Result<()> {
    // A refinement round whose cases are all stored already (a job resubmitted, cases shared
    // with another job) finishes at once: refresh again until a round waits on workers.
    while refresh_once(state, job_id).await? {}
    Ok(())
}

/// One refresh; true when it added a refinement round.
async fn refresh_once(state: &Scheduler, job_id: &str) -> Result<bool> {
    let job = state.store.get_job(job_id).await?;
    let req = request_of(&job)?;
    let preset = preset_of(&req);
    let rows = state.store.job_cases(job_id).await?;
    let pending: Vec<&JobCaseRow> = rows
        .iter()
        .filter(|r| r.state == CaseState::Done && r.objectives_json.is_none())
        .collect();
    if !pending.is_empty() {
        let mut cases = Vec::with_capacity(pending.len());
        for r in pending {
            cases.push(state.store.get_case(&r.case_id).await?);
        }
        let measured = measured(state, &job, &req).await?;
        let (m_dot, request) = (job.measured_mass_flow_g_s, req.clone());
        let objectives = off_async(move || -> Result<Vec<(String, ObjectiveCols)>> {
            Ok(cases
                .iter()
                .map(|case| {
                    (
                        case.id.clone(),
                        objective_cols(&objectives_of(&measured, m_dot, case, preset, &request)),
                    )
                })
                .collect())
        })
        .await??;
        for (case_id, cols) in &objectives {
            state.store.set_objectives(job_id, case_id, cols).await?;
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
        let mut ranking = rank_rows(&job, &req, &rows, true);
        if req.refine.as_ref().is_some_and(|r| r.budget > 0) {
            match refine_round(state, &job, &req, &rows).await? {
                Some(end) => ranking.refinement = Some(end),
                // A round was added: the job runs on, ranked when it ends.
                None => return Ok(true),
            }
        }
        let text = serde_json::to_string(&ranking)?;
        if state.store.set_ranking(job_id, &text).await? {
            tracing::info!(job = %job_id, "job finished, ranking stored");
        }
    }
    Ok(false)
}

/// Refinement of a job whose every case has finished (issue 19): adds the next round's cases
/// and answers `None`, or answers how refinement ended. The round is a function of the stored
/// cases, so two refreshes that both see the finished grid add the same cases, once.
async fn refine_round(
    state: &Scheduler,
    job: &JobRow,
    req: &JobRequest,
    rows: &[JobCaseRow],
) -> Result<Option<calib::RefinementEnd>> {
    let inputs: Vec<RankInput> = rows.iter().map(rank_input).collect();
    let (request, mdot) = (req.clone(), job.measured_mass_flow_g_s);
    let (workers, max_cases) = (state.settings.refine_batch, state.settings.max_cases);
    let next =
        off_async(move || calib::next_round(&request, &inputs, mdot, workers, max_cases)).await?;
    match next {
        Ok(calib::Next::Run {
            round,
            cases,
            proposal,
        }) => {
            let new: Vec<NewJobCase> = cases
                .iter()
                .map(|c| NewJobCase {
                    case_id: c.id.clone(),
                    spec_json: serde_json::to_string(&c.spec).unwrap_or_default(),
                    params_json: Value::Object(c.params.clone()).to_string(),
                })
                .collect();
            let max_attempts = i64::from(req.max_attempts.unwrap_or(calib::DEFAULT_MAX_ATTEMPTS));
            let added = state
                .store
                .add_job_cases(&job.id, i64::from(round), max_attempts, &new)
                .await?;
            tracing::info!(
                job = %job.id, round, added, stage = ?proposal.stage,
                acquisition = proposal.best_acquisition, "refinement round"
            );
            state.wake.notify_waiters();
            Ok(None)
        }
        Ok(calib::Next::Stop(end)) => Ok(end),
        // A surrogate that cannot be fitted ends refinement; the grid's ranking stands.
        Err(e) => Ok(Some(calib::RefinementEnd {
            rounds: rows.iter().map(|r| r.round as u32).max().unwrap_or(0),
            cases: rows.iter().filter(|r| r.round > 0).count(),
            budget: req.refine.as_ref().map_or(0, |r| r.budget),
            reason: format!("refinement stopped: {e}"),
        })),
    }
}

/// The posterior over a job's parameters from its cases so far (issue 19), kept per job
/// until another of its cases finishes (it is a function of the finished cases).
pub async fn posterior(
    state: &Scheduler,
    job_id: &str,
) -> Result<std::sync::Arc<calib::PosteriorReport>> {
    let job = state.store.get_job(job_id).await?;
    let req = request_of(&job)?;
    let rows = state.store.job_cases(job_id).await?;
    let finished = rows
        .iter()
        .filter(|r| r.state == CaseState::Done && r.objectives_json.is_some())
        .count();
    if let Some((n, p)) = state
        .posteriors
        .lock()
        .ok()
        .and_then(|m| m.get(job_id).cloned())
    {
        if n == finished {
            return Ok(p);
        }
    }
    let inputs: Vec<RankInput> = rows.iter().map(rank_input).collect();
    let mdot = job.measured_mass_flow_g_s;
    let p = std::sync::Arc::new(
        off_async(move || calib::posterior_of(&req, &inputs, mdot))
            .await?
            .map_err(|e| Error::NotReady(e.to_string()))?,
    );
    if let Ok(mut m) = state.posteriors.lock() {
        if m.len() >= MEASURED_CACHE {
            m.clear();
        }
        m.insert(job_id.to_string(), (finished, p.clone()));
    }
    Ok(p)
}

/// One done case's objectives against the measured data (CPU: the model's field re-binned onto
/// the measured bins and compared).
fn objectives_of(
    measured: &profile::Profile,
    measured_mass_flow_g_s: f64,
    case: &store::CaseRow,
    preset: Preset,
    req: &JobRequest,
) -> Objectives {
    let mut o = calib::evaluate(
        measured,
        measured_mass_flow_g_s,
        case.profile_csv.as_deref().unwrap_or(""),
        case.mass_flow_g_s.unwrap_or(f64::NAN),
        preset,
        &req.ranking,
    );
    if let Some(s) = case
        .result_json
        .as_deref()
        .and_then(wire::RunSummary::of_text)
    {
        o.steady = s.mass_flow.steady;
        o.reentry_blocked = s.reentry.blocked;
    }
    o
}

/// Jobs whose measured field is kept parsed; past it the cache starts again (a long-lived
/// server sees many jobs, a refresh touches few).
const MEASURED_CACHE: usize = 256;

/// The job's measured field, parsed once per job and kept ([`measured_of`] on a miss, on the
/// blocking pool): every refresh, figure and diagnosis step of the job reads this one.
pub(crate) async fn measured(
    state: &Scheduler,
    job: &JobRow,
    req: &JobRequest,
) -> Result<std::sync::Arc<profile::Profile>> {
    if let Some(p) = state
        .measured
        .lock()
        .ok()
        .and_then(|m| m.get(&job.id).cloned())
    {
        return Ok(p);
    }
    let (csv, request) = (job.measured_csv.clone(), req.clone());
    let p = std::sync::Arc::new(off_async(move || measured_of(&csv, &request)).await??);
    if let Ok(mut m) = state.measured.lock() {
        if m.len() >= MEASURED_CACHE {
            m.clear();
        }
        m.insert(job.id.clone(), p.clone());
    }
    Ok(p)
}

/// The job's measured field, read against its base hopper ([`calib::base_spec`]) whatever the
/// grid varies, as [`calib::plan`] validated it.
pub(crate) fn measured_of(measured_csv: &str, req: &JobRequest) -> Result<profile::Profile> {
    let spec = calib::base_spec(req).map_err(|e| Error::internal(e.to_string()))?;
    calib::measured_profile(measured_csv, &spec).map_err(Error::internal)
}

/// Every case has finished and every done case carries its objectives: the ranking drawn from
/// these rows is final.
pub(crate) fn ranking_complete(job: &JobRow, rows: &[JobCaseRow]) -> bool {
    raw_finished(job, rows)
        && rows
            .iter()
            .all(|r| r.state != CaseState::Done || r.objectives_json.is_some())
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
pub async fn ranking_of(state: &Scheduler, job_id: &str) -> Result<Ranking> {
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

/// A stored case spec, typed (`None` for one that does not read: a view shows NaN rather
/// than failing).
pub(crate) fn case_spec(spec_json: &str) -> Option<hopper::CaseSpec> {
    serde_json::from_str(spec_json).ok()
}

/// The friction of a stored case spec (μg, μp, μw), NaN where it does not read.
pub(crate) fn friction_of(spec_json: &str) -> (f64, f64, f64) {
    case_spec(spec_json).map_or((f64::NAN, f64::NAN, f64::NAN), |s| (s.mu_g, s.mu_p, s.mu_w))
}

fn rank_input(r: &JobCaseRow) -> RankInput {
    let (mu_g, mu_p, mu_w) = friction_of(&r.spec_json);
    RankInput {
        case_id: r.case_id.clone(),
        ord: r.ord,
        params: serde_json::from_str::<Map<String, Value>>(&r.params_json).unwrap_or_default(),
        state: r.state,
        mu_g,
        mu_p,
        mu_w,
        mass_flow_g_s: r.mass_flow_g_s,
        mass_flow_se_g_s: r.mass_flow_se_g_s,
        round: u32::try_from(r.round).unwrap_or(0),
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
pub async fn case_finished(state: &Scheduler, case_id: &str) -> Result<()> {
    for job in state.store.jobs_of_case(case_id).await? {
        refresh_job(state, &job).await?;
    }
    Ok(())
}
