//! `hopper export cases` and `GET /v1/jobs/{id}/cases.csv` (issue 20): a real smoke job run by
//! the server's own worker processes, its cases table fetched from the route, written by the
//! CLI from the API (CSV and Parquet) and from the database file, and read back by Python's
//! `csv` module and `pyarrow` against the JSON API (`check_cases.py`).
#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::{Duration, Instant};

use crate::common::serve;

fn hopper(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hopper"))
        .env_remove("HOPPER_API")
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn the_cases_table_from_the_route_the_api_and_the_database_reads_back_in_python() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("hopper.db");
    let (_serve, base) = serve(&db, 2);

    let c = reqwest::blocking::Client::new();
    let job = serde_json::json!({"preset": "smoke",
        "grid": {"mu_g": [0.10, 0.20], "mu_p": [0.4], "mu_w": [0.4]},
        "overrides": {"warmup_s": 0.15, "measure_s": 0.2},
        "measured": {"dataset": "gs15-d25-smooth", "mass_flow_g_s": 100}});
    let sub: serde_json::Value = c
        .post(format!("{base}/v1/jobs"))
        .json(&job)
        .send()
        .unwrap()
        .json()
        .unwrap();
    let id = sub["id"].as_str().unwrap().to_string();
    let t0 = Instant::now();
    loop {
        let j: serde_json::Value = c
            .get(format!("{base}/v1/jobs/{id}"))
            .send()
            .unwrap()
            .json()
            .unwrap();
        if j["state"] == "done" {
            break;
        }
        assert!(j["state"] != "failed", "{j}");
        assert!(t0.elapsed() < Duration::from_secs(600), "job not done: {j}");
        std::thread::sleep(Duration::from_millis(500));
    }

    // The route: CSV, one header and a row per case, served as an attachment.
    let r = c
        .get(format!("{base}/v1/jobs/{id}/cases.csv"))
        .send()
        .unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.headers()["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/csv"));
    assert!(r.headers()["content-disposition"]
        .to_str()
        .unwrap()
        .contains(&format!("{id}-cases.csv")));
    let route_csv = r.text().unwrap();
    assert_eq!(route_csv.lines().count(), 3, "{route_csv}");
    assert!(route_csv.starts_with("case_id,ord,round,refined,rank,state,"));
    let r = c
        .get(format!("{base}/v1/jobs/nope/cases.csv"))
        .send()
        .unwrap();
    assert_eq!(r.status(), 404);

    let json_path = dir.path().join("cases.json");
    let cases = c
        .get(format!("{base}/v1/jobs/{id}/cases"))
        .send()
        .unwrap()
        .text()
        .unwrap();
    std::fs::write(&json_path, cases).unwrap();

    // The CLI from the API (CSV and Parquet) and from the database file: the same table.
    let (csv_api, parquet) = (dir.path().join("api.csv"), dir.path().join("cases.parquet"));
    let o = hopper(&[
        "export",
        "cases",
        &id,
        "--api",
        &base,
        "--csv",
        csv_api.to_str().unwrap(),
        "--parquet",
        parquet.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("2 cases"));
    let csv_db = dir.path().join("db.csv");
    let o = hopper(&[
        "export",
        "cases",
        &id,
        "--db",
        db.to_str().unwrap(),
        "--csv",
        csv_db.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let from_api = std::fs::read_to_string(&csv_api).unwrap();
    assert_eq!(from_api, route_csv, "the CLI writes what the route serves");
    assert_eq!(
        std::fs::read_to_string(&csv_db).unwrap(),
        route_csv,
        "the same table from the database file"
    );

    // Read back as a user would: Python's csv module and pyarrow, against the JSON API.
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/it/check_cases.py");
    let o = Command::new("python3")
        .arg(script)
        .arg(&json_path)
        .arg(&csv_api)
        .arg(&parquet)
        .output()
        .unwrap();
    eprintln!("{}", String::from_utf8_lossy(&o.stdout));
    assert!(
        o.status.success(),
        "check_cases.py (exit {:?}): {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );

    // Errors name what is wrong; nothing is written.
    let o = hopper(&[
        "export",
        "cases",
        "nope",
        "--db",
        db.to_str().unwrap(),
        "--csv",
        dir.path().join("x.csv").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("job nope"));
    assert!(!dir.path().join("x.csv").exists());
    let o = hopper(&["export", "cases", &id, "--db", db.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "neither --csv nor --parquet");
}
