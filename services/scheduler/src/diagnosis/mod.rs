//! Diagnoses (issue 6): the loop from a finished job's residual to the missing effect.
//!
//! A diagnosis is a small state machine kept in the store, advanced by the housekeeping task:
//! - `probing`: one child job per candidate effect runs the best case with that effect
//!   switched on (the signature); the friction neighbours come free from the job's own grid;
//! - `recalibrating`: when the probes are done, the residual is attributed
//!   ([`diagnose::attribute`]); if an effect is significant, a child job recalibrates with its
//!   parameter as a new grid axis, jointly with the friction axes around the best case;
//! - `done` with a [`diagnose::Report`] (error before and after), or `failed` with the reason.
//!
//! Probe and recalibration cases are ordinary jobs: the same scheduler, workers and store, and
//! a case shared with any other job runs once.

use std::collections::BTreeMap;

use calib::{JobRequest, Measured, RankEntry};
use diagnose::{Effect, Layout};
use hopper::CaseSpec;
use profile::Profile;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use store::DiagnosisRow;
use wire::{CaseState, DiagnosisState};

use crate::jobs::{preset_of, ranking_of, request_of, submit};
use crate::{off_async, Error, Result, Scheduler};

mod advance;

pub use advance::advance_all;

/// What `POST /v1/jobs/{id}/diagnosis` accepts (every field optional).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiagnosisOptions {
    /// Significance level of the within-noise test and of each candidate (after the
    /// Bonferroni correction).
    #[serde(default = "default_alpha")]
    pub alpha: f64,
    /// Standard error of the measured ṁ, g/s (default 1 % of it).
    #[serde(default)]
    pub mass_flow_se_g_s: Option<f64>,
    /// Only these candidates (default: every one the job's model lacks).
    #[serde(default)]
    pub effects: Option<Vec<Effect>>,
    /// Recalibrate the friction axes around the best case together with the effect's
    /// parameter (default true); false keeps the best case's friction.
    #[serde(default = "yes")]
    pub recalibrate_friction: bool,
}

fn default_alpha() -> f64 {
    0.01
}

fn yes() -> bool {
    true
}

impl Default for DiagnosisOptions {
    fn default() -> Self {
        DiagnosisOptions {
            alpha: default_alpha(),
            mass_flow_se_g_s: None,
            effects: None,
            recalibrate_friction: true,
        }
    }
}

