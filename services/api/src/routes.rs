//! The routes under `/v1`, `/healthz` and `/metrics`, bearer-token checks and body limits.
//! `table()` lists every route once; the router is built from it, and a test holds it and
//! `openapi.yaml` together in both directions.

use std::sync::atomic::Ordering;

use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, Request, State};
use axum::http::{header, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::MethodRouter;
use axum::{Json, Router};
use calib::wire::{
    HeartbeatRequest, HeartbeatResponse, LeaseRequest, LeaseResponse, Placement, ResultRequest,
    ResultResponse, EXPECTED_CASE_SECS_HEADER, JOB_FINISHED_HEADER,
};
use calib::JobRequest;
use http_body_util::BodyExt;
use serde::Deserialize;
use serde_json::{json, Value};
use store::{AttemptRow, CompleteOutcome, DoneResult, HeartbeatOutcome, LeaseQuery, Outcome};
use tower_http::trace::TraceLayer;

use crate::diagnosis;
use crate::error::{parse_json, Query};
use crate::scheduler::{self, job_view};
use crate::{ApiError, SharedState};

/// Who may call a route: which token it needs and how large a body it may send.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// Health, metrics and the dashboard's static pages: no token.
    Open,
    /// The user token; request bodies up to `Config::body_limit`.
    User,
    /// The worker token; bodies up to `Config::result_body_limit` (a run's result).
    WorkerResult,
    /// The worker token; bodies up to `bounds::SMALL_BODY_LIMIT` (a name and a token).
    WorkerSmall,
}

/// One route: what `openapi.yaml` must list, and the handler that serves it.
pub struct Route {
    pub method: &'static str,
    pub path: &'static str,
    pub access: Access,
    handler: MethodRouter<SharedState>,
}

/// `route!(Access method "path" => handler)`: the method is named once, for the table and
/// for axum, so the two cannot disagree.
macro_rules! route {
    ($access:ident $method:ident $path:literal => $handler:expr) => {
        Route {
            method: stringify!($method),
            path: $path,
            access: Access::$access,
            handler: axum::routing::$method($handler),
        }
    };
}

/// The route table, written once: the router is built from it and only from it, and a
/// test holds it to `openapi.yaml` in both directions.
fn table() -> Vec<Route> {
    use crate::dashboard;
    vec![
        route!(Open get "/healthz" => healthz),
        route!(Open get "/metrics" => metrics),
        route!(Open get "/" => dashboard::page),
        route!(Open get "/jobs/{id}" => dashboard::page),
        route!(Open get "/cases/{id}" => dashboard::page),
        route!(Open get "/assets/dashboard.js" => dashboard::script),
        route!(Open get "/assets/dashboard.css" => dashboard::style),
        route!(User get "/v1/datasets" => datasets),
        route!(User post "/v1/jobs" => create_job),
        route!(User get "/v1/jobs" => list_jobs),
        route!(User get "/v1/jobs/{id}" => get_job),
        route!(User delete "/v1/jobs/{id}" => delete_job),
        route!(User post "/v1/jobs/{id}/cancel" => cancel_job),
        route!(User get "/v1/jobs/{id}/cases" => job_cases),
        route!(User get "/v1/jobs/{id}/ranking" => ranking),
        route!(User post "/v1/jobs/{id}/diagnosis" => start_diagnosis),
        route!(User get "/v1/jobs/{id}/diagnosis" => get_diagnosis),
        route!(User get "/v1/cases/{id}" => get_case),
        route!(User get "/v1/cases/{id}/profile" => case_profile),
        route!(User get "/v1/jobs/{id}/figures/{figure}" => job_figure),
        route!(User get "/v1/jobs/{id}/report" => job_report),
        route!(User get "/v1/cases/{id}/figures/{figure}" => case_figure),
        route!(WorkerSmall post "/v1/worker/lease" => lease),
        route!(WorkerSmall post "/v1/worker/cases/{id}/heartbeat" => heartbeat),
        route!(WorkerSmall post "/v1/worker/cases/{id}/release" => release),
        route!(WorkerResult post "/v1/worker/cases/{id}/result" => post_result),
    ]
}

/// Every route the router serves: (method, path, access) in OpenAPI's path syntax.
pub fn routes() -> Vec<(&'static str, &'static str, Access)> {
    table()
        .into_iter()
        .map(|r| (r.method, r.path, r.access))
        .collect()
}

