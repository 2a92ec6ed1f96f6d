//! Results are bound to their lease (issue 16), over HTTP in process: a result whose lease
//! token is not one of the case's attempts gets 409 and changes nothing.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{call, state_with};
use serde_json::json;

#[tokio::test]
async fn a_result_without_the_cases_lease_is_409_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let s = state_with(&dir, "results.db", api::Config::default()).await;
    let job = json!({"preset": "smoke", "grid": {"mu_g": [0.1, 0.2]}});
    let (status, created) = call(&s, "POST", "/v1/jobs", job).await;
    assert_eq!(status, 201, "{created}");
    let (status, a) = call(&s, "POST", "/v1/worker/lease", json!({"worker": "w1"})).await;
    assert_eq!(status, 200, "{a}");
    let (_, b) = call(&s, "POST", "/v1/worker/lease", json!({"worker": "w2"})).await;
    let (case_a, token_b) = (a["case_id"].as_str().unwrap(), b["lease_token"].clone());
    let before = s.sched.store.fingerprint().await.unwrap();
    let forged = json!({
        "outcome": "done",
        "result": {"mass_flow_g_s": 1.0, "simulator_version": hopper::SIMULATOR_VERSION},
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
    assert_eq!(s.sched.store.fingerprint().await.unwrap(), before);
    assert_eq!(
        s.sched.store.get_case(case_a).await.unwrap().state,
        wire::CaseState::Running
    );
}
