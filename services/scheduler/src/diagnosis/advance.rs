//! Advancing a diagnosis, one housekeeping pass at a time. Each step reads what it needs from
//! the store (the stored cases of the probe and recalibration jobs), hands the arithmetic —
//! the common layout, the residual, the attribution, the conclusion, all in [`diagnose`] — to
//! the blocking pool as one piece, and writes the decision back: the recalibration jobs to
//! submit, or the report.

use diagnose::{Attribution, CandidateScore, Effect, Layout, Observation, Residual};
use serde_json::{Map, Value};
use store::{DiagnosisRow, DiagnosisUpdate};
use wire::{CaseState, DiagnosisState};

use super::{child_request, fail, grid_of, measured_profile, DiagnosisOptions, Plan, RecalPlan};
use crate::jobs::{preset_of, ranking_of, request_of, submit};
use crate::{off_async, Result, Scheduler};

/// One housekeeping pass over the diagnoses that wait for cases.
pub async fn advance_all(state: &Scheduler) -> Result<()> {
    for row in state.store.active_diagnoses().await? {
        if let Err(e) = advance(state, &row).await {
            tracing::warn!(diagnosis = %row.id, "diagnosis failed: {e}");
            state
                .store
                .update_diagnosis(
                    &row.id,
                    &DiagnosisUpdate {
                        error: Some(e.reason()),
                        ..DiagnosisUpdate::new(DiagnosisState::Failed)
                    },
                )
                .await?;
        }
    }
    Ok(())
}

async fn finished(state: &Scheduler, job_id: &str) -> Result<bool> {
    Ok(state.store.get_job(job_id).await?.ranking_json.is_some())
}

/// A done case as stored: what a diagnosis reads of it.
struct Stored {
    case_id: String,
    profile_csv: String,
    mass_flow_g_s: f64,
    mass_flow_se_g_s: f64,
}

async fn stored(state: &Scheduler, case_id: &str) -> Option<Stored> {
    let c = state.store.get_case(case_id).await.ok()?;
    if c.state != CaseState::Done {
        return None;
    }
    let se = c
        .result_json
        .as_deref()
        .and_then(wire::RunSummary::of_text)
        .and_then(|s| s.mass_flow_se_g_s)
        .unwrap_or(0.0);
    Some(Stored {
        case_id: case_id.to_string(),
        profile_csv: c.profile_csv?,
        mass_flow_g_s: c.mass_flow_g_s?,
        mass_flow_se_g_s: se,
    })
}

/// A stored case with its field on the measured bins.
struct CaseObs {
    case_id: String,
    profile: profile::Profile,
    mass_flow_g_s: f64,
    mass_flow_se_g_s: f64,
}

impl CaseObs {
    /// `None` when the case's field reaches none of the measured bins: it takes no part.
    fn of(s: &Stored, measured: &profile::Profile) -> Option<Self> {
        Some(CaseObs {
            case_id: s.case_id.clone(),
            profile: calib::model_profile_on(&s.profile_csv, measured).ok()?,
            mass_flow_g_s: s.mass_flow_g_s,
            mass_flow_se_g_s: s.mass_flow_se_g_s,
        })
    }

    fn obs(&self) -> Observation<'_> {
        Observation {
            profile: &self.profile,
            mass_flow_g_s: self.mass_flow_g_s,
            mass_flow_se_g_s: self.mass_flow_se_g_s,
        }
    }
}

/// A contender's effect and its recalibration's cases, each with its grid point.
type Recal<P, C> = (Effect, Vec<(P, C)>);

/// Everything one step reads, gathered from the store before the arithmetic.
struct Gathered {
    req: calib::JobRequest,
    measured: std::sync::Arc<profile::Profile>,
    measured_mass_flow_g_s: f64,
    measured_mass_flow_se_g_s: f64,
    alpha: f64,
    best: Stored,
    best_params: Map<String, Value>,
    friction: Vec<(String, f64, Stored)>,
    probes: Vec<(Effect, f64, f64, Stored)>,
    recalibrations: Vec<Recal<Map<String, Value>, Stored>>,
    /// The screen's attribution, once the probes are done; `None` while probing.
    attribution: Option<Attribution>,
}

