//! `/v1/jobs`: submit, list, read, cancel and delete jobs; their cases, ranking and diagnosis.

use scheduler::views::{self, JobCaseView, Page, Placement};

use super::*;

pub(super) async fn create_job(
    State(s): State<SharedState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = body_of(body, s.config.body_limit)?;
    let req: JobRequest = parse_json(&body)?;
    let sub = jobs::submit(&s.sched, &req).await?;
    s.sched.wake.notify_one();
    Ok((StatusCode::CREATED, Json(sub)).into_response())
}

/// `?limit=&offset=` of the paged lists.
#[derive(Deserialize)]
pub(super) struct ListQuery {
    limit: Option<i64>,
    offset: Option<i64>,
}

/// Largest page of a paged list.
pub(super) const MAX_PAGE: i64 = 1000;

/// Largest `offset` (2^53 − 1: any integer a JSON client can hold exactly).
pub(super) const MAX_OFFSET: i64 = (1 << 53) - 1;

/// Largest `?limit=` of a ranking (more than any job can have cases).
pub(super) const MAX_RANKING_LIMIT: usize = 1_000_000;

impl ListQuery {
    /// The page asked for; out of range is a 400 naming the parameter, as `openapi.yaml`
    /// bounds it, rather than a silent clamp that answers another question.
    fn page(&self) -> Result<(i64, i64), ApiError> {
        let limit = self.limit.unwrap_or(100);
        if !(1..=MAX_PAGE).contains(&limit) {
            return Err(ApiError::bad_query(
                "limit",
                format!("must be in 1..={MAX_PAGE}, got {limit}"),
            ));
        }
        let offset = self.offset.unwrap_or(0);
        if !(0..=MAX_OFFSET).contains(&offset) {
            return Err(ApiError::bad_query(
                "offset",
                format!("must be in 0..={MAX_OFFSET}, got {offset}"),
            ));
        }
        Ok((limit, offset))
    }
}

pub(super) async fn list_jobs(
    State(s): State<SharedState>,
    Query(q): Query<ListQuery>,
) -> Result<Json<Page<views::Jobs>>, ApiError> {
    let (limit, offset) = q.page()?;
    let rows = s.sched.store.list_jobs_page(limit, offset).await?;
    let ids: Vec<String> = rows.iter().map(|j| j.id.clone()).collect();
    let aggs = s.sched.store.job_aggregates(&ids).await?;
    let jobs: Vec<jobs::JobView> = rows
        .iter()
        .map(|j| jobs::view_from_agg(j, &aggs.get(&j.id).copied().unwrap_or_default()))
        .collect();
    Ok(Json(Page {
        items: views::Jobs { jobs },
        total: s.sched.store.job_total().await?,
        limit,
        offset,
    }))
}

pub(super) async fn get_job(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Json<jobs::JobView>, ApiError> {
    Ok(Json(job_view(&s.sched, &id).await?))
}

pub(super) async fn cancel_job(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Json<jobs::JobView>, ApiError> {
    s.sched.store.cancel_job(&id).await?;
    s.sched.wake.notify_one();
    Ok(Json(job_view(&s.sched, &id).await?))
}

pub(super) async fn delete_job(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    s.sched.store.delete_job(&id).await?;
    s.sched.wake.notify_one();
    Ok(StatusCode::NO_CONTENT)
}

/// `GET /v1/jobs/{id}/cases.csv`: every case of the job as one CSV table for pandas (issue
/// 20; the columns are `export::JOB_CASE_COLUMNS` and the case parameters), whatever the
/// cases' states. Not paged: a job holds at most `Settings::max_cases` grid cases and the
/// refinement's budget.
pub(super) async fn cases_csv(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let table = scheduler::table::cases_table(&s.sched, &id).await?;
    let csv = table
        .to_csv()
        .map_err(|e| ApiError::from(scheduler::Error::Internal(e.to_string())))?;
    Ok((
        [
            (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{id}-cases.csv\""),
            ),
        ],
        csv,
    )
        .into_response())
}

pub(super) async fn job_cases(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    Query(q): Query<ListQuery>,
) -> Result<Json<Page<views::JobCases>>, ApiError> {
    s.sched.store.get_job(&id).await?;
    let (limit, offset) = q.page()?;
    let rows = s.sched.store.job_cases_page(&id, limit, offset).await?;
    let total = s.sched.store.job_counts(&id).await?.total();
    let attempts = s.sched.store.job_attempts(&id).await?;
    let cases = rows
        .iter()
        .map(|r| {
            let runs: Vec<AttemptRow> = attempts
                .iter()
                .filter(|a| a.case_id == r.case_id)
                .cloned()
                .collect();
            JobCaseView::of(r, Some(Placement::of(runs)))
        })
        .collect();
    Ok(Json(Page {
        items: views::JobCases { job_id: id, cases },
        total,
        limit,
        offset,
    }))
}

#[derive(Deserialize)]
pub(super) struct RankingQuery {
    /// Only the first entries (the dashboard's table); the ranking itself covers every case.
    limit: Option<usize>,
}

/// The posterior over the job's parameters from its cases so far, through the surrogates
/// (issue 19): marginals with 68 % and 95 % intervals, correlations, the directions the data
/// do not pin, the cases inside the 95 % region, and the best objective's convergence.
/// 409 `not_ready` while fewer than three cases have results.
pub(super) async fn posterior(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Json<calib::PosteriorReport>, ApiError> {
    Ok(Json(std::sync::Arc::unwrap_or_clone(
        jobs::posterior(&s.sched, &id).await?,
    )))
}

pub(super) async fn ranking(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    Query(q): Query<RankingQuery>,
) -> Result<Json<calib::Ranking>, ApiError> {
    if let Some(n) = q.limit.filter(|&n| n > MAX_RANKING_LIMIT) {
        return Err(ApiError::bad_query(
            "limit",
            format!("must be at most {MAX_RANKING_LIMIT}, got {n}"),
        ));
    }
    let mut r = jobs::ranking_of(&s.sched, &id).await?;
    if let Some(n) = q.limit {
        r.entries.truncate(n);
    }
    Ok(Json(r))
}

/// Starts a diagnosis of a finished job; the body (optional) holds its options.
pub(super) async fn start_diagnosis(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<(StatusCode, Json<diagnosis::DiagnosisView>), ApiError> {
    let body = body_of(body, s.config.body_limit)?;
    let opts: diagnosis::DiagnosisOptions = if body.iter().all(u8::is_ascii_whitespace) {
        Default::default()
    } else {
        parse_json(&body)?
    };
    Ok((
        StatusCode::ACCEPTED,
        Json(diagnosis::start(&s.sched, &id, opts).await?),
    ))
}

pub(super) async fn get_diagnosis(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Json<diagnosis::DiagnosisView>, ApiError> {
    Ok(Json(diagnosis::latest(&s.sched, &id).await?))
}
