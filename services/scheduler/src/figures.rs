//! Gathers what the figures are drawn from — a job's measured field, its cases' ṁ, the best
//! case's profile, one case's maps and ṁ(t) — from the store, and draws them with the report
//! crate. The SVG routes, the report route and `hopper report --db` all come here, so the
//! dashboard, the report and the CLI show the same pictures.
//!
//! Only columns and one profile CSV are read for a job figure: never the stored results of
//! every case.

use hopper::measure::CartesianMaps;
use report::{FlowPoint, JobInputs, Measured, Model};
use serde::Deserialize;
use store::JobCaseRow;

use crate::jobs::{self, job_view};
use crate::views::JobCaseView;
use crate::{off_async, Error, Result, Scheduler};

/// μg, μp, μw of a case row, from its spec.
fn mus(row: &JobCaseRow) -> (f64, f64, f64) {
    jobs::friction_of(&row.spec_json)
}

/// What the job figures of `job_id` are drawn from. The model is case `case` when given (it
/// must belong to the job), else the best-ranked case; none before a case has finished.
pub async fn job_inputs(state: &Scheduler, job_id: &str, case: Option<&str>) -> Result<JobInputs> {
    let job = state.store.get_job(job_id).await?;
    let req = jobs::request_of(&job)?;
    let preset = jobs::preset_of(&req);
    let base = calib::base_spec(&req).map_err(|e| Error::internal(e.to_string()))?;
    let rows = state.store.job_cases(job_id).await?;
    let flow_points = rows
        .iter()
        .filter(|r| r.state == wire::CaseState::Done)
        .filter_map(|r| {
            let (mu_g, mu_p, mu_w) = mus(r);
            Some(FlowPoint {
                mu_g,
                mu_p,
                mu_w,
                mass_flow_g_s: r.mass_flow_g_s?,
                mass_flow_se_g_s: r.mass_flow_se_g_s,
            })
        })
        .collect();
    let ranking = jobs::ranking_of(state, job_id).await?;
    let chosen = match case {
        Some(id) => Some(
            rows.iter()
                .find(|r| r.case_id == id)
                .ok_or_else(|| Error::NotFound(format!("case {id} in job {job_id}")))?,
        ),
        None => ranking
            .entries
            .iter()
            .find(|e| e.rank == Some(1))
            .and_then(|e| rows.iter().find(|r| r.case_id == e.case_id)),
    };
    // The model case's label, stored profile and wedge (its own spec's θw: a grid may vary it).
    let mut model_src = None;
    if let Some(row) = chosen {
        if let Some(csv) = state.store.case_profile_csv(&row.case_id).await? {
            let (mu_g, mu_p, mu_w) = mus(row);
            let who = if case.is_some() { "case" } else { "best case" };
            let theta_w =
                jobs::case_spec(&row.spec_json).map_or(base.theta_w_deg, |s| s.theta_w_deg);
            let label = format!("{who} μg = {mu_g:.2}, μp = {mu_p:.2}, μw = {mu_w:.2}");
            model_src = Some((label, csv, theta_w));
        }
    }
    let measured = jobs::measured(state, &job, &req).await?;
    let posterior = jobs::posterior(state, job_id).await.map_err(|e| match e {
        Error::NotReady(why) => why,
        other => other.to_string(),
    });
    let (m_dot, tolerance, r_range_cm) = (
        job.measured_mass_flow_g_s,
        req.ranking.mass_flow_tolerance,
        ranking.r_range_cm,
    );
    // The parsing, re-binning and both fits on the blocking pool.
    off_async(move || -> Result<JobInputs> {
        let model = match model_src {
            None => None,
            Some((label, csv, theta_w)) => {
                let (fit, fit_error) = match calib::fit_model(&csv, theta_w, preset) {
                    Ok(f) => (Some(f), None),
                    Err(e) => (None, Some(e)),
                };
                Some(Model {
                    label,
                    // On the measured bins (re-binned or interpolated) so that the profile
                    // lines and the residual map compare like with like, whatever the
                    // measured grid.
                    profile: match calib::model_profile_on(&csv, &measured) {
                        Ok(p) => p,
                        Err(_) => calib::model_profile(&csv, theta_w).map_err(Error::internal)?,
                    },
                    fit,
                    fit_error,
                })
            }
        };
        Ok(JobInputs {
            flow_points,
            measured_mass_flow_g_s: m_dot,
            mass_flow_tolerance: tolerance,
            measured: Measured::new(std::sync::Arc::unwrap_or_clone(measured)),
            model,
            r_range_cm,
            posterior,
        })
    })
    .await?
}

