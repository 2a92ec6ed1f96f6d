//! The routes under `/v1`, `/healthz` and `/metrics`, bearer-token checks and body limits.
//! `table()` lists every route once; the router is built from it, and a test holds it and
//! `openapi.yaml` together in both directions. The handlers live by resource: `job`, `case`,
//! `figure` and `worker` (what workers call); this file has the table, the router and its
//! middleware, and the open routes.

mod case;
mod figure;
mod job;
mod worker;

use std::sync::atomic::Ordering;

use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, Request, State};
use axum::http::{header, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::MethodRouter;
use axum::{Json, Router};
use calib::JobRequest;
use http_body_util::BodyExt;
use serde::Deserialize;
use serde_json::{json, Value};
use store::{AttemptRow, CompleteOutcome, DoneResult, HeartbeatOutcome, LeaseQuery, Outcome};
use tower_http::trace::TraceLayer;
use wire::{
    HeartbeatRequest, HeartbeatResponse, LeaseRequest, LeaseResponse, Placement, ResultRequest,
    ResultResponse, EXPECTED_CASE_SECS_HEADER, JOB_FINISHED_HEADER,
};

use crate::error::{parse_json, Query};
use crate::{ApiError, SharedState};
use scheduler::diagnosis;
use scheduler::jobs::{self, job_view};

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
        route!(User post "/v1/jobs" => job::create_job),
        route!(User get "/v1/jobs" => job::list_jobs),
        route!(User get "/v1/jobs/{id}" => job::get_job),
        route!(User delete "/v1/jobs/{id}" => job::delete_job),
        route!(User post "/v1/jobs/{id}/cancel" => job::cancel_job),
        route!(User get "/v1/jobs/{id}/cases" => job::job_cases),
        route!(User get "/v1/jobs/{id}/cases.csv" => job::cases_csv),
        route!(User get "/v1/jobs/{id}/ranking" => job::ranking),
        route!(User get "/v1/jobs/{id}/posterior" => job::posterior),
        route!(User post "/v1/jobs/{id}/diagnosis" => job::start_diagnosis),
        route!(User get "/v1/jobs/{id}/diagnosis" => job::get_diagnosis),
        route!(User get "/v1/cases/{id}" => case::get_case),
        route!(User get "/v1/cases/{id}/profile" => case::case_profile),
        route!(User get "/v1/jobs/{id}/figures/{figure}" => figure::job_figure),
        route!(User get "/v1/jobs/{id}/report" => figure::job_report),
        route!(User get "/v1/cases/{id}/figures/{figure}" => figure::case_figure),
        route!(WorkerSmall post "/v1/worker/lease" => worker::lease),
        route!(WorkerSmall post "/v1/worker/cases/{id}/heartbeat" => worker::heartbeat),
        route!(WorkerSmall post "/v1/worker/cases/{id}/release" => worker::release),
        route!(WorkerResult post "/v1/worker/cases/{id}/result" => worker::post_result),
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
    s.sched.store.job_total().await?;
    s.sched.store.probe_write().await?;
    Ok(Json(
        json!({"status": "ok", "simulator_version": hopper::SIMULATOR_VERSION}),
    ))
}

async fn metrics(State(s): State<SharedState>) -> Result<Response, ApiError> {
    let m = &s.metrics;
    let mut out = String::new();
    out.push_str("# HELP hopper_cases Cases in the store by state.\n# TYPE hopper_cases gauge\n");
    let totals = s.sched.store.case_state_totals().await?;
    // Every stored state, zero or not, so a dashboard's series never vanish.
    for st in wire::CaseState::ALL
        .iter()
        .filter(|s| **s != wire::CaseState::Cancelled)
    {
        let n = totals.iter().find(|(k, _)| k == st).map_or(0, |(_, n)| *n);
        out.push_str(&format!("hopper_cases{{state=\"{st}\"}} {n}\n"));
    }
    out.push_str(&format!(
        "# HELP hopper_jobs Jobs in the store.\n# TYPE hopper_jobs gauge\nhopper_jobs {}\n",
        s.sched.store.job_total().await?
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
            &s.sched.jobs_created,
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
