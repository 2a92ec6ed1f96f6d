//! End-to-end tests of the calibration service: a real API server on a random port, a real
//! SQLite file, real worker processes (`e2e-worker`, the same code as `hopper worker`).
//!
//! The DEM tests take a lock so that they run one at a time on a small machine.
#![allow(clippy::unwrap_used)]
// The DEM lock is held on purpose across awaits: it serialises the DEM tests.
#![allow(clippy::await_holding_lock)]

use std::path::Path;
use std::time::Duration;

use serde_json::{json, Value};

use crate::common;

use common::{
    dem_lock, done, get, post_job, smoke_job, spawn_app, spawn_worker, start_with_job, wait_job,
    Reaper, Started,
};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn smoke_job_runs_to_done_and_is_reused() {
    let _g = dem_lock();
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("hopper.db");
    let server = spawn_app(&db, api::Config::default()).await;
    let base = server.url();
    let _w = Reaper(vec![spawn_worker(&base)]);
    let c = reqwest::Client::new();

    let sub = post_job(&c, &base, &smoke_job(&[0.10, 0.20])).await;
    let id = sub["id"].as_str().unwrap().to_string();
    assert_eq!(sub["cases"], 2);
    let job = wait_job(&c, &base, &id, 400, done).await;
    assert_eq!(job["counts"]["done"], 2);
    assert_eq!(job["progress"], 1.0);

    let cases = get(&c, &format!("{base}/v1/jobs/{id}/cases")).await;
    let cases = cases["cases"].as_array().unwrap().clone();
    assert_eq!(cases.len(), 2);
    for k in &cases {
        assert_eq!(k["state"], "done");
        assert_eq!(k["completions"], 1);
        assert!(k["mass_flow_g_s"].as_f64().unwrap() > 0.0);
        assert!(k["objectives"]["mass_flow_rel_err"].is_number());
    }
    let ranking = get(&c, &format!("{base}/v1/jobs/{id}/ranking")).await;
    assert_eq!(ranking["complete"], true);
    let entries = ranking["entries"].as_array().unwrap();
    assert_eq!(entries.len(), 2);
    assert_eq!(entries[0]["rank"], 1);
    for e in entries {
        for k in [
            "mu_g",
            "mu_p",
            "mu_w",
            "mass_flow_g_s",
            "a0",
            "a1",
            "b0",
            "b1",
            "vr_rmse_cm_s",
            "chi2_per_dof",
        ] {
            assert!(e.get(k).is_some(), "{k} missing in {e}");
        }
        assert!(e["mass_flow_g_s"].is_number());
    }
    // The ranking says which r range it compared: the smoke preset's resolved range.
    let range = ranking["r_range_cm"].as_array().unwrap();
    assert_eq!(range.len(), 2);
    assert!(range[0].as_f64().unwrap() < range[1].as_f64().unwrap());

    let case_id = cases[0]["case_id"].as_str().unwrap();
    let prof = c
        .get(format!("{base}/v1/cases/{case_id}/profile"))
        .send()
        .await
        .unwrap();
    assert_eq!(prof.status(), 200);
    assert!(prof
        .text()
        .await
        .unwrap()
        .starts_with("r_cm,theta_deg,vr_cm_s"));

    // The same job again: every case is reused, the job is done at once.
    let again = post_job(&c, &base, &smoke_job(&[0.10, 0.20])).await;
    assert_eq!(again["reused"], 2);
    assert_eq!(again["state"], "done");
    let id2 = again["id"].as_str().unwrap();
    let r2 = get(&c, &format!("{base}/v1/jobs/{id2}/ranking")).await;
    assert_eq!(r2["entries"].as_array().unwrap().len(), 2);
    let metrics = c
        .get(format!("{base}/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        metrics.contains("hopper_cases{state=\"done\"} 2"),
        "{metrics}"
    );
    assert!(
        metrics.contains("hopper_results_accepted_total 2"),
        "{metrics}"
    );
    let jobs = get(&c, &format!("{base}/v1/jobs")).await;
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 2);
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_worker_case_is_leased_again() {
    let _g = dem_lock();
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("hopper.db");
    let server = spawn_app(
        &db,
        api::Config {
            lease_secs: 2.0,
            ..Default::default()
        },
    )
    .await;
    let base = server.url();
    let c = reqwest::Client::new();
    let sub = post_job(&c, &base, &smoke_job(&[0.11, 0.12])).await;
    let id = sub["id"].as_str().unwrap().to_string();
    let mut first = spawn_worker(&base);
    // Wait until the first case runs and has reported progress, then kill its worker.
    wait_job(&c, &base, &id, 120, |v| {
        v["counts"]["running"] == 1 && v["progress"].as_f64().unwrap_or(0.0) > 0.0
    })
    .await;
    first.kill().unwrap();
    first.wait().unwrap();
    let before = get(&c, &format!("{base}/v1/jobs/{id}/cases")).await;
    let killed: Vec<String> = before["cases"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|k| k["state"] == "running")
        .map(|k| k["case_id"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(killed.len(), 1, "one case was running: {before}");
    let _w = Reaper(vec![spawn_worker(&base)]);
    let job = wait_job(&c, &base, &id, 400, done).await;
    assert_eq!(job["counts"]["done"], 2);
    let cases = get(&c, &format!("{base}/v1/jobs/{id}/cases")).await;
    let cases = cases["cases"].as_array().unwrap();
    let again = cases
        .iter()
        .find(|k| k["case_id"] == killed[0].as_str())
        .unwrap();
    assert_eq!(
        again["attempts"], 2,
        "the killed case was leased again: {again}"
    );
    for k in cases {
        assert_eq!(k["completions"], 1, "each case done exactly once");
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_restart_mid_job_completes() {
    let _g = dem_lock();
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("hopper.db");
    let server = spawn_app(&db, api::Config::default()).await;
    let addr = server.addr;
    let base = server.url();
    let c = reqwest::Client::new();
    let sub = post_job(&c, &base, &smoke_job(&[0.13, 0.14])).await;
    let id = sub["id"].as_str().unwrap().to_string();
    let _w = Reaper(vec![spawn_worker(&base)]);
    wait_job(&c, &base, &id, 120, |v| v["counts"]["running"] == 1).await;
    server.shutdown().await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    let server = common::spawn_app_with(&db, &addr.to_string(), api::Config::default(), None).await;
    let job = wait_job(&c, &base, &id, 400, done).await;
    assert_eq!(job["counts"]["done"], 2);
    let ranking = get(&c, &format!("{base}/v1/jobs/{id}/ranking")).await;
    assert_eq!(ranking["complete"], true);
    server.shutdown().await;
}

/// `openapi.yaml`'s operations, read by indentation (two spaces: a path, four: a method),
/// each with the access its `security` declares: `security: []` is open, the document's
/// default is the user token, a `worker` requirement marks a worker route.
fn openapi_routes() -> Vec<(String, String, String)> {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../openapi.yaml"))
            .expect("openapi.yaml");
    let mut out: Vec<(String, String, String)> = Vec::new();
    let mut in_paths = false;
    let mut path = None;
    for line in text.lines() {
        if !line.starts_with(' ') && !line.trim().is_empty() {
            in_paths = line.trim_end() == "paths:";
            continue;
        }
        if !in_paths {
            continue;
        }
        if let Some(p) = line.strip_prefix("  ").filter(|l| l.starts_with('/')) {
            path = Some(p.trim_end().trim_end_matches(':').to_string());
        } else if let Some(m) = line.strip_prefix("    ").filter(|l| !l.starts_with(' ')) {
            let m = m.trim_end().trim_end_matches(':');
            if ["get", "post", "put", "delete", "patch"].contains(&m) {
                let p = path.clone().expect("a method under a path");
                out.push((m.to_string(), p, "user".to_string()));
            }
        } else if let Some(op) = out.last_mut() {
            match line.trim() {
                "security: []" => op.2 = "open".to_string(),
                "- worker: []" => op.2 = "worker".to_string(),
                _ => {}
            }
        }
    }
    out.sort();
    out
}

/// The router's routes, with their access named as `openapi_routes` names it.
fn router_routes() -> Vec<(String, String, String)> {
    let mut routes: Vec<(String, String, String)> = api::routes()
        .into_iter()
        .map(|(m, p, access)| {
            let access = match access {
                api::Access::Open => "open",
                api::Access::User => "user",
                api::Access::WorkerResult | api::Access::WorkerSmall => "worker",
            };
            (m.to_string(), p.to_string(), access.to_string())
        })
        .collect();
    routes.sort();
    routes
}

#[test]
fn a_route_missing_from_either_side_is_named() {
    let spec = openapi_routes();
    let routes = router_routes();
    let only_router: Vec<_> = routes.iter().filter(|r| !spec.contains(r)).collect();
    let only_spec: Vec<_> = spec.iter().filter(|r| !routes.contains(r)).collect();
    assert!(
        only_router.is_empty() && only_spec.is_empty(),
        "routes (method, path, access) only in the router: {only_router:?}; only in \
         openapi.yaml: {only_spec:?}"
    );
    assert_eq!(spec.len(), routes.len(), "a route is listed twice");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn router_and_openapi_agree() {
    let routes = router_routes();
    assert_eq!(
        openapi_routes(),
        routes,
        "openapi.yaml and the router differ"
    );
    // Every listed route is served by the router (no fallback), and an unlisted one is not.
    let dir = tempfile::tempdir().unwrap();
    let server = spawn_app(&dir.path().join("hopper.db"), api::Config::default()).await;
    let base = server.url();
    let c = reqwest::Client::new();
    for (m, p, _) in &routes {
        let url = format!("{base}{}", p.replace("{id}", "x"));
        let method = reqwest::Method::from_bytes(m.to_uppercase().as_bytes()).unwrap();
        let r = c
            .request(method, &url)
            .header("content-type", "application/json")
            .body("{}")
            .send()
            .await
            .unwrap();
        let status = r.status();
        let text = r.text().await.unwrap_or_default();
        assert!(
            !text.contains("\"no_route\"") && !text.contains("\"method_not_allowed\""),
            "{m} {p}: {status} {text}"
        );
    }
    let r = c.get(format!("{base}/v1/nothing")).send().await.unwrap();
    assert_eq!(r.status(), 404);
    assert!(r.text().await.unwrap().contains("no_route"));
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_and_delete_over_http() {
    let Started {
        dir: _dir,
        server,
        base,
        c,
        sub,
        id,
    } = start_with_job(
        api::Config::default(),
        |_| None,
        reqwest::Client::new(),
        &[0.15],
    )
    .await;
    assert_eq!(sub["state"], "queued");
    let r = c
        .post(format!("{base}/v1/jobs/{id}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["state"], "cancelled");
    assert_eq!(v["counts"]["cancelled"], 1);
    // Nothing live is queued: a worker gets no lease.
    let r = c
        .post(format!("{base}/v1/worker/lease"))
        .json(&json!({"worker": "t"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let r = c
        .delete(format!("{base}/v1/jobs/{id}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let r = c.get(format!("{base}/v1/jobs/{id}")).send().await.unwrap();
    assert_eq!(r.status(), 404);
    server.shutdown().await;
}

/// The figure enums of `openapi.yaml` are the registry the API dispatches on and the
/// dashboard lists (`report::JOB_FIGURES`, `report::CASE_FIGURES`), in order.
#[test]
fn openapi_figure_enums_are_the_registry() {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../openapi.yaml"))
            .expect("openapi.yaml");
    let enum_after = |path: &str| -> Vec<String> {
        let from = text
            .find(&format!("  {path}:"))
            .expect("the path is in the spec");
        let line = text[from..]
            .lines()
            .find(|l| l.contains("enum: ["))
            .expect("an enum for the figure");
        let list = line.split("enum: [").nth(1).expect("enum list");
        list.split(']')
            .next()
            .unwrap_or("")
            .split(',')
            .map(|k| k.trim().to_string())
            .collect()
    };
    let svg = |figures: &[report::FigureInfo]| -> Vec<String> {
        figures.iter().map(|f| format!("{}.svg", f.key)).collect()
    };
    assert_eq!(
        enum_after("/v1/jobs/{id}/figures/{figure}"),
        svg(&report::JOB_FIGURES)
    );
    assert_eq!(
        enum_after("/v1/cases/{id}/figures/{figure}"),
        svg(&report::CASE_FIGURES)
    );
}
