//! Issue 18: warm starts (a case takes over a flowing state and warms up until its own ṁ is
//! steady) and measuring as long as needed (targets on the standard errors), on short `smoke`
//! discharges. What they must keep: one case, one set of numbers — on one thread or two, with
//! its flowing state made now, read from its file or made in memory.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use hopper::{CaseSpec, Preset, RunOptions, RunResult};
use serde_json::{json, Map, Value};

fn spec(over: Value) -> CaseSpec {
    let m: Map<String, Value> = over.as_object().unwrap().clone();
    CaseSpec::from_overrides(Preset::Smoke, &m).unwrap()
}

fn run_in(s: &CaseSpec, threads: usize, bed_dir: Option<PathBuf>) -> RunResult {
    hopper::run_case(
        s,
        RunOptions {
            threads,
            bed_dir,
            progress: None,
            cancel: None,
            snapshots: None,
        },
    )
    .unwrap()
}

/// A short warm-started smoke case: the source (the grid's centre, μp = μw = 0.5) flows for
/// 0.1 s, the case (μp = μw = 0.4) warms up for 0.05–0.2 s and measures 0.12 s.
fn warm(mu_p: f64) -> CaseSpec {
    spec(json!({
        "mu_p": mu_p, "mu_w": 0.4, "warmup_s": 0.2, "measure_s": 0.12,
        "warm_start": {"mu_g": 0.15, "mu_p": 0.5, "mu_w": 0.5,
                       "discharge_s": 0.1, "min_warmup_s": 0.05},
    }))
}

fn same_numbers(a: &RunResult, b: &RunResult) {
    assert_eq!(a.mass_flow_g_s.to_bits(), b.mass_flow_g_s.to_bits());
    assert_eq!(a.mass_flow_series, b.mass_flow_series);
    assert_eq!(a.profile, b.profile);
    assert_eq!(a.warm_start, b.warm_start);
    assert_eq!(a.steps, b.steps);
}

#[test]
fn a_warm_start_gives_the_same_numbers_however_its_state_was_obtained() {
    let dir = tempfile::tempdir().unwrap();
    let s = warm(0.4);
    // Made now (and filed), read back on another thread count, made in memory.
    let made = run_in(&s, 2, Some(dir.path().to_path_buf()));
    let flows: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with("flow-") && n.ends_with(".json"))
        .collect();
    assert_eq!(flows.len(), 1, "{flows:?}");
    let read = run_in(&s, 1, Some(dir.path().to_path_buf()));
    let memory = run_in(&s, 1, None);
    same_numbers(&made, &read);
    same_numbers(&made, &memory);
    // A case of the same grid with another friction takes over the same state.
    let other = run_in(&warm(0.6), 1, Some(dir.path().to_path_buf()));
    let w = other.warm_start.as_ref().unwrap();
    assert_eq!(w.flow_key, made.warm_start.as_ref().unwrap().flow_key);
    assert_ne!(other.mass_flow_g_s, made.mass_flow_g_s);
}

#[test]
fn a_warm_up_is_decided_between_its_floor_and_its_cap_and_the_window_follows_it() {
    let r = run_in(&warm(0.4), 2, None);
    let w = r.warm_start.as_ref().unwrap();
    assert_eq!(w.source_mu, (0.15, 0.5, 0.5));
    assert!(w.source_mass_flow_g_s > 0.0);
    assert!((0.05 - 1e-9..=0.2 + 1e-9).contains(&w.warmup_s), "{w:?}");
    assert_eq!(r.warmup_s, w.warmup_s);
    assert!(w.test.steady || (w.warmup_s - 0.2).abs() < 1e-9, "{w:?}");
    assert!((w.saved_s - (0.2 - w.warmup_s)).abs() < 1e-12);
    // Steps: the decided warm-up plus the whole measurement (dt = tc / 50 = 1e-5 s).
    let expect = ((w.warmup_s + 0.12) / r.dt_s).round() as u64;
    assert_eq!(r.steps, expect);
    // The measuring window of ṁ begins where the warm-up ended.
    let csv = r.massflow_csv();
    let first_measured = csv
        .lines()
        .skip(1)
        .find(|l| l.ends_with(",measure"))
        .and_then(|l| l.split(',').next())
        .and_then(|t| t.parse::<f64>().ok())
        .unwrap();
    assert!(
        (first_measured - (w.warmup_s + 0.005)).abs() < 1e-6,
        "{first_measured}"
    );
    // A cold start of the same spec has no warm-start report and its own warm-up.
    let mut cold = warm(0.4);
    cold.warm_start = None;
    let c = run_in(&cold, 2, None);
    assert!(c.warm_start.is_none());
    assert_eq!(c.warmup_s, 0.2);
}