/// Wraps one access family's routes in its body limit.
fn limited(r: Router<SharedState>, limit: usize) -> Router<SharedState> {
    r.layer(axum::extract::DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn(move |req, next| {
            limit_body(limit, req, next)
        }))
}

pub fn router(state: SharedState) -> Router {
    let cfg = state.config.clone();
    let (mut open, mut user, mut result, mut small) =
        (Router::new(), Router::new(), Router::new(), Router::new());
    for r in table() {
        let family = match r.access {
            Access::Open => &mut open,
            Access::User => &mut user,
            Access::WorkerResult => &mut result,
            Access::WorkerSmall => &mut small,
        };
        *family = std::mem::take(family).route(r.path, r.handler);
    }
    let user = limited(user, cfg.body_limit)
        .route_layer(middleware::from_fn_with_state(state.clone(), auth_user));
    // Leases, heartbeats and releases carry a name and a token: a small body limit, so only
    // the result route can make the server buffer a run's worth of data.
    let small = limited(small, crate::bounds::SMALL_BODY_LIMIT)
        .route_layer(middleware::from_fn_with_state(state.clone(), auth_worker));
    let result = limited(result, cfg.result_body_limit)
        .route_layer(middleware::from_fn_with_state(state.clone(), auth_worker));
    open.merge(user)
        .merge(small)
        .merge(result)
        .fallback(no_route)
        .method_not_allowed_fallback(no_method)
        .layer(middleware::from_fn_with_state(
            state.clone(),
            crate::guard::guard,
        ))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            count_requests,
        ))
        // Spans name the path, never the query: nothing a client put there (a token pasted
        // into a link) reaches the log.
        .layer(TraceLayer::new_for_http().make_span_with(|req: &Request| {
            tracing::debug_span!("request", method = %req.method(), path = %req.uri().path())
        }))
        .with_state(state)
}

async fn count_requests(State(s): State<SharedState>, req: Request, next: Next) -> Response {
    s.metrics.http_requests.fetch_add(1, Ordering::Relaxed);
    let path = req.uri().path().to_string();
    let resp = next.run(req).await;
    if resp.status().is_client_error() {
        s.metrics.bad_requests.fetch_add(1, Ordering::Relaxed);
    }
    if resp.status().is_server_error() {
        s.metrics.server_errors.fetch_add(1, Ordering::Relaxed);
        tracing::error!(status = resp.status().as_u16(), %path, "server error");
    }
    resp
}

/// How much of an oversized body is read and thrown away before the 413 is sent.
///
/// An HTTP/1 client writes its whole body before it reads the answer; a server that answers
/// early and closes leaves it with a broken pipe instead of the JSON error. Reading (and
/// discarding) the rest lets the client see why it was refused. Beyond this many bytes past
/// the limit — or a declared length beyond it — the server stops reading and the connection
/// closes: nobody gets to make it read without end.
const DRAIN_FACTOR: usize = 4;

/// Buffers the request body up to `limit` bytes; answers 413 (field `body`) beyond it.
async fn limit_body(limit: usize, req: Request, next: Next) -> Response {
    let drain_cap = limit.saturating_mul(DRAIN_FACTOR);
    let declared = req
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > drain_cap as u64) {
        return ApiError::too_large(limit).into_response();
    }
    let (parts, mut body) = req.into_parts();
    let mut kept = Vec::with_capacity(declared.map_or(0, |n| (n as usize).min(limit)));
    let mut total = 0usize;
    while let Some(frame) = body.frame().await {
        let frame = match frame {
            Ok(f) => f,
            Err(e) => return ApiError::malformed(format!("reading the body: {e}")).into_response(),
        };
        let Ok(data) = frame.into_data() else {
            continue;
        };
        total = total.saturating_add(data.len());
        if total <= limit {
            kept.extend_from_slice(&data);
        } else if total > drain_cap {
            break;
        }
    }
    if total > limit {
        return ApiError::too_large(limit).into_response();
    }
    next.run(Request::from_parts(parts, Body::from(kept))).await
}

async fn no_route() -> ApiError {
    ApiError::new(StatusCode::NOT_FOUND, "no_route", None, "no such route")
}

async fn no_method() -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        None,
        "method not allowed on this route",
    )
}

