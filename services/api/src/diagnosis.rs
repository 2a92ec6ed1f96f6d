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
use diagnose::{Effect, Layout, Observation, Residual};
use hopper::CaseSpec;
use profile::Profile;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use store::{DiagnosisRow, DiagnosisUpdate};

use crate::jobs::{preset_of, ranking_of, request_of, submit};
use crate::{ApiError, SharedState};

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
    pub state: String,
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

fn bad(field: &str, reason: impl Into<String>) -> ApiError {
    ApiError::invalid(field, reason)
}

/// A failure of a diagnosis step, kept with its reason (unlike `ApiError::internal`, whose
/// reason a client never sees: this one is stored as the diagnosis's `error`).
fn fail(reason: impl Into<String>) -> ApiError {
    ApiError::new(
        axum::http::StatusCode::INTERNAL_SERVER_ERROR,
        "diagnosis_failed",
        None,
        reason,
    )
}

fn conflict(reason: impl Into<String>) -> ApiError {
    ApiError::new(
        axum::http::StatusCode::CONFLICT,
        "not_ready",
        Some("job".into()),
        reason,
    )
}

/// The job's own stored data cannot be diagnosed: a 409 (the request was valid; the job is
/// what stands in the way), naming the job's field.
fn undiagnosable(field: &str, reason: impl Into<String>) -> ApiError {
    ApiError::new(
        axum::http::StatusCode::CONFLICT,
        "not_diagnosable",
        Some(field.into()),
        reason,
    )
}

/// Starts a diagnosis of a finished job.
pub async fn start(
    state: &SharedState,
    job_id: &str,
    opts: DiagnosisOptions,
) -> Result<DiagnosisView, ApiError> {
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
        .find(|e| e.rank == Some(1) && e.state == "done")
        .ok_or_else(|| conflict("the job has no ranked case to diagnose"))?;
    let req = request_of(&job)?;
    let best_case = state.store.get_case(&best.case_id).await?;
    let best_spec: CaseSpec =
        serde_json::from_str(&best_case.spec_json).map_err(ApiError::internal)?;
    let measured = measured_profile(&job, &req)?;
    // The residual must exist before any probe runs: a field the best case cannot be compared
    // with would cost every probe's DEM time and then fail.
    let best_csv = best_case
        .profile_csv
        .as_deref()
        .ok_or_else(|| conflict("the best case has no stored profile"))?;
    let best_on = calib::model_profile_on(best_csv, &measured)
        .map_err(|e| undiagnosable("measured.profile_csv", format!("no field residual: {e}")))?;
    let range = calib::r_range(preset_of(&req), &req.ranking);
    Layout::common(&measured, &[&best_on], range).map_err(|e| {
        undiagnosable(
            "measured.profile_csv",
            format!("no field residual to diagnose: {e}"),
        )
    })?;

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
    let options_json = serde_json::to_string(&opts).map_err(ApiError::internal)?;
    let plan_json = serde_json::to_string(&plan).map_err(ApiError::internal)?;
    state
        .store
        .create_diagnosis(&id, job_id, &options_json, &plan_json)
        .await?;
    tracing::info!(diagnosis = %id, job = %job_id, probes = plan.probes.len(), "diagnosis started");
    view(state, &state.store.get_diagnosis(&id).await?).await
}

/// The newest diagnosis of a job, as the API shows it.
pub async fn latest(state: &SharedState, job_id: &str) -> Result<DiagnosisView, ApiError> {
    state.store.get_job(job_id).await?;
    let row = state.store.latest_diagnosis(job_id).await?;
    view(state, &row).await
}

