//! The bad-input table, in process over `Router::oneshot` on a real SQLite file: every kind
//! of bad request to the user and worker routes is a 4xx with a JSON body naming the field
//! and the reason, and none of them changes what was stored.
#![allow(clippy::unwrap_used)]

use crate::common;

use axum::body::Body;
use axum::http::Request;
use common::{raw, state_with};
use serde_json::{json, Value};

/// What the table says of one request: what it is, method, path, body, token, status.
type Row = (
    &'static str,
    &'static str,
    &'static str,
    Value,
    Option<&'static str>,
    u16,
);

const USER: &str = "user-secret";
const WORKER: &str = "worker-secret";

/// `method path` with `body` (sent as JSON) and an optional bearer token.
fn request(method: &str, path: &str, body: String, token: Option<&str>) -> Request<Body> {
    let mut r = Request::builder()
        .method(method)
        .uri(path)
        .header("content-type", "application/json");
    if let Some(t) = token {
        r = r.header("authorization", format!("Bearer {t}"));
    }
    r.body(Body::from(body)).unwrap()
}

#[tokio::test]
async fn bad_input_is_4xx_naming_the_field_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = api::Config {
        max_cases: 10,
        body_limit: 64 << 10,
        user_token: Some(USER.into()),
        worker_token: Some(WORKER.into()),
        ..Default::default()
    };
    let s = state_with(&dir, "bad.db", cfg).await;
    let job = json!({"preset": "smoke",
                     "grid": {"mu_g": [0.1], "mu_p": [0.4], "mu_w": [0.4]},
                     "measured": {"dataset": "gs15-d25-smooth", "mass_flow_g_s": 229}});
    let (st, created) = raw(&s, request("POST", "/v1/jobs", job.to_string(), Some(USER))).await;
    assert_eq!(st, 201, "{created}");
    let before = s.sched.store.fingerprint().await.unwrap();

    let big_csv = format!("r_cm,theta_deg,vr_cm_s\n{}", "4.15,1,50\n".repeat(10_000));
    let jobs: Vec<(&str, String, Option<&str>, u16, &str)> = vec![
        ("malformed JSON", "{\"preset\": ".into(), Some(USER), 400, "body"),
        ("not an object", "[1, 2]".into(), Some(USER), 422, "body"),
        ("unknown field", json!({"colour": "red"}).to_string(), Some(USER), 422, "colour"),
        ("unknown nested field", json!({"measured": {"dataset": "gs15-d25-smooth", "extra": 1}}).to_string(), Some(USER), 422, "measured.extra"),
        ("wrong type", json!({"seed": "one"}).to_string(), Some(USER), 422, "seed"),
        ("out of range grid value", json!({"preset": "smoke", "grid": {"mu_g": [-0.1]}}).to_string(), Some(USER), 422, "grid.mu_g"),
        ("unknown grid axis", json!({"preset": "smoke", "grid": {"mu_x": [0.1]}}).to_string(), Some(USER), 422, "grid.mu_x"),
        ("out of range override", json!({"preset": "smoke", "overrides": {"e": 1.5}}).to_string(), Some(USER), 422, "overrides.e"),
        ("unknown preset", json!({"preset": "giant"}).to_string(), Some(USER), 422, "preset"),
        ("bad tolerance", json!({"ranking": {"mass_flow_tolerance": -1}}).to_string(), Some(USER), 422, "ranking.mass_flow_tolerance"),
        ("CSV error", json!({"preset": "smoke", "grid": {"mu_g": [0.1]}, "measured": {"profile_csv": "r_cm,theta_deg,vr_cm_s\n4.15,1,abc\n", "mass_flow_g_s": 222.2}}).to_string(), Some(USER), 422, "measured.profile_csv"),
        ("grid too large", json!({"preset": "smoke", "grid": {"mu_g": [0.1, 0.2, 0.3, 0.4], "mu_p": [0.4, 0.5, 0.6]}}).to_string(), Some(USER), 422, "grid"),
        ("refine budget too large", json!({"preset": "smoke", "grid": {"mu_g": [0.1, 0.2]}, "refine": {"budget": 1000}}).to_string(), Some(USER), 422, "refine.budget"),
        ("refine batch zero", json!({"preset": "smoke", "grid": {"mu_g": [0.1, 0.2]}, "refine": {"budget": 2, "batch": 0}}).to_string(), Some(USER), 422, "refine.batch"),
        ("refine unknown option", json!({"preset": "smoke", "grid": {"mu_g": [0.1, 0.2]}, "refine": {"budget": 2, "tries": 3}}).to_string(), Some(USER), 422, "refine.tries"),
        ("refine without a continuous axis", json!({"preset": "smoke", "grid": {"seed": [1, 2, 3]}, "refine": {"budget": 2}}).to_string(), Some(USER), 422, "refine"),
        ("oversized body", json!({"measured": {"profile_csv": big_csv, "mass_flow_g_s": 1}}).to_string(), Some(USER), 413, "body"),
        ("no token", json!({}).to_string(), None, 401, "authorization"),
        ("worker token creates a job", json!({}).to_string(), Some(WORKER), 403, "authorization"),
        ("wrong token", json!({}).to_string(), Some("guess"), 403, "authorization"),
    ];
    let others: Vec<Row> = vec![
        (
            "result for an unknown case",
            "POST",
            "/v1/worker/cases/nope/result",
            json!({"lease_token": "x", "outcome": "failed"}),
            Some(WORKER),
            404,
        ),
        (
            "unknown outcome",
            "POST",
            "/v1/worker/cases/nope/result",
            json!({"lease_token": "x", "outcome": "maybe"}),
            Some(WORKER),
            422,
        ),
        (
            "lease without a token",
            "POST",
            "/v1/worker/lease",
            json!({"worker": "w"}),
            None,
            401,
        ),
        (
            "lease with a misspelt field",
            "POST",
            "/v1/worker/lease",
            json!({"wrker": "w"}),
            Some(WORKER),
            422,
        ),
        (
            "unknown job",
            "GET",
            "/v1/jobs/nope",
            Value::Null,
            Some(USER),
            404,
        ),
        (
            "delete an unknown job",
            "DELETE",
            "/v1/jobs/nope",
            Value::Null,
            Some(USER),
            404,
        ),
    ];
    for (what, body, token, status, field) in jobs {
        let (st, v) = raw(&s, request("POST", "/v1/jobs", body, token)).await;
        assert_eq!(st, status, "{what}: {v}");
        assert_eq!(v["field"], field, "{what}: {v}");
        assert!(
            v["reason"].as_str().is_some_and(|r| !r.is_empty()),
            "{what}: {v}"
        );
    }
    for (what, method, path, body, token, status) in others {
        let body = if body.is_null() {
            String::new()
        } else {
            body.to_string()
        };
        let (st, v) = raw(&s, request(method, path, body, token)).await;
        assert_eq!(st, status, "{what}: {v}");
        assert!(
            v["reason"].as_str().is_some_and(|r| !r.is_empty()),
            "{what}: {v}"
        );
    }
    assert_eq!(
        s.sched.store.fingerprint().await.unwrap(),
        before,
        "a bad request changed the database"
    );
}