async fn auth_user(State(s): State<SharedState>, req: Request, next: Next) -> Response {
    match crate::auth::check_user(req.headers(), &s.config) {
        Ok(()) => next.run(req).await,
        Err(e) => e.into_response(),
    }
}

async fn auth_worker(State(s): State<SharedState>, req: Request, next: Next) -> Response {
    match crate::auth::check_worker(req.headers(), &s.config) {
        Ok(()) => next.run(req).await,
        Err(e) => e.into_response(),
    }
}

fn body_of(body: Result<Bytes, BytesRejection>, limit: usize) -> Result<Bytes, ApiError> {
    body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::too_large(limit)
        } else {
            ApiError::malformed(e.body_text())
        }
    })
}

/// 200 when the database answers and takes a write; 503 `storage_unavailable` when it cannot
/// be written (disk full, read-only), so a load balancer or an operator sees it at once.
async fn healthz(State(s): State<SharedState>) -> Result<Json<Value>, ApiError> {
    s.store.job_total().await?;
    s.store.probe_write().await?;
    Ok(Json(
        json!({"status": "ok", "simulator_version": hopper::SIMULATOR_VERSION}),
    ))
}

async fn metrics(State(s): State<SharedState>) -> Result<Response, ApiError> {
    let m = &s.metrics;
    let mut out = String::new();
    out.push_str("# HELP hopper_cases Cases in the store by state.\n# TYPE hopper_cases gauge\n");
    let totals = s.store.case_state_totals().await?;
    for st in ["queued", "running", "done", "failed"] {
        let n = totals.iter().find(|(k, _)| k == st).map_or(0, |(_, n)| *n);
        out.push_str(&format!("hopper_cases{{state=\"{st}\"}} {n}\n"));
    }
    out.push_str(&format!(
        "# HELP hopper_jobs Jobs in the store.\n# TYPE hopper_jobs gauge\nhopper_jobs {}\n",
        s.store.job_total().await?
    ));
    let counters = [
        (
            "hopper_http_requests_total",
            "HTTP requests served.",
            &m.http_requests,
        ),
        (
            "hopper_http_client_errors_total",
            "Requests answered with a 4xx.",
            &m.bad_requests,
        ),
        (
            "hopper_http_server_errors_total",
            "Requests answered with a 5xx.",
            &m.server_errors,
        ),
        (
            "hopper_jobs_created_total",
            "Jobs created.",
            &m.jobs_created,
        ),
        ("hopper_leases_total", "Leases granted.", &m.leases),
        (
            "hopper_heartbeats_total",
            "Heartbeats received.",
            &m.heartbeats,
        ),
        (
            "hopper_results_accepted_total",
            "Results accepted.",
            &m.results_accepted,
        ),
        (
            "hopper_results_duplicate_total",
            "Results ignored because the case had one.",
            &m.results_duplicate,
        ),
        (
            "hopper_results_requeued_total",
            "Retryable failures sent back to the queue.",
            &m.results_requeued,
        ),
        (
            "hopper_results_stale_total",
            "Failures from attempts whose lease had expired (the case left as it was).",
            &m.results_stale,
        ),
        (
            "hopper_results_refused_total",
            "Results whose lease token is none of the case's attempts (409).",
            &m.results_refused,
        ),
    ];
    for (name, help, v) in counters {
        out.push_str(&format!(
            "# HELP {name} {help}\n# TYPE {name} counter\n{name} {}\n",
            v.load(Ordering::Relaxed)
        ));
    }
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out).into_response())
}

async fn datasets() -> Json<Value> {
    let list: Vec<Value> = calib::datasets()
        .into_iter()
        .map(|d| json!({"id": d.id, "mass_flow_g_s": d.mass_flow_g_s, "provenance": d.provenance}))
        .collect();
    Json(json!({"datasets": list}))
}

async fn create_job(
    State(s): State<SharedState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = body_of(body, s.config.body_limit)?;
    let req: JobRequest = parse_json(&body)?;
    let sub = scheduler::submit(&s, &req).await?;
    s.launcher_state.wake.notify_one();
    Ok((StatusCode::CREATED, Json(sub)).into_response())
}

/// `?limit=&offset=` of the paged lists.
#[derive(Deserialize)]
struct ListQuery {
    limit: Option<i64>,
    offset: Option<i64>,
}

