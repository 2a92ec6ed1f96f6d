//! Helpers shared by the API's in-process test files: an API state on a real SQLite file and
//! JSON calls through `Router::oneshot`.
#![allow(dead_code, clippy::unwrap_used)]

use std::sync::Arc;

use axum::body::Body;
use axum::http::Request;
use http_body_util::BodyExt;
use serde_json::Value;
use tower::ServiceExt;

/// An API state on `name` in `dir` with `config`.
pub async fn state_with(
    dir: &tempfile::TempDir,
    name: &str,
    config: api::Config,
) -> api::SharedState {
    let store = store::Store::open(&dir.path().join(name)).await.unwrap();
    Arc::new(api::AppState::new(store, config))
}

/// Sends `req`; the status and the body as JSON (`Null` when it is not JSON).
pub async fn raw(s: &api::SharedState, req: Request<Body>) -> (u16, Value) {
    let resp = api::router(s.clone()).oneshot(req).await.unwrap();
    let status = resp.status().as_u16();
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    (
        status,
        serde_json::from_slice(&bytes).unwrap_or(Value::Null),
    )
}

/// A JSON request to `path`.
pub async fn call(s: &api::SharedState, method: &str, path: &str, body: Value) -> (u16, Value) {
    let req = Request::builder()
        .method(method)
        .uri(path)
        .header("content-type", "application/json")
        .body(Body::from(body.to_string()))
        .unwrap();
    raw(s, req).await
}