async fn view(state: &SharedState, row: &DiagnosisRow) -> Result<DiagnosisView, ApiError> {
    let plan: Plan = serde_json::from_str(&row.plan_json).map_err(ApiError::internal)?;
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
        state: row.state.clone(),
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

fn measured_profile(job: &store::JobRow, req: &calib::JobRequest) -> Result<Profile, ApiError> {
    let p = crate::jobs::measured_of(job, req)?;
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

fn same(a: Option<&Value>, b: Option<&Value>) -> bool {
    match (a.and_then(Value::as_f64), b.and_then(Value::as_f64)) {
        (Some(x), Some(y)) => (x - y).abs() <= 1e-12 * x.abs().max(1.0),
        _ => a == b,
    }
}

/// For each numeric grid axis with more than one value: the done cases one grid step either
/// side of the best case, everything else equal.
async fn friction_neighbours(
    state: &SharedState,
    job_id: &str,
    req: &JobRequest,
    best: &RankEntry,
) -> Result<Vec<(String, f64, String)>, ApiError> {
    let rows = state.store.job_cases(job_id).await?;
    let mut out = Vec::new();
    for (axis, _) in grid_of(req).iter().filter(|(_, v)| v.len() > 1) {
        let Some(b) = best.params.get(axis).and_then(Value::as_f64) else {
            continue;
        };
        for r in rows.iter().filter(|r| r.state == "done") {
            let params: Map<String, Value> =
                serde_json::from_str(&r.params_json).unwrap_or_default();
            let Some(v) = params.get(axis).and_then(Value::as_f64) else {
                continue;
            };
            let others_equal = best
                .params
                .iter()
                .all(|(k, bv)| k == axis || same(params.get(k), Some(bv)));
            if others_equal && (v - b).abs() > 1e-12 && is_adjacent(&grid_of(req)[axis], b, v) {
                out.push((axis.clone(), v - b, r.case_id.clone()));
            }
        }
    }
    Ok(out)
}

/// `v` is the next value above or below `b` among an axis's values.
fn is_adjacent(values: &[Value], b: f64, v: f64) -> bool {
    let mut xs: Vec<f64> = values.iter().filter_map(Value::as_f64).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let Some(i) = xs.iter().position(|x| (x - b).abs() <= 1e-12) else {
        return false;
    };
    let near = |j: Option<usize>| {
        j.and_then(|j| xs.get(j))
            .is_some_and(|x| (x - v).abs() <= 1e-12)
    };
    near(i.checked_sub(1)) || near(Some(i + 1))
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
) -> Result<JobRequest, ApiError> {
    let mut overrides = match serde_json::to_value(best) {
        Ok(Value::Object(m)) => m,
        _ => return Err(ApiError::internal("case spec is not an object")),
    };
    overrides.remove("preset");
    overrides.remove("seed");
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
    })
}

/// One housekeeping pass over the diagnoses that wait for cases.
pub async fn advance_all(state: &SharedState) -> Result<(), ApiError> {
    for row in state.store.active_diagnoses().await? {
        if let Err(e) = advance(state, &row).await {
            tracing::warn!(diagnosis = %row.id, "diagnosis failed: {}", e.reason);
            state
                .store
                .update_diagnosis(
                    &row.id,
                    &DiagnosisUpdate {
                        state: "failed".into(),
                        error: Some(e.reason.clone()),
                        ..Default::default()
                    },
                )
                .await?;
        }
    }
    Ok(())
}

async fn finished(state: &SharedState, job_id: &str) -> Result<bool, ApiError> {
    Ok(state.store.get_job(job_id).await?.ranking_json.is_some())
}

/// A recalibration case: its grid point and its observation.
type RecalCase = (Map<String, Value>, CaseObs);

/// A done case's profile and ṁ.
struct CaseObs {
    case_id: String,
    profile: Profile,
    mass_flow_g_s: f64,
    mass_flow_se_g_s: f64,
}

impl CaseObs {
    fn obs(&self) -> Observation<'_> {
        Observation {
            profile: &self.profile,
            mass_flow_g_s: self.mass_flow_g_s,
            mass_flow_se_g_s: self.mass_flow_se_g_s,
        }
    }
}