/// Largest page of a paged list.
const MAX_PAGE: i64 = 1000;
/// Largest `offset` (2^53 − 1: any integer a JSON client can hold exactly).
const MAX_OFFSET: i64 = (1 << 53) - 1;
/// Largest `?limit=` of a ranking (more than any job can have cases).
const MAX_RANKING_LIMIT: usize = 1_000_000;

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

async fn list_jobs(
    State(s): State<SharedState>,
    Query(q): Query<ListQuery>,
) -> Result<Json<Value>, ApiError> {
    let (limit, offset) = q.page()?;
    let rows = s.store.list_jobs_page(limit, offset).await?;
    let ids: Vec<String> = rows.iter().map(|j| j.id.clone()).collect();
    let aggs = s.store.job_aggregates(&ids).await?;
    let jobs: Vec<scheduler::JobView> = rows
        .iter()
        .map(|j| scheduler::view_from_agg(j, &aggs.get(&j.id).copied().unwrap_or_default()))
        .collect();
    let total = s.store.job_total().await?;
    Ok(Json(
        json!({"jobs": jobs, "total": total, "limit": limit, "offset": offset}),
    ))
}

async fn get_job(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Json<scheduler::JobView>, ApiError> {
    Ok(Json(job_view(&s, &id).await?))
}

async fn cancel_job(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Json<scheduler::JobView>, ApiError> {
    s.store.cancel_job(&id).await?;
    s.launcher_state.wake.notify_one();
    Ok(Json(job_view(&s, &id).await?))
}

async fn delete_job(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    s.store.delete_job(&id).await?;
    s.launcher_state.wake.notify_one();
    Ok(StatusCode::NO_CONTENT)
}

/// A case of a job as `GET /v1/jobs/{id}/cases` lists it.
pub(crate) fn case_json(r: &store::JobCaseRow) -> Value {
    json!({
        "case_id": r.case_id, "ord": r.ord,
        "params": serde_json::from_str::<Value>(&r.params_json).unwrap_or(Value::Null),
        "state": r.state, "attempts": r.attempts, "max_attempts": r.max_attempts,
        "progress": r.progress, "phase": r.phase, "worker": r.worker,
        "started_at": r.started_at, "finished_at": r.finished_at, "completions": r.completions,
        "mass_flow_g_s": r.mass_flow_g_s, "mass_flow_se_g_s": r.mass_flow_se_g_s, "wall_time_s": r.wall_time_s,
        "a0": r.a0, "a1": r.a1, "b0": r.b0, "b1": r.b1, "fit_error": r.fit_error,
        "objectives": r.objectives_json.as_deref().and_then(|t| serde_json::from_str::<Value>(t).ok()),
        "error_kind": r.error_kind, "error": r.error,
    })
}

async fn job_cases(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    Query(q): Query<ListQuery>,
) -> Result<Json<Value>, ApiError> {
    s.store.get_job(&id).await?;
    let (limit, offset) = q.page()?;
    let rows = s.store.job_cases_page(&id, limit, offset).await?;
    let total = s.store.job_counts(&id).await?.total();
    let attempts = s.store.job_attempts(&id).await?;
    let cases: Vec<Value> = rows
        .iter()
        .map(|r| {
            let runs: Vec<&AttemptRow> =
                attempts.iter().filter(|a| a.case_id == r.case_id).collect();
            let mut v = case_json(r);
            add_placement(&mut v, &runs);
            v
        })
        .collect();
    Ok(Json(
        json!({"job_id": id, "cases": cases, "total": total, "limit": limit, "offset": offset}),
    ))
}

#[derive(Deserialize)]
struct RankingQuery {
    /// Only the first entries (the dashboard's table); the ranking itself covers every case.
    limit: Option<usize>,
}

async fn ranking(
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
    let mut r = scheduler::ranking_of(&s, &id).await?;
    if let Some(n) = q.limit {
        r.entries.truncate(n);
    }
    Ok(Json(r))
}

/// Starts a diagnosis of a finished job; the body (optional) holds its options.
async fn start_diagnosis(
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
        Json(diagnosis::start(&s, &id, opts).await?),
    ))
}

