//! Chaos (issue 16, item 11): a job of 8 smoke cases with 4 worker processes; during it, 20
//! `kill -9` of random workers at random times, one `kill -9` of the API followed by a
//! restart after more than a lease, one duplicate and one forged result. At the end every
//! case is done, each result was stored once, every lost attempt belongs to a killed worker
//! and no killed worker's attempt is left running, the ranking is complete and the API
//! answered no request with a 5xx.
#![allow(clippy::unwrap_used)]
// One DEM test at a time (`dem_lock`), held across the whole async test by design.
#![allow(clippy::await_holding_lock)]

use crate::common;

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{dem_lock, get, post_job, post_json, smoke_job, spawn_worker_with, wait_job, Reaper};
use rand::{Rng, SeedableRng};
use serde_json::json;

const LEASE_SECS: f64 = 6.0;
const WORKERS: usize = 4;
const KILLS: usize = 20;

/// The API as a process of its own (so it can be killed), logging to `log`; its URL.
fn start_api(db: &Path, addr: &str, log: &Path) -> (Child, String) {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_e2e-api"))
        .arg(db)
        .arg(addr)
        .arg(LEASE_SECS.to_string())
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("the API did not start: {line:?}"))
        .to_string();
    (child, url)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn chaos_kills_lose_no_case_and_store_no_result_twice() {
    let _g = dem_lock();
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("chaos.db");
    let log = dir.path().join("api.log");
    let (api, url) = start_api(&db, "127.0.0.1:0", &log);
    let addr = url.trim_start_matches("http://").to_string();
    let mut api = Reaper(vec![api]);
    let c = reqwest::Client::new();
    let mu_g: Vec<f64> = (0..8).map(|i| 0.1 + 0.01 * i as f64).collect();
    let sub = post_job(&c, &url, &smoke_job(&mu_g)).await;
    let id = sub["id"].as_str().unwrap().to_string();

    // One forged and one duplicate result: the test leases a case itself, gives it back as a
    // retryable failure, and posts the same again.
    let lease = post_json(
        &c,
        &format!("{url}/v1/worker/lease"),
        &json!({"worker": "chaos-test"}),
    )
    .await;
    let case = lease["case_id"].as_str().unwrap().to_string();
    let result = format!("{url}/v1/worker/cases/{case}/result");
    let forged = c
        .post(&result)
        .json(
            &json!({"lease_token": "0123456789abcdef0123456789abcdef", "outcome": "failed",
                      "error_kind": "io", "permanent": true}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(forged.status(), 409);
    let give_back = json!({"lease_token": lease["lease_token"], "outcome": "failed",
                           "error_kind": "io", "error": "chaos", "permanent": false});
    let mut statuses = Vec::new();
    for _ in 0..2 {
        let r = post_json(&c, &result, &give_back).await;
        statuses.push(r["status"].as_str().unwrap().to_string());
    }
    assert_eq!(statuses, ["requeued", "duplicate"]);

    // Four workers, each with a name per process so their attempts can be told apart.
    let mut generation = 0usize;
    let mut spawn = |slot: usize| {
        generation += 1;
        let name = format!("chaos-{slot}-{generation}");
        (name.clone(), spawn_worker_with(&url, 1, Some(&name)))
    };
    let mut workers: Vec<(String, Child)> = (0..WORKERS).map(&mut spawn).collect();
    let mut killed = BTreeSet::new();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(16);
    let t0 = Instant::now();
    for k in 0..KILLS {
        tokio::time::sleep(Duration::from_secs_f64(rng.gen_range(0.3..2.5))).await;
        let slot = rng.gen_range(0..WORKERS);
        let (name, mut child) = std::mem::replace(&mut workers[slot], spawn(slot));
        child.kill().unwrap();
        child.wait().unwrap();
        killed.insert(name);
        if k == KILLS / 2 {
            // The API goes down hard, for more than a lease, and comes back on its port.
            let mut old = api.0.pop().unwrap();
            old.kill().unwrap();
            old.wait().unwrap();
            tokio::time::sleep(Duration::from_secs_f64(1.7 * LEASE_SECS)).await;
            let (again, again_url) = start_api(&db, &addr, &log);
            assert_eq!(again_url, url);
            api.0.push(again);
        }
    }
    let storm_s = t0.elapsed().as_secs_f64();
    let _workers = Reaper(workers.into_iter().map(|(_, c)| c).collect());
    let job = wait_job(&c, &url, &id, 900, |v| {
        v["state"] == "done" || v["state"] == "failed"
    })
    .await;
    assert_eq!(job["state"], "done", "{job}");
    assert_eq!(job["counts"]["done"], 8, "{job}");

    let mut lost_by: BTreeMap<String, usize> = BTreeMap::new();
    let mut completions = Vec::new();
    for r in get(&c, &format!("{url}/v1/jobs/{id}/cases")).await["cases"]
        .as_array()
        .unwrap()
    {
        let case = get(
            &c,
            &format!("{url}/v1/cases/{}", r["case_id"].as_str().unwrap()),
        )
        .await;
        completions.push(case["completions"].as_i64().unwrap());
        for run in case["runs"].as_array().unwrap() {
            let worker = run["worker"].as_str().unwrap();
            let outcome = run["outcome"].as_str().unwrap();
            assert_ne!(outcome, "running", "{case}");
            if outcome == "lost" {
                assert!(
                    killed.contains(worker),
                    "a lost attempt of a live worker: {case}"
                );
                *lost_by.entry(worker.to_string()).or_default() += 1;
            }
        }
    }
    // Each result was stored once (the test's own failure was a requeue, not a result).
    assert_eq!(completions, vec![1; 8], "completions per case");
    assert!(lost_by.values().all(|n| *n == 1), "{lost_by:?}");
    let ranking = get(&c, &format!("{url}/v1/jobs/{id}/ranking")).await;
    assert_eq!(ranking["complete"], true, "{ranking}");
    let text = std::fs::read_to_string(&log).unwrap();
    let server_errors: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("server error") || l.contains("internal error"))
        .collect();
    assert!(
        server_errors.is_empty(),
        "5xx in the API log: {server_errors:?}"
    );
    println!(
        "chaos: {KILLS} worker kills over {storm_s:.0} s ({} cost a running case's lease), \
         1 API kill for {:.1} s, 8/8 cases done, results stored twice: 0, 5xx: 0",
        lost_by.len(),
        1.7 * LEASE_SECS
    );
}

/// SIGTERM (preemption, `scancel`, a service stop) is not a crash: the worker cancels its
/// case, hands the lease back and exits, and the case is queued again at once with no
/// attempt spent.
#[tokio::test]
async fn a_terminated_worker_releases_its_lease_and_exits() {
    let _g = dem_lock();
    let dir = tempfile::tempdir().unwrap();
    let server = common::spawn_app(&dir.path().join("term.db"), api::Config::default()).await;
    let url = server.url();
    let c = reqwest::Client::new();
    let id = post_job(&c, &url, &smoke_job(&[0.1])).await["id"]
        .as_str()
        .unwrap()
        .to_string();
    let mut worker = Reaper(vec![spawn_worker_with(&url, 1, Some("term"))]);
    wait_job(&c, &url, &id, 120, |v| v["counts"]["running"] == 1).await;
    let pid = worker.0[0].id().to_string();
    let st = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(st.success());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = worker.0[0].try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the worker did not exit"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert!(status.success(), "{status}");
    worker.0.clear();
    let job = get(&c, &format!("{url}/v1/jobs/{id}")).await;
    assert_eq!(job["counts"]["queued"], 1, "{job}");
    let cases = get(&c, &format!("{url}/v1/jobs/{id}/cases")).await;
    let case_id = cases["cases"][0]["case_id"].as_str().unwrap();
    let case = get(&c, &format!("{url}/v1/cases/{case_id}")).await;
    assert_eq!(case["runs"][0]["outcome"], "released", "{case}");
    println!(
        "SIGTERM: the worker exited in {:.2} s and released its lease",
        t0.elapsed().as_secs_f64()
    );
    server.shutdown().await;
}
