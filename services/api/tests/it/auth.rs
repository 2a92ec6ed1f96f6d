//! Who may call what, as a table run in process (`Router::oneshot`) over every token
//! configuration: no family falls open when one token is set, the scheme is
//! case-insensitive, and a server that listens beyond loopback needs both tokens.
#![allow(clippy::unwrap_used)]

use std::sync::Arc;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use tower::ServiceExt;

const USER: &str = "user-secret";
const WORKER: &str = "worker-secret";

async fn state(dir: &tempfile::TempDir, user: bool, worker: bool) -> api::SharedState {
    let store = store::Store::open(&dir.path().join("auth.db"))
        .await
        .unwrap();
    let config = api::Config {
        user_token: user.then(|| USER.into()),
        worker_token: worker.then(|| WORKER.into()),
        ..Default::default()
    };
    Arc::new(api::AppState::new(store, config))
}

/// (method, path, body).
type Route = (&'static str, &'static str, &'static str);
/// One user route, one worker route.
const USER_ROUTE: Route = ("GET", "/v1/jobs", "");
const WORKER_ROUTE: Route = ("POST", "/v1/worker/lease", r#"{"worker": "w"}"#);

async fn call(s: &api::SharedState, route: Route, auth: Option<&str>) -> StatusCode {
    let (method, path, body) = route;
    let mut req = Request::builder()
        .method(method)
        .uri(path)
        .header("content-type", "application/json");
    if let Some(a) = auth {
        req = req.header("authorization", a);
    }
    let resp = api::router(s.clone())
        .oneshot(req.body(Body::from(body.to_string())).unwrap())
        .await
        .unwrap();
    resp.status()
}

#[tokio::test]
async fn each_token_configuration_opens_only_what_it_should() {
    let bearer = |t: &str| format!("Bearer {t}");
    let (u, w) = (bearer(USER), bearer(WORKER));
    let lower = format!("bearer {USER}");
    let lower_w = format!("BEARER {WORKER}");
    let longer = format!("Bearer {USER}x");
    // (user token set, worker token set, route, authorization, expected status)
    let table: Vec<(bool, bool, Route, Option<&str>, u16)> = vec![
        // No token at all (loopback only): both families open.
        (false, false, USER_ROUTE, None, 200),
        (false, false, WORKER_ROUTE, None, 204),
        // Worker token only: user routes closed, whatever is presented.
        (false, true, USER_ROUTE, None, 403),
        (false, true, USER_ROUTE, Some(&w), 403),
        (false, true, USER_ROUTE, Some("Bearer anything"), 403),
        (false, true, WORKER_ROUTE, None, 401),
        (false, true, WORKER_ROUTE, Some(&w), 204),
        (false, true, WORKER_ROUTE, Some("Bearer guess"), 403),
        // User token only: worker routes need it.
        (true, false, USER_ROUTE, None, 401),
        (true, false, USER_ROUTE, Some(&u), 200),
        (true, false, WORKER_ROUTE, None, 401),
        (true, false, WORKER_ROUTE, Some(&u), 204),
        (true, false, WORKER_ROUTE, Some("Bearer guess"), 403),
        // Both.
        (true, true, USER_ROUTE, None, 401),
        (true, true, USER_ROUTE, Some(&u), 200),
        (true, true, USER_ROUTE, Some(&lower), 200),
        (true, true, USER_ROUTE, Some(&w), 403),
        (true, true, USER_ROUTE, Some("Basic dXNlcjpzZWNyZXQ="), 401),
        (true, true, USER_ROUTE, Some(&longer), 403),
        (true, true, WORKER_ROUTE, Some(&w), 204),
        (true, true, WORKER_ROUTE, Some(&lower_w), 204),
        (true, true, WORKER_ROUTE, Some(&u), 204),
        (true, true, WORKER_ROUTE, Some("Bearer guess"), 403),
    ];
    let dir = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (user, worker, route, auth, expect) in table {
        let s = state(&dir, user, worker).await;
        let got = call(&s, route, auth).await;
        if got.as_u16() != expect {
            failures.push(format!(
                "user token {user}, worker token {worker}, {} {} with {auth:?}: {got}, expected {expect}",
                route.0, route.1
            ));
        }
        s.sched.store.close().await;
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[tokio::test]
async fn a_server_beyond_loopback_needs_both_tokens() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("expose.db");
    let any = "0.0.0.0:0".parse().unwrap();
    for (user, worker) in [(None, None), (Some(USER), None), (None, Some(WORKER))] {
        let cfg = api::Config {
            user_token: user.map(Into::into),
            worker_token: worker.map(Into::into),
            ..Default::default()
        };
        let e = api::start(&db, any, cfg, None)
            .await
            .err()
            .unwrap_or_else(|| panic!("started open on 0.0.0.0 with {user:?}, {worker:?}"));
        assert!(format!("{e:#}").contains("refusing to listen"), "{e:#}");
    }
    // Refused before the database was touched.
    assert!(!db.exists());
    for cfg in [
        api::Config {
            user_token: Some(USER.into()),
            worker_token: Some(WORKER.into()),
            ..Default::default()
        },
        api::Config {
            insecure_no_auth: true,
            ..Default::default()
        },
    ] {
        let server = api::start(&db, any, cfg, None).await.unwrap();
        server.shutdown().await;
    }
}
