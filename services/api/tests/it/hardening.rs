//! Issue 16, in process over `Router::oneshot` and on a real SQLite file: bounds on what a
//! worker may store, the lease release, the simulator-version check, a ranking that is only
//! stored once complete, and housekeeping that one bad job cannot stop.
#![allow(clippy::unwrap_used)]

use crate::common;

use axum::body::Body;
use axum::http::Request;
use common::{call, raw, state_with};
use serde_json::{json, Value};

async fn state(dir: &tempfile::TempDir) -> api::SharedState {
    state_with(dir, "h.db", api::Config::default()).await
}

async fn job_and_lease(s: &api::SharedState, grid: Value) -> (String, String, String) {
    let (st, created) = call(
        s,
        "POST",
        "/v1/jobs",
        json!({"preset": "smoke", "grid": grid}),
    )
    .await;
    assert_eq!(st, 201, "{created}");
    let (st, l) = call(s, "POST", "/v1/worker/lease", json!({"worker": "w1"})).await;
    assert_eq!(st, 200, "{l}");
    (
        created["id"].as_str().unwrap().to_string(),
        l["case_id"].as_str().unwrap().to_string(),
        l["lease_token"].as_str().unwrap().to_string(),
    )
}

#[tokio::test]
async fn worker_requests_past_their_bounds_are_422_naming_the_field_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let s = state(&dir).await;
    let (_, case, token) = job_and_lease(&s, json!({"mu_g": [0.1, 0.2]})).await;
    let before = s.sched.store.fingerprint().await.unwrap();
    let hb = format!("/v1/worker/cases/{case}/heartbeat");
    let res = format!("/v1/worker/cases/{case}/result");
    let long = "x".repeat(api::bounds::MAX_NAME + 1);
    let table: Vec<(&str, &str, Value, u16, &str)> = vec![
        (
            "progress above 1",
            &hb,
            json!({"lease_token": token, "progress": 2.0}),
            422,
            "progress",
        ),
        (
            "negative progress",
            &hb,
            json!({"lease_token": token, "progress": -0.1}),
            422,
            "progress",
        ),
        (
            "unknown phase",
            &hb,
            json!({"lease_token": token, "phase": "<b>x</b>"}),
            422,
            "phase",
        ),
        (
            "long host",
            &hb,
            json!({"lease_token": token, "placement": {"host": long}}),
            422,
            "placement.host",
        ),
        (
            "empty token",
            &hb,
            json!({"lease_token": ""}),
            422,
            "lease_token",
        ),
        (
            "long worker name",
            "/v1/worker/lease",
            json!({"worker": long}),
            422,
            "worker",
        ),
        (
            "empty worker name",
            "/v1/worker/lease",
            json!({"worker": ""}),
            422,
            "worker",
        ),
        (
            "control characters",
            "/v1/worker/lease",
            json!({"worker": "a\u{1b}[31m"}),
            422,
            "worker",
        ),
        (
            "negative array index",
            "/v1/worker/lease",
            json!({"worker": "w", "placement": {"slurm_array_task_id": -1}}),
            422,
            "placement.slurm_array_task_id",
        ),
        (
            "a lease body of 20 KiB",
            "/v1/worker/lease",
            json!({"worker": "w", "job_id": "j".repeat(20 << 10)}),
            413,
            "body",
        ),
        (
            "an error kind that is not a key",
            &res,
            json!({"lease_token": token, "outcome": "failed", "error_kind": "<script>"}),
            422,
            "error_kind",
        ),
        (
            "a result of another simulator",
            &res,
            json!({"lease_token": token, "outcome": "done", "profile_csv": "",
                   "result": {"mass_flow_g_s": 1.0, "simulator_version": "0.0.0+old"}}),
            409,
            "simulator_version",
        ),
        (
            "a result that names no simulator",
            &res,
            json!({"lease_token": token, "outcome": "done", "profile_csv": "",
                   "result": {"mass_flow_g_s": 1.0}}),
            422,
            "result.simulator_version",
        ),
        (
            "a worker of another simulator",
            "/v1/worker/lease",
            json!({"worker": "w", "simulator_version": "0.0.0+old"}),
            409,
            "simulator_version",
        ),
    ];
    for (what, path, body, want, field) in table {
        let (status, err) = call(&s, "POST", path, body).await;
        assert_eq!(status, want, "{what}: {err}");
        assert_eq!(err["field"], field, "{what}: {err}");
    }
    assert_eq!(s.sched.store.fingerprint().await.unwrap(), before);
    // In bounds: renewed, and the phase is stored as sent.
    let (status, ok) = call(
        &s,
        "POST",
        &hb,
        json!({"lease_token": token, "progress": 0.5, "phase": "warmup"}),
    )
    .await;
    assert_eq!((status, ok["status"].as_str()), (200, Some("renewed")));
    // A long failure message is kept, cut to the bound.
    let (status, _) = call(
        &s,
        "POST",
        &res,
        json!({"lease_token": token, "outcome": "failed", "error_kind": "io",
               "error": "e".repeat(100_000), "permanent": true}),
    )
    .await;
    assert_eq!(status, 200);
    let c = s.sched.store.get_case(&case).await.unwrap();
    let e = c.error.unwrap();
    assert!(e.len() < api::bounds::MAX_ERROR + 64, "{}", e.len());
    assert!(e.ends_with("bytes cut)"), "{}", &e[e.len() - 30..]);
}