/// What a diagnosis ran, kept in the store.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Plan {
    /// The best case of the job, and its grid point.
    pub best_case_id: String,
    pub best_params: Map<String, Value>,
    /// Friction neighbours on the job's grid: (axis, value − best value, case id).
    pub friction: Vec<(String, f64, String)>,
    /// Probe job per effect, with the base and probe values.
    pub probes: Vec<ProbePlan>,
    /// The attribution from the probes (set when probing ends).
    #[serde(default)]
    pub attribution: Option<diagnose::Attribution>,
    /// One recalibration job per contender effect.
    #[serde(default)]
    pub recalibrations: Vec<RecalPlan>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RecalPlan {
    pub effect: Effect,
    pub job_id: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ProbePlan {
    pub effect: Effect,
    pub job_id: String,
    pub base_value: f64,
    pub probe_value: f64,
}

/// `GET /v1/jobs/{id}/diagnosis`.
#[derive(Clone, Debug, Serialize)]
pub struct DiagnosisView {
    pub id: String,
    pub job_id: String,
    pub state: DiagnosisState,
    pub created_at: f64,
    pub updated_at: f64,
    pub options: Value,
    pub best_case_id: String,
    pub probe_jobs: BTreeMap<String, String>,
    /// Recalibration job per contender effect.
    pub recalibration_jobs: BTreeMap<String, String>,
    /// The recalibration job of the effect found.
    pub recalibration_job_id: Option<String>,
    /// Cases of the child jobs done (or failed) and in all.
    pub cases_finished: i64,
    pub cases_total: i64,
    pub error: Option<String>,
    /// The answer (`effect`, `parameter`, `chi2_dof_before`, `chi2_dof_after`, `candidates`,
    /// …) once `state` is `done`.
    #[serde(flatten)]
    pub report: Option<Value>,
}

fn bad(field: &str, reason: impl Into<String>) -> Error {
    Error::invalid(field, reason)
}

/// A failure of a diagnosis step, kept with its reason (stored as the diagnosis's `error`).
fn fail(reason: impl Into<String>) -> Error {
    Error::DiagnosisFailed(reason.into())
}

fn conflict(reason: impl Into<String>) -> Error {
    Error::NotReady(reason.into())
}

/// The job's own stored data cannot be diagnosed (the request was valid; the job is what
/// stands in the way), naming the job's field.
fn undiagnosable(field: &str, reason: impl Into<String>) -> Error {
    Error::undiagnosable(field, reason)
}

/// Starts a diagnosis of a finished job.
pub async fn start(
    state: &Scheduler,
    job_id: &str,
    opts: DiagnosisOptions,
) -> Result<DiagnosisView> {
    if !(opts.alpha > 0.0 && opts.alpha < 0.5) {
        return Err(bad(
            "alpha",
            format!("must be in (0, 0.5), got {}", opts.alpha),
        ));
    }
    if let Some(se) = opts.mass_flow_se_g_s {
        if !(se > 0.0 && se.is_finite()) {
            return Err(bad(
                "mass_flow_se_g_s",
                format!("must be positive, got {se}"),
            ));
        }
    }
    if opts.effects.as_ref().is_some_and(|e| e.is_empty()) {
        return Err(bad("effects", "give at least one effect, or leave it out"));
    }
    if opts
        .effects
        .as_ref()
        .is_some_and(|e| e.contains(&Effect::None))
    {
        return Err(bad("effects", "`none` is an answer, not a candidate"));
    }
    let job = state.store.get_job(job_id).await?;
    let ranking = ranking_of(state, job_id).await?;
    if !ranking.complete {
        return Err(conflict(
            "the job has not finished; diagnose it when its ranking is final",
        ));
    }
    let best = ranking
        .entries
        .iter()
        .find(|e| e.rank == Some(1) && e.state == CaseState::Done)
        .ok_or_else(|| conflict("the job has no ranked case to diagnose"))?;
    let req = request_of(&job)?;
    let best_case = state.store.get_case(&best.case_id).await?;
    let best_spec: CaseSpec = serde_json::from_str(&best_case.spec_json)?;
    // The residual must exist before any probe runs: a field the best case cannot be compared
    // with would cost every probe's DEM time and then fail.
    let best_csv = best_case
        .profile_csv
        .clone()
        .ok_or_else(|| conflict("the best case has no stored profile"))?;
    let measured = measured_profile(state, &job, &req).await?;
    let request = req.clone();
    off_async(move || residual_exists(&measured, &request, &best_csv)).await??;

    let mut plan = Plan {
        best_case_id: best.case_id.clone(),
        best_params: best.params.clone(),
        friction: friction_neighbours(state, job_id, &req, best).await?,
        ..Default::default()
    };
    let id = store::random_token();
    for c in diagnose::applicable(&best_spec) {
        if opts
            .effects
            .as_ref()
            .is_some_and(|e| !e.contains(&c.effect))
        {
            continue;
        }
        let base_value = (c.base)(&best_spec);
        let probe_value = (c.probe)(&best_spec);
        let child = child_request(
            &req,
            &job.measured_csv,
            job.measured_mass_flow_g_s,
            &best_spec,
            c.overrides(&best_spec, probe_value),
            BTreeMap::new(),
            format!("diagnosis {id}: probe {}", c.effect.key()),
        )?;
        let sub = submit(state, &child).await?;
        plan.probes.push(ProbePlan {
            effect: c.effect,
            job_id: sub.id,
            base_value,
            probe_value,
        });
    }
    let options_json = serde_json::to_string(&opts)?;
    let plan_json = serde_json::to_string(&plan)?;
    state
        .store
        .create_diagnosis(&id, job_id, &options_json, &plan_json)
        .await?;
    tracing::info!(diagnosis = %id, job = %job_id, probes = plan.probes.len(), "diagnosis started");
    view(state, &state.store.get_diagnosis(&id).await?).await
}

/// The newest diagnosis of a job, as the API shows it.
pub async fn latest(state: &Scheduler, job_id: &str) -> Result<DiagnosisView> {
    state.store.get_job(job_id).await?;
    let row = state.store.latest_diagnosis(job_id).await?;
    view(state, &row).await
}

async fn view(state: &Scheduler, row: &DiagnosisRow) -> Result<DiagnosisView> {
    let plan: Plan = serde_json::from_str(&row.plan_json)?;
    let (mut finished, mut total) = (0, 0);
    let jobs = plan
        .probes
        .iter()
        .map(|p| p.job_id.clone())
        .chain(plan.recalibrations.iter().map(|r| r.job_id.clone()));
    for j in jobs {
        if let Ok(c) = state.store.job_counts(&j).await {
            finished += c.done + c.failed + c.cancelled;
            total += c.total();
        }
    }
    Ok(DiagnosisView {
        id: row.id.clone(),
        job_id: row.job_id.clone(),
        state: row.state,
        created_at: row.created_at,
        updated_at: row.updated_at,
        options: serde_json::from_str(&row.options_json).unwrap_or(Value::Null),
        best_case_id: plan.best_case_id.clone(),
        probe_jobs: plan
            .probes
            .iter()
            .map(|p| (p.effect.key().to_string(), p.job_id.clone()))
            .collect(),
        recalibration_jobs: plan
            .recalibrations
            .iter()
            .map(|r| (r.effect.key().to_string(), r.job_id.clone()))
            .collect(),
        recalibration_job_id: row.recal_job_id.clone(),
        cases_finished: finished,
        cases_total: total,
        error: row.error.clone(),
        report: row
            .report_json
            .as_deref()
            .and_then(|t| serde_json::from_str(t).ok()),
    })
}

/// Checks that the best case's field (`best_csv`) and the measured one share bins in the
/// ranked r range: the residual a diagnosis explains.
fn residual_exists(measured: &Profile, req: &JobRequest, best_csv: &str) -> Result<()> {
    let best_on = calib::model_profile_on(best_csv, measured)
        .map_err(|e| undiagnosable("measured.profile_csv", format!("no field residual: {e}")))?;
    let range = calib::r_range(preset_of(req), &req.ranking);
    Layout::common(measured, &[&best_on], range).map_err(|e| {
        undiagnosable(
            "measured.profile_csv",
            format!("no field residual to diagnose: {e}"),
        )
    })?;
    Ok(())
}

/// The job's measured field ([`crate::jobs::measured`]), which must carry its standard errors.
async fn measured_profile(
    state: &Scheduler,
    job: &store::JobRow,
    req: &JobRequest,
) -> Result<std::sync::Arc<Profile>> {
    let p = crate::jobs::measured(state, job, req).await?;
    if !p.has_vr_se() {
        return Err(undiagnosable(
            "measured.profile_csv",
            "has no vr_se_cm_s column: a diagnosis judges the residual against the measurement error",
        ));
    }
    Ok(p)
}

/// The grid axes of a job, as the plan expanded them.
fn grid_of(req: &JobRequest) -> BTreeMap<String, Vec<Value>> {
    req.grid.clone().unwrap_or_else(calib::paper_grid)
}

/// For each numeric grid axis with more than one value: the done cases one grid step either
/// side of the best case, everything else equal ([`diagnose::friction_neighbours`]).
async fn friction_neighbours(
    state: &Scheduler,
    job_id: &str,
    req: &JobRequest,
    best: &RankEntry,
) -> Result<Vec<(String, f64, String)>> {
    let done: Vec<(String, Map<String, Value>)> = state
        .store
        .job_cases(job_id)
        .await?
        .into_iter()
        .filter(|r| r.state == CaseState::Done)
        .map(|r| {
            let params = serde_json::from_str(&r.params_json).unwrap_or_default();
            (r.case_id, params)
        })
        .collect();
    Ok(diagnose::friction_neighbours(
        &grid_of(req),
        &best.params,
        &done,
    ))
}

/// A child job: the parent's preset, system, measured data, ranking and seed; the best case's
/// full spec as overrides; then `extra` and the child's own `grid`.
fn child_request(
    parent: &JobRequest,
    measured_csv: &str,
    measured_mass_flow_g_s: f64,
    best: &CaseSpec,
    extra: Map<String, Value>,
    grid: BTreeMap<String, Vec<Value>>,
    name: String,
) -> Result<JobRequest> {
    let mut overrides = match serde_json::to_value(best) {
        Ok(Value::Object(m)) => m,
        _ => return Err(Error::internal("case spec is not an object")),
    };
    overrides.remove("preset");
    overrides.remove("seed");
    // The parent's warm start came from the parent's grid centre; the recalibration grid
    // warm-starts (or not, as the parent did) from its own.
    overrides.remove("warm_start");
    overrides.remove("measure_targets");
    overrides.extend(extra);
    let mut grid = grid;
    if grid.is_empty() {
        // A one-case grid over a key the overrides already fix.
        grid.insert("mu_p".into(), vec![Value::from(best.mu_p)]);
    }
    Ok(JobRequest {
        name: Some(name),
        preset: parent.preset.clone(),
        system: Default::default(),
        overrides,
        grid: Some(grid),
        measured: Measured {
            dataset: None,
            profile_csv: Some(measured_csv.to_string()),
            mass_flow_g_s: Some(measured_mass_flow_g_s),
        },
        seed: Some(best.seed),
        ranking: parent.ranking.clone(),
        max_attempts: parent.max_attempts,
        warm_start: parent.warm_start,
        adaptive: parent.adaptive,
        // A recalibration grid is the diagnosis's own; it is not refined.
        refine: None,
    })
}