async fn get_diagnosis(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Json<diagnosis::DiagnosisView>, ApiError> {
    Ok(Json(diagnosis::latest(&s, &id).await?))
}

/// `{figure}` is a figure key with `.svg`.
fn figure_key(figure: &str) -> Result<&str, ApiError> {
    figure
        .strip_suffix(".svg")
        .ok_or_else(|| ApiError::not_found(format!("figure {figure} (figures end in .svg)")))
}

fn svg(text: String) -> Response {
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
struct JobFigureQuery {
    /// Draw this case of the job instead of the best-ranked one.
    case: Option<String>,
}

async fn job_figure(
    State(s): State<SharedState>,
    Path((id, figure)): Path<(String, String)>,
    Query(q): Query<JobFigureQuery>,
) -> Result<Response, ApiError> {
    let key = figure_key(&figure)?;
    Ok(svg(crate::figures::job_figure(
        &s,
        &id,
        key,
        q.case.as_deref(),
    )
    .await?))
}

#[derive(Deserialize)]
struct CaseFigureQuery {
    /// Show this job's measured ṁ on ṁ(t).
    job: Option<String>,
}

async fn case_figure(
    State(s): State<SharedState>,
    Path((id, figure)): Path<(String, String)>,
    Query(q): Query<CaseFigureQuery>,
) -> Result<Response, ApiError> {
    let key = figure_key(&figure)?;
    Ok(svg(crate::figures::case_figure(
        &s,
        &id,
        key,
        q.job.as_deref(),
    )
    .await?))
}

async fn job_report(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let r = crate::figures::job_report(&s, &id).await?;
    Ok((
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        report::report_html(&r),
    )
        .into_response())
}

#[derive(Deserialize)]
struct CaseQuery {
    /// `summary`: the result without its bins, maps and ṁ series (the case page; its figures
    /// come as SVG).
    view: Option<String>,
}

/// The bulky parts of a stored result that `?view=summary` leaves out.
const RESULT_ARRAYS: [&str; 4] = ["profile", "profile_bulk", "maps", "mass_flow_series"];

async fn get_case(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    Query(q): Query<CaseQuery>,
) -> Result<Json<Value>, ApiError> {
    let c = s.store.get_case(&id).await?;
    let attempts = s.store.case_attempts(&id).await?;
    let mut result = c
        .result_json
        .as_deref()
        .and_then(|t| serde_json::from_str::<Value>(t).ok());
    if q.view.as_deref() == Some("summary") {
        if let Some(Value::Object(m)) = result.as_mut() {
            for k in RESULT_ARRAYS {
                m.remove(k);
            }
        }
    }
    let mut v = json!({
        "case_id": c.id, "state": c.state, "attempts": c.attempts, "max_attempts": c.max_attempts,
        "completions": c.completions,
        "spec": serde_json::from_str::<Value>(&c.spec_json).unwrap_or(Value::Null),
        "mass_flow_g_s": c.mass_flow_g_s, "a0": c.a0, "a1": c.a1, "b0": c.b0, "b1": c.b1, "fit_error": c.fit_error,
        "error_kind": c.error_kind, "error": c.error,
        "result": result,
    });
    add_placement(&mut v, &attempts.iter().collect::<Vec<_>>());
    Ok(Json(v))
}

/// Where a case ran: `host`, `slurm_job_id` and `slurm_array_task_id` of the attempt whose
/// result was taken (else the latest), and `runs`, every attempt with its outcome.
fn add_placement(v: &mut Value, runs: &[&AttemptRow]) {
    let main = runs
        .iter()
        .rev()
        .find(|a| a.outcome == "done" || a.outcome == "failed")
        .or(runs.last());
    v["host"] = json!(main.and_then(|a| a.host.clone()));
    v["slurm_job_id"] = json!(main.and_then(|a| a.slurm_job_id.clone()));
    v["slurm_array_task_id"] = json!(main.and_then(|a| a.slurm_array_task_id));
    v["runs"] = json!(runs);
}

fn store_placement(p: Option<Placement>) -> store::Placement {
    let p = p.unwrap_or_default();
    store::Placement {
        host: p.host,
        slurm_job_id: p.slurm_job_id,
        slurm_array_task_id: p.slurm_array_task_id,
    }
}

async fn case_profile(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let c = s.store.get_case(&id).await?;
    match c.profile_csv {
        Some(csv) => Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response()),
        None => Err(ApiError::not_found(format!(
            "case {id} has no profile yet (state {})",
            c.state
        ))),
    }
}

async fn lease(
    State(s): State<SharedState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = body_of(body, crate::bounds::SMALL_BODY_LIMIT)?;
    let req: LeaseRequest = parse_json(&body)?;
    crate::bounds::lease(&req)?;
    check_simulator(req.simulator_version.as_deref())?;
    let lease_secs = s.config.lease_secs;
    let placement = store_placement(req.placement);
    if let Some(j) = &placement.slurm_job_id {
        if let Ok(mut seen) = s.launcher_state.slurm_contacts.lock() {
            seen.insert(j.clone());
        }
    }
    let query = LeaseQuery {
        worker: &req.worker,
        lease_secs,
        job_id: req.job_id.as_deref(),
        time_left_s: req.time_left_s,
        placement: &placement,
    };
    match s.store.lease_with(&query).await? {
        None => {
            // Queued cases that do not fit the worker's walltime: say so, so it stops.
            let expected = match req.time_left_s {
                Some(left) => s
                    .store
                    .next_case_expected_secs(req.job_id.as_deref())
                    .await?
                    .filter(|e| *e > left),
                None => None,
            };
            if let Some(e) = expected {
                return Ok((
                    StatusCode::NO_CONTENT,
                    [(EXPECTED_CASE_SECS_HEADER, format!("{e:.1}"))],
                )
                    .into_response());
            }
            let finished = match req.job_id.as_deref() {
                Some(job) => match s.store.job_counts(job).await {
                    Ok(c) => c.queued + c.running == 0,
                    Err(store::Error::NotFound(_)) => true,
                    Err(e) => return Err(e.into()),
                },
                None => false,
            };
            Ok(if finished {
                (StatusCode::NO_CONTENT, [(JOB_FINISHED_HEADER, "true")]).into_response()
            } else {
                StatusCode::NO_CONTENT.into_response()
            })
        }
        Some(l) => {
            s.metrics.leases.fetch_add(1, Ordering::Relaxed);
            tracing::info!(case = %l.case_id, worker = %req.worker, attempt = l.attempt,
                host = ?placement.host, slurm_job = ?placement.slurm_job_id,
                slurm_task = ?placement.slurm_array_task_id, "leased");
            let spec: Value = serde_json::from_str(&l.spec_json).map_err(ApiError::internal)?;
            Ok(Json(LeaseResponse {
                case_id: l.case_id,
                lease_token: l.lease_token,
                spec,
                attempt: l.attempt,
                lease_secs,
                heartbeat_secs: (lease_secs / 3.0).max(0.1),
            })
            .into_response())
        }
    }
}

async fn heartbeat(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<HeartbeatResponse>, ApiError> {
    let body = body_of(body, crate::bounds::SMALL_BODY_LIMIT)?;
    let req: HeartbeatRequest = parse_json(&body)?;
    crate::bounds::heartbeat(&req)?;
    s.metrics.heartbeats.fetch_add(1, Ordering::Relaxed);
    let out = s
        .store
        .heartbeat(
            &id,
            &req.lease_token,
            s.config.lease_secs,
            req.progress,
            req.phase.as_deref(),
        )
        .await?;
    if out == HeartbeatOutcome::Renewed {
        s.store
            .touch_attempt(&req.lease_token, &store_placement(req.placement))
            .await?;
    }
    let status = match out {
        HeartbeatOutcome::Renewed => "renewed",
        HeartbeatOutcome::Lost => "lost",
        HeartbeatOutcome::Cancelled => "cancelled",
    };
    Ok(Json(HeartbeatResponse {
        status: status.into(),
    }))
}

async fn post_result(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<ResultResponse>, ApiError> {
    let body = body_of(body, s.config.result_body_limit)?;
    let req: ResultRequest = parse_json(&body)?;
    crate::bounds::token(&req.lease_token)?;
    crate::bounds::placement(req.placement.as_ref())?;
    let placement = store_placement(req.placement.clone());
    let outcome = match req.outcome.as_str() {
        "done" => {
            let result = req
                .result
                .ok_or_else(|| ApiError::invalid("result", "required when outcome is done"))?;
            // A case id names the simulator version (see `calib::case_id`): a result from a
            // worker of another version is another simulator's answer and must not be stored
            // under it.
            check_simulator(Some(
                result
                    .get("simulator_version")
                    .and_then(Value::as_str)
                    .ok_or_else(|| {
                        ApiError::invalid("result.simulator_version", "missing or not a string")
                    })?,
            ))?;
            let csv = req
                .profile_csv
                .ok_or_else(|| ApiError::invalid("profile_csv", "required when outcome is done"))?;
            let num = |k: &str| result.get(k).and_then(Value::as_f64);
            let mdot = num("mass_flow_g_s").ok_or_else(|| {
                ApiError::invalid("result.mass_flow_g_s", "missing or not a number")
            })?;
            Outcome::Done(DoneResult {
                result_json: result.to_string(),
                profile_csv: csv,
                mass_flow_g_s: mdot,
                mass_flow_se_g_s: num("mass_flow_se_g_s").unwrap_or(f64::NAN),
                wall_time_s: num("wall_time_s").unwrap_or(f64::NAN),
                fit: req.fit.map(|f| [f.a0, f.a1, f.b0, f.b1]),
                fit_error: req.fit_error,
            })
        }
        "failed" => {
            let kind = req.error_kind.unwrap_or_else(|| "error".into());
            crate::bounds::error_kind(&kind)?;
            Outcome::Failed {
                kind,
                error: crate::bounds::clip(
                    &req.error.unwrap_or_default(),
                    crate::bounds::MAX_ERROR,
                ),
                permanent: req.permanent,
            }
        }
        other => {
            return Err(ApiError::invalid(
                "outcome",
                format!("must be done or failed, got {other:?}"),
            ))
        }
    };
    let out = s.store.complete(&id, &req.lease_token, &outcome).await?;
    let status = match out {
        CompleteOutcome::Refused => {
            s.metrics.results_refused.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(case = %id, "result refused: its lease token is none of the case's");
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                "lease_mismatch",
                Some("lease_token".into()),
                "this lease token is not one of this case's attempts; nothing was changed",
            ));
        }
        CompleteOutcome::Stale => {
            s.metrics.results_stale.fetch_add(1, Ordering::Relaxed);
            "stale"
        }
        CompleteOutcome::Accepted => {
            s.metrics.results_accepted.fetch_add(1, Ordering::Relaxed);
            // The result is stored: a failing refresh must not turn its answer into a 5xx
            // (the worker would retry a result that is already in). Housekeeping refreshes
            // the job again and records the error on it.
            if let Err(e) = scheduler::case_finished(&s, &id).await {
                tracing::warn!(case = %id, "refreshing the jobs of the case: {e}");
            }
            "accepted"
        }
        CompleteOutcome::Requeued => {
            s.metrics.results_requeued.fetch_add(1, Ordering::Relaxed);
            "requeued"
        }
        CompleteOutcome::Duplicate => {
            s.metrics.results_duplicate.fetch_add(1, Ordering::Relaxed);
            "duplicate"
        }
    };
    let ended = match (out, &outcome) {
        (CompleteOutcome::Accepted, Outcome::Done(_)) => "done",
        (CompleteOutcome::Accepted, Outcome::Failed { .. }) => "failed",
        _ => status,
    };
    s.store
        .end_attempt(&req.lease_token, ended, &placement)
        .await?;
    tracing::info!(case = %id, status, "result");
    Ok(Json(ResultResponse {
        status: status.into(),
    }))
}

/// Refuses a worker of another simulator version (409 `simulator_mismatch`). A worker that
/// does not say (older ones) is let through at the lease; its result still names the version.
fn check_simulator(theirs: Option<&str>) -> Result<(), ApiError> {
    match theirs {
        Some(v) if v != hopper::SIMULATOR_VERSION => Err(ApiError::new(
            StatusCode::CONFLICT,
            "simulator_mismatch",
            Some("simulator_version".into()),
            format!(
                "this API runs simulator {}, the worker {}: upgrade the worker",
                hopper::SIMULATOR_VERSION,
                crate::bounds::clip(v, 64)
            ),
        )),
        _ => Ok(()),
    }
}

/// `POST /v1/worker/cases/{id}/release`: the worker gives its live lease back unfinished
/// (SIGTERM, preemption); the case is queued again at once without spending an attempt.
async fn release(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<Value>, ApiError> {
    let body = body_of(body, crate::bounds::SMALL_BODY_LIMIT)?;
    let req: calib::wire::ReleaseRequest = parse_json(&body)?;
    crate::bounds::token(&req.lease_token)?;
    s.store.get_case(&id).await?;
    let released = s.store.release(&id, &req.lease_token).await?;
    tracing::info!(case = %id, released, "lease released by its worker");
    Ok(Json(json!({
        "status": if released { "released" } else { "not_held" }
    })))
}
