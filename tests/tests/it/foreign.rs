//! The loop on data the project did not make (issue 15): front-layer fields of the quick
//! hopper computed by LAMMPS (`tests/data/foreign/`, made by `bench/lammps/foreign.sh`), on
//! LAMMPS's own bin grid (dr = 0.25 cm centred at 3.50, 3.75, … cm; dθ = 2.5°), offset from
//! the project's (0.2 cm at 3.55, 3.75, …; 2°). One field has rolling resistance (μr = 0.1,
//! LAMMPS `rolling sds`), the control has none.
//!
//! Through the real API with real worker processes: a friction-only calibration at the
//! `quick` preset on each field must rank its cases by the field (objectives present, the
//! model interpolated onto the offset bins), and the diagnosis must name
//! `rolling_resistance` with χ²/dof at least halved for the first, and `none` for the
//! control.
#![allow(clippy::unwrap_used)]
// The DEM lock is held across the awaits on purpose (see `common::dem_lock`).
#![allow(clippy::await_holding_lock)]

use crate::common;

use std::time::{Duration, Instant};

use common::{bed_dir, candidates_table as table, spawn_worker_with, Reaper};
use serde_json::{json, Value};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/foreign");

fn field(name: &str) -> (String, f64, f64) {
    let meta: Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{DATA}/lammps-quick.json")).unwrap(),
    )
    .unwrap();
    let f = &meta["fields"][name];
    let csv = std::fs::read_to_string(format!("{DATA}/{}", f["file"].as_str().unwrap())).unwrap();
    (
        csv,
        f["mass_flow_g_s"].as_f64().unwrap(),
        f["mass_flow_se_g_s"].as_f64().unwrap(),
    )
}