#[tokio::test]
async fn a_released_lease_is_queued_at_once_and_spends_no_attempt() {
    let dir = tempfile::tempdir().unwrap();
    let s = state(&dir).await;
    let (_, case, token) = job_and_lease(&s, json!({"mu_g": [0.1]})).await;
    let path = format!("/v1/worker/cases/{case}/release");
    let (status, r) = call(&s, "POST", &path, json!({"lease_token": "someone-else"})).await;
    assert_eq!(
        (status, r["status"].as_str()),
        (200, Some("not_held")),
        "{r}"
    );
    assert_eq!(
        s.sched.store.get_case(&case).await.unwrap().state,
        wire::CaseState::Running
    );
    let (status, r) = call(&s, "POST", &path, json!({"lease_token": token})).await;
    assert_eq!(
        (status, r["status"].as_str()),
        (200, Some("released")),
        "{r}"
    );
    assert_eq!(
        s.sched.store.get_case(&case).await.unwrap().state,
        wire::CaseState::Queued
    );
    let (_, again) = call(&s, "POST", "/v1/worker/lease", json!({"worker": "w2"})).await;
    assert_eq!(again["case_id"], case.as_str());
    let (status, _) = call(
        &s,
        "POST",
        "/v1/worker/cases/nope/release",
        json!({"lease_token": "t"}),
    )
    .await;
    assert_eq!(status, 404);
}

/// Both cases of a job finish with no objectives computed yet (two results that arrived
/// together, each refresh still running): the ranking drawn now is partial, and only the
/// refresh that sees every objective stores one.
#[tokio::test]
async fn the_ranking_is_complete_only_once_every_done_case_has_objectives() {
    let dir = tempfile::tempdir().unwrap();
    let s = state(&dir).await;
    let (job, case_a, token_a) = job_and_lease(&s, json!({"mu_g": [0.1, 0.2]})).await;
    let b = s.sched.store.lease("w2", 60.0).await.unwrap().unwrap();
    for (case, token) in [(case_a, token_a), (b.case_id, b.lease_token)] {
        let done = store::Outcome::Done(store::DoneResult {
            result_json: "{}".into(),
            profile_csv: String::new(),
            mass_flow_g_s: 200.0,
            ..Default::default()
        });
        assert_eq!(
            s.sched.store.complete(&case, &token, &done).await.unwrap(),
            store::CompleteOutcome::Accepted
        );
    }
    let partial = scheduler::ranking_of(&s.sched, &job).await.unwrap();
    assert!(
        !partial.complete,
        "every case is done but none has objectives"
    );
    let stored_ranking = || async { s.sched.store.get_job(&job).await.unwrap().ranking_json };
    assert!(stored_ranking().await.is_none());
    scheduler::jobs::refresh_job(&s.sched, &job).await.unwrap();
    let stored = stored_ranking().await.unwrap();
    let ranking: Value = serde_json::from_str(&stored).unwrap();
    assert_eq!(ranking["complete"], true);
    assert!(
        scheduler::ranking_of(&s.sched, &job)
            .await
            .unwrap()
            .complete
    );
}

