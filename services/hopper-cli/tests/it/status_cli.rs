//! `hopper status ID`: the job with its counts and, per case, where it ran (host, Slurm job
//! and array index, every attempt), against a real API on a random port. The worker's side
//! is played over HTTP, so no DEM runs.
#![allow(clippy::unwrap_used)]

use std::process::Command;

use serde_json::{json, Value};

#[test]
fn status_shows_where_cases_ran() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let server = rt
        .block_on(api::start(
            &dir.path().join("hopper.db"),
            "127.0.0.1:0".parse().unwrap(),
            api::Config::default(),
            None,
        ))
        .unwrap();
    let base = server.url();
    let c = reqwest::blocking::Client::new();
    let job: Value = c
        .post(format!("{base}/v1/jobs"))
        .json(&json!({"preset": "smoke", "grid": {"mu_g": [0.1, 0.2]},
                      "measured": {"dataset": "gs15-d25-smooth"}}))
        .send()
        .unwrap()
        .json()
        .unwrap();
    let id = job["id"].as_str().unwrap();
    let lease: Value = c
        .post(format!("{base}/v1/worker/lease"))
        .json(&json!({"worker": "node3-51_4", "placement":
               {"host": "node3", "slurm_job_id": "51", "slurm_array_task_id": 4}}))
        .send()
        .unwrap()
        .json()
        .unwrap();

    let out = Command::new(env!("CARGO_BIN_EXE_hopper"))
        .args(["status", id, "--api", &base])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["id"], id);
    assert_eq!(v["counts"]["running"], 1);
    let cases = v["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 2);
    let ran = cases
        .iter()
        .find(|k| k["case_id"] == lease["case_id"])
        .unwrap();
    assert_eq!(ran["state"], "running");
    assert_eq!(ran["host"], "node3");
    assert_eq!(ran["slurm_job_id"], "51");
    assert_eq!(ran["slurm_array_task_id"], 4);
    assert_eq!(ran["runs"][0]["outcome"], "running");
    let other = cases
        .iter()
        .find(|k| k["case_id"] != lease["case_id"])
        .unwrap();
    assert_eq!(other["state"], "queued");
    assert!(other["host"].is_null() && other["runs"].as_array().unwrap().is_empty());
    rt.block_on(server.shutdown());
}