#[test]
fn a_measurement_stops_at_its_targets_or_runs_to_measure_s() {
    let base = json!({"warmup_s": 0.1, "measure_s": 0.2});
    let with = |mass: f64, field: f64| {
        let mut v = base.clone();
        v["measure_targets"] =
            json!({"mass_flow_rel_se": mass, "field_rel_se": field, "min_measure_s": 0.08});
        spec(v)
    };
    // Targets any run meets: it stops at the first batch end after the minimum (4 of 10).
    let loose = run_in(&with(1.0, 10.0), 2, None);
    let m = loose.measurement.as_ref().unwrap();
    assert!(m.stopped_early, "{m:?}");
    assert_eq!(m.batches, 4);
    assert!((m.measured_s - 0.08).abs() < 1e-12);
    assert!(m.mass_flow_rel_se.unwrap() <= 1.0 && m.field_rel_se.unwrap() <= 10.0);
    assert_eq!(loose.steps, ((0.1 + 0.08) / loose.dt_s).round() as u64);
    // Targets no run meets: the whole measure_s, as without targets.
    let tight = run_in(&with(1e-9, 1e-9), 2, None);
    let m = tight.measurement.as_ref().unwrap();
    assert!(!m.stopped_early && m.batches == 10, "{m:?}");
    let plain = run_in(&spec(base), 2, None);
    assert_eq!(tight.mass_flow_g_s.to_bits(), plain.mass_flow_g_s.to_bits());
    assert_eq!(tight.profile, plain.profile);
    // The precision reached is reported either way, and a shorter measurement is less
    // precise.
    let p = plain.measurement.as_ref().unwrap();
    assert!(p.field_rel_se.unwrap() < loose.measurement.as_ref().unwrap().field_rel_se.unwrap());
}

#[test]
fn bad_warm_starts_and_targets_name_the_field() {
    for (over, field) in [
        (
            json!({"warm_start": {"mu_g": 0.1, "mu_p": 0.5, "mu_w": 0.5,
                                  "discharge_s": 0.3, "min_warmup_s": 0.5}}),
            "warm_start.min_warmup_s:",
        ),
        (
            json!({"warm_start": {"mu_g": -0.1, "mu_p": 0.5, "mu_w": 0.5,
                                  "discharge_s": 0.3, "min_warmup_s": 0.1}}),
            "warm_start.mu_g:",
        ),
        (
            json!({"warm_start": {"mu_g": 0.1, "mu_p": 0.5, "mu_w": 0.5,
                                  "discharge_s": 0.0, "min_warmup_s": 0.1}}),
            "warm_start.discharge_s:",
        ),
        (
            json!({"measure_targets": {"mass_flow_rel_se": 0.01, "field_rel_se": 0.02,
                                       "min_measure_s": 5.0}}),
            "measure_targets.min_measure_s:",
        ),
        (
            json!({"measure_targets": {"mass_flow_rel_se": 0.0, "field_rel_se": 0.02,
                                       "min_measure_s": 0.1}}),
            "measure_targets.mass_flow_rel_se:",
        ),
    ] {
        let m: Map<String, Value> = over.as_object().unwrap().clone();
        let e = CaseSpec::from_overrides(Preset::Smoke, &m)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with(field), "{over}: {e}");
    }
}