async fn send(r: reqwest::RequestBuilder) -> (u16, Value) {
    let r = r.send().await.expect("request");
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

async fn poll(c: &reqwest::Client, url: &str, limit: Duration, done: &[&str]) -> Value {
    let t0 = Instant::now();
    loop {
        let (status, v) = send(c.get(url)).await;
        assert_eq!(status, 200, "{v}");
        if v["state"].as_str().is_some_and(|s| done.contains(&s)) {
            return v;
        }
        assert!(t0.elapsed() < limit, "{url} did not finish: {v}");
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}

/// Calibrates on one foreign field, checks that the ranking used the field, diagnoses.
async fn calibrate_and_diagnose(
    c: &reqwest::Client,
    base: &str,
    name: &str,
    limit: Duration,
) -> Value {
    let (csv, mdot, mdot_se) = field(name);
    let job = json!({
        "name": format!("LAMMPS {name}"),
        "preset": "quick",
        "grid": {"mu_g": [0.15], "mu_p": [0.3, 0.4, 0.5], "mu_w": [0.4]},
        "measured": {"profile_csv": csv, "mass_flow_g_s": mdot},
    });
    let (status, sub) = send(c.post(format!("{base}/v1/jobs")).json(&job)).await;
    assert_eq!(status, 201, "{sub}");
    let id = sub["id"].as_str().unwrap().to_string();
    let j = poll(
        c,
        &format!("{base}/v1/jobs/{id}"),
        limit,
        &["done", "failed", "cancelled"],
    )
    .await;
    assert_eq!(j["state"], "done", "{j}");

    // Ranked by the field on the offset grid: every row has its field objectives, and says
    // how the measured bins were used.
    let (_, ranking) = send(c.get(format!("{base}/v1/jobs/{id}/ranking"))).await;
    for e in ranking["entries"].as_array().unwrap() {
        assert!(e["vr_rmse_cm_s"].as_f64().is_some(), "{e}");
        assert!(e["field_error"].is_null(), "{e}");
        let used = e["n_bins"].as_u64().unwrap();
        assert!(used >= 40, "{e}");
        assert_eq!(e["n_bins_interpolated"].as_u64(), Some(used), "{e}");
        assert!(e["n_bins_outside_range"].as_u64().unwrap() > 0, "{e}");
    }
    eprintln!(
        "{name}: ranking {}",
        ranking["entries"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| format!(
                "μp {} ṁ {:.1} rmse {:.3} χ²/dof {:.2} bins {}",
                e["mu_p"],
                e["mass_flow_g_s"].as_f64().unwrap_or(f64::NAN),
                e["vr_rmse_cm_s"].as_f64().unwrap_or(f64::NAN),
                e["chi2_per_dof"].as_f64().unwrap_or(f64::NAN),
                e["n_bins"]
            ))
            .collect::<Vec<_>>()
            .join("; ")
    );

    let url = format!("{base}/v1/jobs/{id}/diagnosis");
    let (status, d) = send(c.post(&url).json(&json!({"mass_flow_se_g_s": mdot_se}))).await;
    assert_eq!(status, 202, "{d}");
    poll(c, &url, limit, &["done", "failed"]).await
}

/// About 40 minutes on two cores (17 quick cases: the grid of 3, shared by both jobs; 4
/// probes at each job's best case; 6 recalibration cases). Its run of 2026-12-18: the rolling
/// field's best friction case is μp = 0.5 (χ²/dof 5.59), the diagnosis names
/// `rolling_resistance` (Δχ² 507, μr ≈ 0.088 against LAMMPS's 0.1) and the recalibrated case
/// has χ²/dof 0.37; the control's best case is the true μp = 0.4 (χ²/dof 0.80) and the
/// answer is `none`.
///
/// Outside the default test run (issue 17, item 7: CI a developer can afford; CI still runs a
/// real diagnosis in `diagnose.rs`): `cargo test --release -p e2e --test foreign -- --ignored`,
/// or `HOPPER_CI_FULL=1 bash .ci/run`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "about 40 min on two cores; run with --ignored (or HOPPER_CI_FULL=1 .ci/run)"]
async fn the_diagnosis_names_rolling_resistance_in_a_lammps_field_and_nothing_in_its_control() {
    // One DEM-heavy test at a time in this binary: they share two cores.
    let _g = common::dem_lock();
    let dir = tempfile::tempdir().unwrap();
    let config = api::Config {
        lease_secs: 30.0,
        ..Default::default()
    };
    let server = common::spawn_app(&dir.path().join("foreign.db"), config).await;
    let base = server.url();
    let _workers = Reaper(vec![
        spawn_worker_with(&base, 1, Some("f1")),
        spawn_worker_with(&base, 1, Some("f2")),
    ]);
    std::fs::create_dir_all(bed_dir()).unwrap();
    let c = reqwest::Client::new();
    let limit = Duration::from_secs(3600);
    let t0 = Instant::now();
    let (roll, ctl) = tokio::join!(
        calibrate_and_diagnose(&c, &base, "rolling", limit),
        calibrate_and_diagnose(&c, &base, "control", limit),
    );
    for (name, d) in [("rolling", &roll), ("control", &ctl)] {
        eprintln!(
            "{name}: {} before {:.2} after {:.2} param {}: {}\n{}",
            d["effect"],
            d["chi2_dof_before"].as_f64().unwrap_or(f64::NAN),
            d["chi2_dof_after"].as_f64().unwrap_or(f64::NAN),
            d["parameter"],
            d["conclusion"],
            table(d)
        );
    }
    eprintln!("wall {:.0} s", t0.elapsed().as_secs_f64());

    assert_eq!(roll["state"], "done", "{roll}");
    assert_eq!(roll["effect"], "rolling_resistance", "{}", table(&roll));
    let (before, after) = (
        roll["chi2_dof_before"].as_f64().unwrap(),
        roll["chi2_dof_after"].as_f64().unwrap_or(f64::NAN),
    );
    assert!(after <= 0.5 * before, "χ²/dof {before} → {after}");

    assert_eq!(ctl["state"], "done", "{ctl}");
    assert_eq!(ctl["effect"], "none", "{}", table(&ctl));
    server.shutdown().await;
}
