//! End-to-end tests of the calibration service live in `tests/`; `e2e-worker` is the worker
//! process they start (the same code as `hopper worker`). This library holds what several
//! test suites share: a stand-in worker that posts made-up results, for tests of what is
//! drawn from stored results without the minutes a DEM run costs.

use anyhow::Context;
use serde_json::json;
use wire::{Fit, LeaseResponse, ResultRequest};

/// Leases every queued case of the API at `base` and posts a made-up result for each: the
/// bundled measured field with v_r times `scale(k)` and ṁ = `mass_flow(k)` for the k-th
/// case leased (see `testkit::fake_run`), with the fit the worker would post.
/// Returns the case ids in the order they were leased. Blocking.
pub fn post_fake_results(
    base: &str,
    token: Option<&str>,
    scale: impl Fn(usize) -> f64,
    mass_flow: impl Fn(usize) -> f64,
) -> anyhow::Result<Vec<String>> {
    let client = reqwest::blocking::Client::new();
    let auth = |r: reqwest::blocking::RequestBuilder| match token {
        Some(t) => r.bearer_auth(t),
        None => r,
    };
    let mut ids = Vec::new();
    loop {
        let r = auth(client.post(format!("{base}/v1/worker/lease")))
            .json(&json!({"worker": "fake"}))
            .send()
            .context("lease")?;
        if r.status() == reqwest::StatusCode::NO_CONTENT {
            return Ok(ids);
        }
        let lease: LeaseResponse = r.error_for_status()?.json().context("lease response")?;
        let k = ids.len();
        let (mut result, csv) = testkit::fake_run(scale(k), mass_flow(k));
        let (theta_w, preset) = (lease.spec.theta_w_deg, lease.spec.preset);
        result["spec"] = serde_json::to_value(&lease.spec)?;
        let fit = calib::fit_model(&csv, theta_w, preset).ok().map(|f| Fit {
            a0: f.a0,
            a1: f.a1,
            b0: f.b0,
            b1: f.b1,
        });
        let body = ResultRequest {
            lease_token: lease.lease_token.clone(),
            outcome: "done".into(),
            result: Some(result),
            profile_csv: Some(csv),
            fit,
            fit_error: None,
            error_kind: None,
            error: None,
            permanent: false,
            placement: None,
        };
        auth(client.post(format!("{base}/v1/worker/cases/{}/result", lease.case_id)))
            .json(&body)
            .send()
            .context("result")?
            .error_for_status()?;
        ids.push(lease.case_id);
    }
}
