//! Results are bound to their lease (issue 16), over HTTP in process: a result whose lease
//! token is not one of the case's attempts gets 409 and changes nothing.
#![allow(clippy::unwrap_used)]

use std::sync::Arc;

use axum::body::Body;
use axum::http::Request;
use http_body_util::BodyExt;
use serde_json::{json, Value};
use tower::ServiceExt;

async fn call(s: &api::SharedState, method: &str, path: &str, body: Value) -> (u16, Value) {
    let req = Request::builder()
        .method(method)
        .uri(path)
        .header("content-type", "application/json")
        .body(Body::from(body.to_string()))
        .unwrap();
    let resp = api::router(s.clone()).oneshot(req).await.unwrap();
    let status = resp.status().as_u16();
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    (
        status,
        serde_json::from_slice(&bytes).unwrap_or(Value::Null),
    )
}

#[tokio::test]
async fn a_result_without_the_cases_lease_is_409_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let store = store::Store::open(&dir.path().join("results.db"))
        .await
        .unwrap();
    let s = Arc::new(api::AppState {
        store,
        config: api::Config::default(),
        metrics: Default::default(),
        launcher_state: Default::default(),
    });
    let job = json!({"preset": "smoke", "grid": {"mu_g": [0.1, 0.2]}});
    let (status, created) = call(&s, "POST", "/v1/jobs", job).await;
    assert_eq!(status, 201, "{created}");
    let (status, a) = call(&s, "POST", "/v1/worker/lease", json!({"worker": "w1"})).await;
    assert_eq!(status, 200, "{a}");
    let (_, b) = call(&s, "POST", "/v1/worker/lease", json!({"worker": "w2"})).await;
    let (case_a, token_b) = (a["case_id"].as_str().unwrap(), b["lease_token"].clone());
    let before = s.store.fingerprint().await.unwrap();
    let forged = json!({
        "outcome": "done",
        "result": {"mass_flow_g_s": 1.0},
        "profile_csv": "r_cm,theta_deg,vr_cm_s\n",
    });
    for (what, token) in [
        ("a guessed token", json!("0123456789abcdef0123456789abcdef")),
        ("another case's lease", token_b),
    ] {
        let mut body = forged.clone();
        body["lease_token"] = token;
        let path = format!("/v1/worker/cases/{case_a}/result");
        let (status, err) = call(&s, "POST", &path, body).await;
        assert_eq!(status, 409, "{what}: {err}");
        assert_eq!(err["field"], "lease_token", "{what}: {err}");
    }
    let mut fail = json!({"outcome": "failed", "error_kind": "io", "permanent": true});
    fail["lease_token"] = json!("guess");
    let (status, _) = call(
        &s,
        "POST",
        &format!("/v1/worker/cases/{case_a}/result"),
        fail,
    )
    .await;
    assert_eq!(status, 409);
    assert_eq!(s.store.fingerprint().await.unwrap(), before);
    assert_eq!(s.store.get_case(case_a).await.unwrap().state, "running");
}
