//! The SVG figures of a job and of a case, and a job's HTML report.

use super::*;

/// `{figure}` is a figure key with `.svg`.
pub(super) fn figure_key(figure: &str) -> Result<&str, ApiError> {
    figure
        .strip_suffix(".svg")
        .ok_or_else(|| ApiError::not_found(format!("figure {figure} (figures end in .svg)")))
}

pub(super) fn svg(text: String) -> Response {
    (
        [
            (header::CONTENT_TYPE, "image/svg+xml"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        text,
    )
        .into_response()
}

#[derive(Deserialize)]
pub(super) struct JobFigureQuery {
    /// Draw this case of the job instead of the best-ranked one.
    case: Option<String>,
}

pub(super) async fn job_figure(
    State(s): State<SharedState>,
    Path((id, figure)): Path<(String, String)>,
    Query(q): Query<JobFigureQuery>,
) -> Result<Response, ApiError> {
    let key = figure_key(&figure)?;
    Ok(svg(scheduler::figures::job_figure(
        &s.sched,
        &id,
        key,
        q.case.as_deref(),
    )
    .await?))
}

#[derive(Deserialize)]
pub(super) struct CaseFigureQuery {
    /// Show this job's measured ṁ on ṁ(t).
    job: Option<String>,
}

pub(super) async fn case_figure(
    State(s): State<SharedState>,
    Path((id, figure)): Path<(String, String)>,
    Query(q): Query<CaseFigureQuery>,
) -> Result<Response, ApiError> {
    let key = figure_key(&figure)?;
    Ok(svg(scheduler::figures::case_figure(
        &s.sched,
        &id,
        key,
        q.job.as_deref(),
    )
    .await?))
}

pub(super) async fn job_report(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let r = scheduler::figures::job_report(&s.sched, &id).await?;
    Ok((
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        report::report_html(&r),
    )
        .into_response())
}