/// A job whose measured CSV cannot be read (stored before a validation existed, say) fails its
/// refresh; housekeeping records that on the job and still finishes the next one. A grid over
/// θw reads the measured field against the base hopper, as the submission validated it.
#[tokio::test]
async fn one_bad_job_does_not_stop_housekeeping_and_a_theta_w_grid_is_ranked() {
    let dir = tempfile::tempdir().unwrap();
    let s = state(&dir).await;
    let bad = store::NewJob {
        id: "bad".into(),
        spec_json: json!({"preset": "smoke", "seed": 1}).to_string(),
        measured_csv: "not,a,profile\n1,2,3\n".into(),
        measured_mass_flow_g_s: 229.0,
        max_attempts: 1,
        cases: vec![store::NewJobCase {
            case_id: "bad-case".into(),
            spec_json: "{}".into(),
            params_json: "{}".into(),
        }],
    };
    s.sched.store.create_job(&bad).await.unwrap();
    let l = s.sched.store.lease("w", 60.0).await.unwrap().unwrap();
    let done = || {
        store::Outcome::Done(store::DoneResult {
            result_json: "{}".into(),
            profile_csv: String::new(),
            mass_flow_g_s: 200.0,
            ..Default::default()
        })
    };
    s.sched
        .store
        .complete(&l.case_id, &l.lease_token, &done())
        .await
        .unwrap();
    // The good job varies θw: its first case has θw = 15°, narrower than the measured field.
    let (st, created) = call(
        &s,
        "POST",
        "/v1/jobs",
        json!({"preset": "smoke", "grid": {"theta_w_deg": [15.0, 20.0]}}),
    )
    .await;
    assert_eq!(st, 201, "{created}");
    let good = created["id"].as_str().unwrap().to_string();
    while let Some(l) = s.sched.store.lease("w", 60.0).await.unwrap() {
        s.sched
            .store
            .complete(&l.case_id, &l.lease_token, &done())
            .await
            .unwrap();
    }
    scheduler::housekeeping::tick(&s.sched).await;
    let good_row = s.sched.store.get_job(&good).await.unwrap();
    assert!(good_row.ranking_json.is_some(), "{:?}", good_row.error);
    assert_eq!(good_row.error, None);
    let bad_row = s.sched.store.get_job("bad").await.unwrap();
    assert!(bad_row.ranking_json.is_none());
    let err = bad_row.error.expect("the bad job's error is recorded");
    assert!(err.contains("column") || err.contains("r_cm"), "{err}");
    let (_, view) = call(&s, "GET", "/v1/jobs/bad", Value::Null).await;
    assert_eq!(view["error"].as_str(), Some(err.as_str()));
}

/// No cross-site form can reach a state-changing route, a loopback server answers only to
/// loopback names, and every refusal names its header and stores nothing.
#[tokio::test]
async fn posts_are_json_only_same_origin_and_loopback_servers_check_host() {
    let dir = tempfile::tempdir().unwrap();
    let config = api::Config {
        loopback_hosts_only: true,
        ..api::Config::default()
    };
    let s = state_with(&dir, "g.db", config).await;
    let job = json!({"preset": "smoke", "grid": {"mu_g": [0.1]}}).to_string();
    let post = |ct: Option<&str>, headers: &[(&str, &str)], body: &str| {
        let mut b = Request::builder().method("POST").uri("/v1/jobs");
        if !headers.iter().any(|(k, _)| *k == "host") {
            b = b.header("host", "127.0.0.1:8080");
        }
        if let Some(ct) = ct {
            b = b.header("content-type", ct);
        }
        for (k, v) in headers {
            b = b.header(*k, *v);
        }
        b.header("content-length", body.len().to_string())
            .body(Body::from(body.to_string()))
            .unwrap()
    };
    let table: Vec<(&str, Request<Body>, u16, &str)> = vec![
        (
            "text/plain (a cross-site form)",
            post(Some("text/plain"), &[], &job),
            415,
            "content-type",
        ),
        (
            "urlencoded form",
            post(Some("application/x-www-form-urlencoded"), &[], &job),
            415,
            "content-type",
        ),
        (
            "multipart form",
            post(Some("multipart/form-data; boundary=x"), &[], &job),
            415,
            "content-type",
        ),
        (
            "no content type",
            post(None, &[], &job),
            415,
            "content-type",
        ),
        (
            "another site's Origin",
            post(
                Some("application/json"),
                &[("origin", "https://evil.example")],
                &job,
            ),
            403,
            "origin",
        ),
        (
            "Sec-Fetch-Site cross-site",
            post(
                Some("application/json"),
                &[("sec-fetch-site", "cross-site")],
                &job,
            ),
            403,
            "sec-fetch-site",
        ),
        (
            "a rebound host name",
            post(
                Some("application/json"),
                &[("host", "evil.example:8080")],
                &job,
            ),
            421,
            "host",
        ),
    ];
    for (what, req, want, field) in table {
        let (status, err) = raw(&s, req).await;
        assert_eq!(status, want, "{what}: {err}");
        assert_eq!(err["field"], field, "{what}: {err}");
    }
    // An empty text/plain POST (a form with no fields) cannot cancel anything either.
    let cancel = Request::builder()
        .method("POST")
        .uri("/v1/jobs/x/cancel")
        .header("content-type", "text/plain")
        .body(Body::empty())
        .unwrap();
    assert_eq!(raw(&s, cancel).await.0, 415);
    assert_eq!(s.sched.store.job_total().await.unwrap(), 0);
    // The same request as JSON from the same origin is taken, charset and all.
    let ok = post(
        Some("application/json; charset=utf-8"),
        &[("origin", "http://127.0.0.1:8080")],
        &job,
    );
    let (status, created) = raw(&s, ok).await;
    assert_eq!(status, 201, "{created}");
    // A GET from a rebound name is refused too (it could read results).
    let get = Request::builder()
        .uri("/v1/jobs")
        .header("host", "evil.example")
        .body(Body::empty())
        .unwrap();
    assert_eq!(raw(&s, get).await.0, 421);
}

