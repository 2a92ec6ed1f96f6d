//! Concurrency (issue 16, item 12): 16 workers lease against one real API on a SQLite file
//! at once, each posting a result as soon as it has a lease. No case is leased twice, no
//! request gets a 5xx, and no SQLITE_BUSY reaches anyone.
#![allow(clippy::unwrap_used)]

use crate::common;

use std::collections::HashSet;

use common::{post_job, spawn_app};
use serde_json::{json, Value};

const WORKERS: usize = 16;
const CASES: usize = 96;

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn sixteen_workers_lease_at_once_without_double_leases_or_5xx() {
    let dir = tempfile::tempdir().unwrap();
    let server = spawn_app(&dir.path().join("busy.db"), api::Config::default()).await;
    let url = server.url();
    let c = reqwest::Client::new();
    let mu_g: Vec<f64> = (0..CASES).map(|i| 0.1 + 0.001 * i as f64).collect();
    let job = json!({"preset": "smoke", "grid": {"mu_g": mu_g}});
    let id = post_job(&c, &url, &job).await["id"]
        .as_str()
        .unwrap()
        .to_string();
    let mut tasks = Vec::new();
    for w in 0..WORKERS {
        let (c, url) = (c.clone(), url.clone());
        tasks.push(tokio::spawn(async move {
            let mut leased = Vec::new();
            let mut statuses = Vec::new();
            loop {
                let r = c
                    .post(format!("{url}/v1/worker/lease"))
                    .json(&json!({"worker": format!("w{w}"),
                                  "simulator_version": hopper::SIMULATOR_VERSION}))
                    .send()
                    .await
                    .unwrap();
                statuses.push(r.status().as_u16());
                if r.status() == 204 {
                    break;
                }
                if !r.status().is_success() {
                    continue;
                }
                let l: Value = r.json().await.unwrap();
                let case = l["case_id"].as_str().unwrap().to_string();
                let hb = c
                    .post(format!("{url}/v1/worker/cases/{case}/heartbeat"))
                    .json(&json!({"lease_token": l["lease_token"], "progress": 0.5,
                                  "phase": "measuring"}))
                    .send()
                    .await
                    .unwrap();
                statuses.push(hb.status().as_u16());
                let res = c
                    .post(format!("{url}/v1/worker/cases/{case}/result"))
                    .json(
                        &json!({"lease_token": l["lease_token"], "outcome": "failed",
                                  "error_kind": "no_flow", "error": "test", "permanent": true}),
                    )
                    .send()
                    .await
                    .unwrap();
                statuses.push(res.status().as_u16());
                leased.push(case);
            }
            (leased, statuses)
        }));
    }
    let mut leased = Vec::new();
    let mut statuses = Vec::new();
    for t in tasks {
        let (l, s) = t.await.unwrap();
        leased.extend(l);
        statuses.extend(s);
    }
    let unique: HashSet<&String> = leased.iter().collect();
    assert_eq!(unique.len(), leased.len(), "a case was leased twice");
    assert_eq!(leased.len(), CASES);
    let bad: Vec<u16> = statuses
        .iter()
        .copied()
        .filter(|s| !matches!(s, 200 | 204))
        .collect();
    assert!(bad.is_empty(), "statuses other than 200/204: {bad:?}");
    assert_eq!(
        server
            .state
            .metrics
            .server_errors
            .load(std::sync::atomic::Ordering::Relaxed),
        0
    );
    let job = common::get(&c, &format!("{url}/v1/jobs/{id}")).await;
    assert_eq!(job["counts"]["failed"], CASES, "{job}");
    println!(
        "concurrency: {WORKERS} workers, {} requests, {CASES} cases each leased once, 5xx: 0",
        statuses.len()
    );
    server.shutdown().await;
}