/// One job figure as SVG.
pub async fn job_figure(
    state: &Scheduler,
    job_id: &str,
    key: &str,
    case: Option<&str>,
) -> Result<String> {
    if !report::JOB_FIGURES.iter().any(|f| f.key == key) {
        return Err(Error::NotFound(format!("figure {key}")));
    }
    let inputs = job_inputs(state, job_id, case).await?;
    let key = key.to_string();
    off_async(move || report::job_figure(&key, &inputs))
        .await?
        .map_err(Error::from)
}

/// The parts of a stored run result the case figures read.
#[derive(Deserialize)]
struct StoredRun {
    mass_flow_g_s: f64,
    #[serde(default)]
    mass_flow_se_g_s: Option<f64>,
    #[serde(default)]
    warmup_s: f64,
    #[serde(default)]
    mass_flow_series: Vec<(f64, f64)>,
    maps: Option<CartesianMaps>,
    spec: StoredSpec,
}

#[derive(Deserialize)]
struct StoredSpec {
    theta_w_deg: f64,
    d0_cm: f64,
}

/// One case figure as SVG; with `job`, ṁ(t) also shows that job's measured ṁ.
pub async fn case_figure(
    state: &Scheduler,
    case_id: &str,
    key: &str,
    job: Option<&str>,
) -> Result<String> {
    let Some(figure) = report::CaseFigure::parse(key) else {
        return Err(Error::NotFound(format!("figure {key}")));
    };
    let c = state.store.get_case(case_id).await?;
    let Some(text) = c.result_json.as_deref() else {
        return Err(Error::NotFound(format!(
            "case {case_id} has no result yet (state {})",
            c.state
        )));
    };
    let run: StoredRun = serde_json::from_str(text).map_err(Error::internal)?;
    // Each figure's data checked here; its drawing handed to the blocking pool.
    let draw: Box<dyn FnOnce() -> report::Result<String> + Send> = match figure {
        report::CaseFigure::Map(q) => {
            let Some(maps) = run.maps else {
                return Err(Error::NotFound(format!("case {case_id} has no maps")));
            };
            let (theta_w, d0) = (run.spec.theta_w_deg, run.spec.d0_cm);
            Box::new(move || report::cartesian_map(&maps, q, theta_w, d0))
        }
        report::CaseFigure::MassFlowTime => {
            let measured = match job {
                Some(j) => Some(state.store.get_job(j).await?.measured_mass_flow_g_s),
                None => None,
            };
            Box::new(move || {
                report::mass_flow_time(
                    &run.mass_flow_series,
                    run.warmup_s,
                    run.mass_flow_g_s,
                    run.mass_flow_se_g_s.unwrap_or(f64::NAN),
                    measured,
                )
            })
        }
    };
    off_async(draw).await?.map_err(Error::from)
}

/// The whole report of a job: its header, ranking, every case's fit, the job figures and the
/// best case's figures.
pub async fn job_report(state: &Scheduler, job_id: &str) -> Result<report::Report> {
    let view = job_view(state, job_id).await?;
    let job = serde_json::to_value(&view)
        .and_then(serde_json::from_value)
        .map_err(Error::internal)?;
    let ranking = jobs::ranking_of(state, job_id).await?;
    let rows = state.store.job_cases(job_id).await?;
    let cases = rows
        .iter()
        .map(|r| serde_json::to_value(JobCaseView::of(r, None)).and_then(serde_json::from_value))
        .collect::<Result<Vec<_>, _>>()
        .map_err(Error::internal)?;
    let inputs = job_inputs(state, job_id, None).await?;
    let (inputs, drawn) = off_async(move || {
        let drawn: Vec<_> = report::JOB_FIGURES
            .iter()
            .map(|f| report::job_figure(f.key, &inputs).map(|svg| (f.title.to_string(), svg)))
            .collect();
        (inputs, drawn)
    })
    .await?;
    let mut figures = drawn
        .into_iter()
        .collect::<Result<Vec<_>, _>>()
        .map_err(Error::from)?;
    let best = ranking.entries.iter().find(|e| e.rank == Some(1));
    if let Some(b) = best {
        for f in report::CASE_FIGURES {
            let svg = case_figure(state, &b.case_id, f.key, Some(job_id)).await?;
            figures.push((
                format!(
                    "Best case (μg = {:.2}, μp = {:.2}, μw = {:.2}): {}",
                    b.mu_g, b.mu_p, b.mu_w, f.title
                ),
                svg,
            ));
        }
    }
    Ok(report::Report {
        job,
        measured_fit: inputs
            .measured
            .fit
            .as_ref()
            .map(|f| [f.a0, f.a1, f.b0, f.b1]),
        ranking,
        cases,
        figures,
        generated: report::utc_time(store::now()),
    })
}