/// A database that cannot be written (here a read-only one: SQLite's SQLITE_READONLY, as a
/// full disk gives SQLITE_FULL) is a clean 503 that names the cause, on `/healthz` and on
/// every write, and nothing stored before changes.
#[tokio::test]
async fn an_unwritable_database_is_503_on_healthz_and_writes_and_loses_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ro.db");
    let rw = state_with(&dir, "ro.db", api::Config::default()).await;
    let (st, _) = call(
        &rw,
        "POST",
        "/v1/jobs",
        json!({"preset": "smoke", "grid": {"mu_g": [0.1]}}),
    )
    .await;
    assert_eq!(st, 201);
    assert_eq!(call(&rw, "GET", "/healthz", Value::Null).await.0, 200);
    let before = rw.sched.store.fingerprint().await.unwrap();
    rw.sched.store.close().await;
    let ro = std::sync::Arc::new(api::AppState::new(
        store::Store::open_read_only(&path).await.unwrap(),
        api::Config::default(),
    ));
    let (st, health) = call(&ro, "GET", "/healthz", Value::Null).await;
    assert_eq!(
        (st, health["error"].as_str()),
        (503, Some("storage_unavailable")),
        "{health}"
    );
    let (st, err) = call(
        &ro,
        "POST",
        "/v1/jobs",
        json!({"preset": "smoke", "grid": {"mu_g": [0.2]}}),
    )
    .await;
    assert_eq!(
        (st, err["error"].as_str()),
        (503, Some("storage_unavailable")),
        "{err}"
    );
    let (st, err) = call(&ro, "POST", "/v1/worker/lease", json!({"worker": "w"})).await;
    assert_eq!(st, 503, "{err}");
    // Reads still work, and nothing changed.
    assert_eq!(call(&ro, "GET", "/v1/jobs", Value::Null).await.0, 200);
    assert_eq!(ro.sched.store.fingerprint().await.unwrap(), before);
}

/// The queue over all jobs is capped: a job that would take it past the cap is 429 and stores
/// nothing; a job of cases already stored adds none and is taken.
#[tokio::test]
async fn a_job_past_the_open_case_cap_is_429_and_stores_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let config = api::Config {
        max_open_cases: 3,
        ..api::Config::default()
    };
    let s = state_with(&dir, "cap.db", config).await;
    let job = |g: Value| json!({"preset": "smoke", "grid": {"mu_g": g}});
    assert_eq!(
        call(&s, "POST", "/v1/jobs", job(json!([0.1, 0.2]))).await.0,
        201
    );
    let before = s.sched.store.fingerprint().await.unwrap();
    let (st, err) = call(&s, "POST", "/v1/jobs", job(json!([0.3, 0.4]))).await;
    assert_eq!(
        (st, err["error"].as_str()),
        (429, Some("queue_full")),
        "{err}"
    );
    assert_eq!(err["field"], "grid");
    assert_eq!(s.sched.store.fingerprint().await.unwrap(), before);
    assert_eq!(call(&s, "POST", "/v1/jobs", job(json!([0.3]))).await.0, 201);
    assert_eq!(
        call(&s, "POST", "/v1/jobs", job(json!([0.1, 0.2]))).await.0,
        201
    );
}