/// What a step decided.
enum Next {
    /// The screen names contenders: recalibrate each.
    Recalibrate(Vec<CandidateScore>),
    Done(Box<diagnose::Report>),
}

/// The arithmetic of a step (pure; on the blocking pool): the residual of the best case on
/// the layout every case shares; while probing, the attribution and its contenders; after the
/// recalibrations (or when there are no contenders), the report. Returns the attribution
/// computed now (when probing) beside the decision.
fn assess(g: &Gathered) -> Result<(Option<Attribution>, Next)> {
    let measured = &*g.measured;
    let meas = Observation {
        profile: measured,
        mass_flow_g_s: g.measured_mass_flow_g_s,
        mass_flow_se_g_s: g.measured_mass_flow_se_g_s,
    };
    let best = CaseObs::of(&g.best, measured).ok_or_else(|| fail("the best case has no result"))?;
    let friction: Vec<(&str, f64, CaseObs)> = g
        .friction
        .iter()
        .filter_map(|(axis, d, s)| Some((axis.as_str(), *d, CaseObs::of(s, measured)?)))
        .collect();
    let probes: Vec<(&'static diagnose::Candidate, f64, f64, CaseObs)> = g
        .probes
        .iter()
        .filter_map(|(e, b, v, s)| {
            Some((diagnose::candidate(*e)?, *b, *v, CaseObs::of(s, measured)?))
        })
        .collect();
    let recal: Vec<Recal<&Map<String, Value>, CaseObs>> = g
        .recalibrations
        .iter()
        .map(|(e, cases)| {
            let obs = cases
                .iter()
                .filter_map(|(p, s)| Some((p, CaseObs::of(s, measured)?)))
                .collect();
            (*e, obs)
        })
        .collect();
    let range = calib::r_range(preset_of(&g.req), &g.req.ranking);
    let mut models: Vec<&profile::Profile> = vec![&best.profile];
    models.extend(friction.iter().map(|f| &f.2.profile));
    models.extend(probes.iter().map(|p| &p.3.profile));
    models.extend(recal.iter().flat_map(|r| r.1.iter().map(|c| &c.1.profile)));
    let diag_err = |e: diagnose::Error| super::bad("measured.profile_csv", e.to_string());
    let layout = Layout::common(measured, &models, range).map_err(diag_err)?;
    let before = Residual::of(&layout, &meas, &best.obs(), g.alpha).map_err(diag_err)?;

    let mut screened = None;
    let attribution = match &g.attribution {
        Some(a) => a.clone(),
        None => {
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
            let mut a = diagnose::attribute(&layout, &meas, &best.obs(), &dirs, &prb, g.alpha)
                .map_err(diag_err)?;
            if before.within_noise {
                a.close_gate("the best case already fits within noise");
            }
            let contenders = diagnose::contenders(&a);
            if !contenders.is_empty() {
                return Ok((Some(a), Next::Recalibrate(contenders)));
            }
            screened = Some(a.clone());
            a
        }
    };
    let recalibrations: Vec<diagnose::Recalibration<'_>> = recal
        .iter()
        .map(|(effect, cases)| diagnose::Recalibration {
            effect: *effect,
            cases: cases
                .iter()
                .map(|(params, o)| diagnose::Case {
                    case_id: &o.case_id,
                    params,
                    obs: o.obs(),
                })
                .collect(),
        })
        .collect();
    let best_case = diagnose::Case {
        case_id: &best.case_id,
        params: &g.best_params,
        obs: best.obs(),
    };
    let report = diagnose::conclude(
        &layout,
        &meas,
        &best_case,
        &before,
        attribution,
        &recalibrations,
        g.alpha,
    )
    .map_err(diag_err)?;
    Ok((screened, Next::Done(Box::new(report))))
}

/// Reads what the step needs: the best case, its friction neighbours, each probe's case and
/// every case of each recalibration.
async fn gather(
    state: &Scheduler,
    row: &DiagnosisRow,
    plan: &Plan,
    opts: &DiagnosisOptions,
) -> Result<Gathered> {
    let job = state.store.get_job(&row.job_id).await?;
    let req = request_of(&job)?;
    let best = stored(state, &plan.best_case_id)
        .await
        .ok_or_else(|| fail("the best case has no result"))?;
    let mut friction = Vec::new();
    for (axis, delta, case_id) in &plan.friction {
        if let Some(s) = stored(state, case_id).await {
            friction.push((axis.clone(), *delta, s));
        }
    }
    let mut probes = Vec::new();
    for p in &plan.probes {
        let ranking = ranking_of(state, &p.job_id).await?;
        let Some(e) = ranking.entries.iter().find(|e| e.state == CaseState::Done) else {
            continue;
        };
        if let Some(s) = stored(state, &e.case_id).await {
            probes.push((p.effect, p.base_value, p.probe_value, s));
        }
    }
    let mut recalibrations = Vec::new();
    for r in &plan.recalibrations {
        let mut cases = Vec::new();
        for jc in state.store.job_cases(&r.job_id).await? {
            if let Some(s) = stored(state, &jc.case_id).await {
                let params = serde_json::from_str(&jc.params_json).unwrap_or_default();
                cases.push((params, s));
            }
        }
        recalibrations.push((r.effect, cases));
    }
    Ok(Gathered {
        measured_mass_flow_se_g_s: opts
            .mass_flow_se_g_s
            .unwrap_or(0.01 * job.measured_mass_flow_g_s),
        measured_mass_flow_g_s: job.measured_mass_flow_g_s,
        measured: measured_profile(state, &job, &req).await?,
        req,
        alpha: opts.alpha,
        best,
        best_params: plan.best_params.clone(),
        friction,
        probes,
        recalibrations,
        attribution: if row.state == DiagnosisState::Probing {
            None
        } else {
            plan.attribution.clone()
        },
    })
}

async fn advance(state: &Scheduler, row: &DiagnosisRow) -> Result<()> {
    let mut plan: Plan = serde_json::from_str(&row.plan_json)?;
    let opts: DiagnosisOptions = serde_json::from_str(&row.options_json)?;
    let waiting: Vec<&String> = match row.state {
        DiagnosisState::Probing => plan.probes.iter().map(|p| &p.job_id).collect(),
        _ => plan.recalibrations.iter().map(|r| &r.job_id).collect(),
    };
    for j in waiting {
        if !finished(state, j).await? {
            return Ok(());
        }
    }
    if row.state != DiagnosisState::Probing && plan.attribution.is_none() {
        return Err(fail("the probes left no attribution"));
    }
    let gathered = gather(state, row, &plan, &opts).await?;
    let (gathered, assessed) = off_async(move || {
        let a = assess(&gathered);
        (gathered, a)
    })
    .await?;
    let (screened, next) = assessed?;
    if screened.is_some() {
        plan.attribution = screened;
    }
    match next {
        Next::Recalibrate(contenders) => {
            let job = state.store.get_job(&row.job_id).await?;
            let best_case = state.store.get_case(&plan.best_case_id).await?;
            let best_spec: hopper::CaseSpec = serde_json::from_str(&best_case.spec_json)?;
            for score in &contenders {
                let Some(c) = diagnose::candidate(score.effect) else {
                    continue;
                };
                let grid = diagnose::recalibration_grid(
                    c,
                    score,
                    &grid_of(&gathered.req),
                    &plan.best_params,
                    opts.recalibrate_friction,
                );
                let child = child_request(
                    &gathered.req,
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
            let update = DiagnosisUpdate {
                plan_json: Some(serde_json::to_string(&plan)?),
                ..DiagnosisUpdate::new(DiagnosisState::Recalibrating)
            };
            state.store.update_diagnosis(&row.id, &update).await?;
            tracing::info!(diagnosis = %row.id, contenders = plan.recalibrations.len(), "recalibrating");
        }
        Next::Done(report) => {
            let effect = report.attribution.effect;
            let recal_job_id = plan
                .recalibrations
                .iter()
                .find(|r| r.effect == effect)
                .map(|r| r.job_id.clone());
            let update = DiagnosisUpdate {
                plan_json: Some(serde_json::to_string(&plan)?),
                recal_job_id,
                report_json: Some(serde_json::to_string(&report)?),
                ..DiagnosisUpdate::new(DiagnosisState::Done)
            };
            state.store.update_diagnosis(&row.id, &update).await?;
            tracing::info!(diagnosis = %row.id, effect = effect.key(), "diagnosis done");
        }
    }
    Ok(())
}