/// A done case as the diagnosis sees it: its field evaluated on the measured bins.
async fn case_obs(state: &SharedState, case_id: &str, measured: &Profile) -> Option<CaseObs> {
    let c = state.store.get_case(case_id).await.ok()?;
    if c.state != "done" {
        return None;
    }
    let profile = calib::model_profile_on(c.profile_csv.as_deref()?, measured).ok()?;
    let se = c
        .result_json
        .as_deref()
        .and_then(|t| serde_json::from_str::<Value>(t).ok())
        .and_then(|v| v["mass_flow_se_g_s"].as_f64())
        .unwrap_or(0.0);
    Some(CaseObs {
        case_id: case_id.to_string(),
        profile,
        mass_flow_g_s: c.mass_flow_g_s?,
        mass_flow_se_g_s: se,
    })
}

async fn advance(state: &SharedState, row: &DiagnosisRow) -> Result<(), ApiError> {
    let mut plan: Plan = serde_json::from_str(&row.plan_json).map_err(ApiError::internal)?;
    let opts: DiagnosisOptions =
        serde_json::from_str(&row.options_json).map_err(ApiError::internal)?;
    let waiting: Vec<String> = match row.state.as_str() {
        "probing" => plan.probes.iter().map(|p| p.job_id.clone()).collect(),
        _ => plan
            .recalibrations
            .iter()
            .map(|r| r.job_id.clone())
            .collect(),
    };
    for j in &waiting {
        if !finished(state, j).await? {
            return Ok(());
        }
    }
    let job = state.store.get_job(&row.job_id).await?;
    let req = request_of(&job)?;
    let best_case = state.store.get_case(&plan.best_case_id).await?;
    let best_spec: CaseSpec =
        serde_json::from_str(&best_case.spec_json).map_err(ApiError::internal)?;
    let measured = measured_profile(&job, &req)?;
    let m_se = opts
        .mass_flow_se_g_s
        .unwrap_or(0.01 * job.measured_mass_flow_g_s);
    let meas = Observation {
        profile: &measured,
        mass_flow_g_s: job.measured_mass_flow_g_s,
        mass_flow_se_g_s: m_se,
    };
    let best = case_obs(state, &plan.best_case_id, &measured)
        .await
        .ok_or_else(|| fail("the best case has no result"))?;
    let mut friction = Vec::new();
    for (axis, delta, case_id) in &plan.friction {
        if let Some(o) = case_obs(state, case_id, &measured).await {
            friction.push((axis.clone(), *delta, o));
        }
    }
    let mut probes = Vec::new();
    for p in &plan.probes {
        let ranking = ranking_of(state, &p.job_id).await?;
        let Some(e) = ranking.entries.iter().find(|e| e.state == "done") else {
            continue;
        };
        let (Some(c), Some(o)) = (
            diagnose::candidate(p.effect),
            case_obs(state, &e.case_id, &measured).await,
        ) else {
            continue;
        };
        probes.push((c, p.base_value, p.probe_value, o));
    }
    // Every done case of each contender's recalibration, with its grid point.
    let mut recal: Vec<(Effect, Vec<RecalCase>)> = Vec::new();
    for r in &plan.recalibrations {
        let mut cases = Vec::new();
        for jc in state.store.job_cases(&r.job_id).await? {
            if let Some(o) = case_obs(state, &jc.case_id, &measured).await {
                let params = serde_json::from_str(&jc.params_json).unwrap_or_default();
                cases.push((params, o));
            }
        }
        recal.push((r.effect, cases));
    }
    let preset = preset_of(&req);
    let range = calib::r_range(preset, &req.ranking);
    let mut models: Vec<&Profile> = vec![&best.profile];
    models.extend(friction.iter().map(|f| &f.2.profile));
    models.extend(probes.iter().map(|p| &p.3.profile));
    models.extend(recal.iter().flat_map(|r| r.1.iter().map(|c| &c.1.profile)));
    let diag_err = |e: diagnose::Error| bad("measured.profile_csv", e.to_string());
    let layout = Layout::common(&measured, &models, range).map_err(diag_err)?;
    let before = Residual::of(&layout, &meas, &best.obs(), opts.alpha).map_err(diag_err)?;

    if row.state == "probing" {
        let dirs: Vec<diagnose::Direction<'_>> = friction
            .iter()
            .map(|(axis, delta, o)| diagnose::Direction {
                param: axis,
                delta: *delta,
                obs: o.obs(),
            })
            .collect();
        let prb: Vec<diagnose::Probe<'_>> = probes
            .iter()
            .map(|(c, b, v, o)| diagnose::Probe {
                candidate: c,
                base_value: *b,
                probe_value: *v,
                obs: o.obs(),
            })
            .collect();
        let mut attribution =
            diagnose::attribute(&layout, &meas, &best.obs(), &dirs, &prb, opts.alpha)
                .map_err(diag_err)?;
        if before.within_noise {
            attribution.close_gate("the best case already fits within noise");
        }
        let contenders = diagnose::contenders(&attribution);
        plan.attribution = Some(attribution);
        if !contenders.is_empty() {
            for score in &contenders {
                let Some(c) = diagnose::candidate(score.effect) else {
                    continue;
                };
                let grid = recalibration_grid(c, score, &req, &plan, &opts);
                let child = child_request(
                    &req,
                    &job.measured_csv,
                    job.measured_mass_flow_g_s,
                    &best_spec,
                    (c.enable)(&best_spec),
                    grid,
                    format!("diagnosis {}: recalibrate with {}", row.id, c.effect.key()),
                )?;
                let sub = submit(state, &child).await?;
                plan.recalibrations.push(RecalPlan {
                    effect: c.effect,
                    job_id: sub.id,
                });
            }
            state
                .store
                .update_diagnosis(
                    &row.id,
                    &DiagnosisUpdate {
                        state: "recalibrating".into(),
                        plan_json: Some(serde_json::to_string(&plan).map_err(ApiError::internal)?),
                        ..Default::default()
                    },
                )
                .await?;
            tracing::info!(diagnosis = %row.id, contenders = plan.recalibrations.len(), "recalibrating");
            return Ok(());
        }
    }

    let mut attribution = plan
        .attribution
        .clone()
        .ok_or_else(|| fail("the probes left no attribution"))?;
    // Each contender's best recalibrated case: the least χ² over every observable.
    let mut bests: Vec<(Effect, &Map<String, Value>, &CaseObs, Residual)> = Vec::new();
    for (effect, cases) in &recal {
        let mut best_of: Option<(&Map<String, Value>, &CaseObs, Residual)> = None;
        for (params, o) in cases {
            let r = Residual::of(&layout, &meas, &o.obs(), opts.alpha).map_err(diag_err)?;
            if best_of
                .as_ref()
                .is_none_or(|b| r.chi2_total < b.2.chi2_total)
            {
                best_of = Some((params, o, r));
            }
        }
        let Some((params, o, r)) = best_of else {
            continue;
        };
        if let Some(row) = attribution
            .candidates
            .iter_mut()
            .find(|c| c.effect == *effect)
        {
            row.chi2_dof_recalibrated = Some(r.chi2_dof_vr);
        }
        bests.push((*effect, params, o, r));
    }
    // Between the contenders, the verdict (`diagnose::verdict`): the least χ², unless it beats
    // the screen's leader by less than the χ²₁ critical value.
    let screen: Vec<Effect> = attribution.candidates.iter().map(|c| c.effect).collect();
    let totals: Vec<(Effect, f64)> = bests.iter().map(|b| (b.0, b.3.chi2_total)).collect();
    let decided = diagnose::verdict(&screen, &totals, opts.alpha);
    let n_recal = bests.len();
    let winner = decided.and_then(|(e, _)| bests.into_iter().find(|b| b.0 == e));
    let before_summary = diagnose::Summary::of(&best.case_id, plan.best_params.clone(), &before);
    let mut report = diagnose::Report {
        parameter: None,
        chi2_dof_before: before.chi2_dof_vr,
        chi2_dof_after: None,
        conclusion: String::new(),
        before: before_summary,
        after: None,
        residual_before: before.clone(),
        residual_after: None,
        attribution,
    };
    let mut recal_job_id = None;
    if let Some((effect, params, o, after)) = winner {
        let c = diagnose::candidate(effect);
        report.attribution.effect = effect;
        report.parameter = c.and_then(|c| {
            params
                .get(c.param)
                .and_then(Value::as_f64)
                .map(|v| diagnose::Fitted {
                    param: c.param.to_string(),
                    value: v,
                    unit: c.unit.to_string(),
                })
        });
        report.chi2_dof_after = Some(after.chi2_dof_vr);
        report.after = Some(diagnose::Summary::of(&o.case_id, params.clone(), &after));
        let contest = match decided.map(|d| d.1) {
            Some(diagnose::Decided::ScreenLeader { rival, delta_chi2 }) => format!(
                " Recalibrated {n_recal} contenders; {} left {delta_chi2:.1} less χ², under the \
                 χ²₁ critical value {:.2}: the recalibrations cannot tell the two apart, and \
                 the screen's leader stands.",
                rival.key(),
                diagnose::verdict::critical_chi2_1(opts.alpha)
            ),
            _ if n_recal > 1 => {
                format!(" Recalibrated {n_recal} contenders; it left the least χ².")
            }
            _ => String::new(),
        };
        report.conclusion = format!(
            "{}: adding {} = {} cuts the v_r χ²/dof from {:.2} to {:.2} ({}).{contest}",
            effect.key(),
            report.parameter.as_ref().map_or("?", |p| p.param.as_str()),
            report.parameter.as_ref().map_or(f64::NAN, |p| p.value),
            before.chi2_dof_vr,
            after.chi2_dof_vr,
            if after.within_noise {
                "the model now fits within noise"
            } else {
                "a residual remains"
            }
        );
        report.residual_after = Some(after);
        recal_job_id = plan
            .recalibrations
            .iter()
            .find(|r| r.effect == effect)
            .map(|r| r.job_id.clone());
    } else if report.residual_before.within_noise {
        report.attribution.effect = Effect::None;
        report.conclusion = format!(
            "none: the best case already fits within noise (χ²/dof {:.2}, p = {:.2}).",
            report.residual_before.chi2_total / report.residual_before.dof_total as f64,
            report.residual_before.p_value
        );
    } else {
        report.attribution.effect = Effect::None;
        report.conclusion = format!(
            "none: no candidate explains the residual significantly beyond friction (χ²/dof {:.2}).",
            report.chi2_dof_before
        );
    }
    state
        .store
        .update_diagnosis(
            &row.id,
            &DiagnosisUpdate {
                state: "done".into(),
                plan_json: Some(serde_json::to_string(&plan).map_err(ApiError::internal)?),
                recal_job_id,
                report_json: Some(serde_json::to_string(&report).map_err(ApiError::internal)?),
                ..Default::default()
            },
        )
        .await?;
    tracing::info!(diagnosis = %row.id, effect = report.attribution.effect.key(), "diagnosis done");
    Ok(())
}

/// The recalibration grid of one contender: its parameter's values around the estimate, and
/// (unless the options keep friction fixed) each friction axis of the job at the best value
/// and its grid neighbours.
fn recalibration_grid(
    c: &diagnose::Candidate,
    score: &diagnose::CandidateScore,
    req: &JobRequest,
    plan: &Plan,
    opts: &DiagnosisOptions,
) -> BTreeMap<String, Vec<Value>> {
    let mut grid = BTreeMap::new();
    grid.insert(
        c.param.to_string(),
        diagnose::recalibration_values(c, score)
            .into_iter()
            .map(Value::from)
            .collect(),
    );
    if opts.recalibrate_friction {
        for (axis, values) in grid_of(req).iter().filter(|(_, v)| v.len() > 1) {
            let Some(b) = plan.best_params.get(axis).and_then(Value::as_f64) else {
                continue;
            };
            let near: Vec<Value> = values
                .iter()
                .filter(|v| {
                    v.as_f64()
                        .is_some_and(|x| (x - b).abs() <= 1e-12 || is_adjacent(values, b, x))
                })
                .cloned()
                .collect();
            grid.insert(axis.clone(), near);
        }
    }
    grid
}
