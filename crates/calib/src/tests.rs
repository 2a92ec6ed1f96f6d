//! The plan, objectives and ranking together.

use hopper::Preset;
use serde_json::Value;

use super::*;

fn req(v: Value) -> JobRequest {
    serde_json::from_value(v).expect("request")
}

#[test]
fn default_job_is_the_papers_27_cases() {
    let p = plan(&JobRequest::default(), 1000).expect("plan");
    assert_eq!(p.cases.len(), 27);
    assert_eq!(p.measured_mass_flow_g_s, 229.0);
    assert_eq!(p.preset, Preset::Standard);
    assert_eq!(p.cases[0].params["mu_g"], 0.10);
    assert_eq!(p.cases[26].params["mu_w"], 0.6);
    let ids: std::collections::HashSet<_> = p.cases.iter().map(|c| c.id.clone()).collect();
    assert_eq!(ids.len(), 27);
}

#[test]
fn smallest_job_and_ids_are_deterministic() {
    let r = req(serde_json::json!({"preset": "smoke",
        "grid": {"mu_g": [0.10, 0.20], "mu_p": [0.4], "mu_w": [0.4]},
        "measured": {"dataset": "gs15-d25-smooth", "mass_flow_g_s": 229}}));
    let a = plan(&r, 1000).expect("plan");
    let b = plan(&r, 1000).expect("plan");
    assert_eq!(a.cases.len(), 2);
    assert_eq!(a.cases[0].id, b.cases[0].id);
    assert_ne!(a.cases[0].id, a.cases[1].id);
    assert_eq!(a.cases[1].spec.mu_g, 0.20);
}

#[test]
fn bad_inputs_name_the_field() {
    let cases = [
        (serde_json::json!({"grid": {"mu_g": [-1.0]}}), "grid.mu_g"),
        (serde_json::json!({"grid": {"nope": [1]}}), "grid.nope"),
        (serde_json::json!({"grid": {"mu_g": []}}), "grid.mu_g"),
        (serde_json::json!({"preset": "huge"}), "preset"),
        (serde_json::json!({"overrides": {"e": 2.0}}), "overrides.e"),
        (
            serde_json::json!({"system": {"d0_cm": -1.0}}),
            "system.d0_cm",
        ),
        (
            serde_json::json!({"measured": {"profile_csv": "a,b\n1,2\n", "mass_flow_g_s": 1}}),
            "measured.profile_csv",
        ),
        (
            serde_json::json!({"measured": {"profile_csv": "r_cm,theta_deg,vr_cm_s\n"}}),
            "measured.mass_flow_g_s",
        ),
        (
            serde_json::json!({"measured": {"dataset": "x"}}),
            "measured.dataset",
        ),
        (
            serde_json::json!({"measured": {"mass_flow_g_s": -3}}),
            "measured.mass_flow_g_s",
        ),
        (
            serde_json::json!({"ranking": {"mass_flow_tolerance": 2}}),
            "ranking.mass_flow_tolerance",
        ),
        (
            serde_json::json!({"grid": {"mu_g": [0.1, 0.2, 0.3], "mu_p": [0.1, 0.2, 0.3], "mu_w": [0.1, 0.2, 0.3, 0.4]}}),
            "grid",
        ),
    ];
    for (v, field) in cases {
        let e = plan(&req(v.clone()), 30).expect_err(&v.to_string());
        assert_eq!(e.field, field, "{v}: {e}");
    }
}

#[test]
fn ranking_puts_mass_flow_matches_first() {
    let mk = |id: &str, mdot: f64, rmse: f64| RankInput {
        case_id: id.into(),
        state: wire::CaseState::Done,
        mass_flow_g_s: Some(mdot),
        objectives: Some(Objectives {
            mass_flow_rel_err: (mdot - 229.0) / 229.0,
            within_tolerance: ((mdot - 229.0) / 229.0).abs() <= 0.05,
            vr_rmse_cm_s: Some(rmse),
            score: Some(rmse),
            ..Default::default()
        }),
        ..Default::default()
    };
    let failed = RankInput {
        case_id: "f".into(),
        state: wire::CaseState::Failed,
        ..Default::default()
    };
    let r = rank(
        vec![
            mk("far", 300.0, 0.1),
            failed,
            mk("near-bad", 230.0, 3.0),
            mk("near-good", 225.0, 1.0),
        ],
        Preset::Smoke,
        229.0,
        &RankingOptions::default(),
        true,
    );
    let order: Vec<_> = r
        .entries
        .iter()
        .map(|e| (e.case_id.as_str(), e.rank))
        .collect();
    assert_eq!(
        order,
        vec![
            ("near-good", Some(1)),
            ("near-bad", Some(2)),
            ("far", Some(3)),
            ("f", None)
        ]
    );
    assert_eq!(r.r_range_cm, Preset::Smoke.resolved_r_cm());
}

#[test]
fn evaluate_measured_against_itself() {
    let m = profile::datasets::gs15_d25_smooth().expect("dataset");
    let o = evaluate(
        &m,
        229.0,
        profile::datasets::GS15_D25_SMOOTH,
        229.0,
        Preset::Quick,
        &RankingOptions::default(),
    );
    assert!(o.within_tolerance);
    assert!(o.vr_rmse_cm_s.expect("rmse") < 1e-9, "{o:?}");
    assert!(o.n_bins.expect("bins") > 0);
}

/// Issue 18: a job warm-starts every case from its grid's centre (the middle value of each
/// friction axis, the base spec's off the grid) and measures to the default targets, unless
/// told not to; the spec records both, so a cold or full-length case keeps its own id.
#[test]
fn cases_warm_start_from_the_grid_centre_and_measure_to_targets_by_default() {
    let p = plan(&JobRequest::default(), 1000).expect("plan");
    assert_eq!(p.request.warm_start, Some(true));
    assert_eq!(p.request.adaptive, Some(true));
    for c in &p.cases {
        let w = c.spec.warm_start.as_ref().expect("warm start");
        assert_eq!((w.mu_g, w.mu_p, w.mu_w), (0.15, 0.5, 0.5));
        assert_eq!(w.discharge_s, c.spec.warmup_s);
        assert_eq!(w.min_warmup_s, 0.15);
        let m = c.spec.measure_targets.as_ref().expect("targets");
        assert_eq!(m, &hopper::MeasureTargets::default_for(&c.spec));
    }
    // Two axes, one value each off the grid: the middle of [0.2, 0.4, 0.3, 0.1] is 0.2; each
    // seed has its own source, serving four cases.
    let r = req(serde_json::json!({"preset": "smoke",
        "grid": {"mu_p": [0.2, 0.4, 0.3, 0.1], "seed": [1, 2]}}));
    let p = plan(&r, 1000).expect("plan");
    let w = p.cases[0].spec.warm_start.as_ref().expect("warm start");
    assert_eq!((w.mu_g, w.mu_p, w.mu_w), (0.15, 0.2, 0.4));
    assert_eq!(w.min_warmup_s, 0.1);
    let keys: std::collections::HashSet<_> = p
        .cases
        .iter()
        .map(|c| hopper::flow::flow_key(&c.spec).expect("key"))
        .collect();
    assert_eq!(keys.len(), 2);
    // A source that would serve two cases only (two seeds × one friction each): cold starts.
    let r = req(serde_json::json!({"preset": "smoke",
        "grid": {"mu_p": [0.4, 0.5], "seed": [1, 2, 3]}}));
    let p = plan(&r, 1000).expect("plan");
    assert!(p.cases.iter().all(|c| c.spec.warm_start.is_none()));
    assert!(p.cases.iter().all(|c| c.id == case_id(&c.spec)));
    // Turned off: the cold, full-length specs of before, with their ids.
    let off = req(serde_json::json!({"warm_start": false, "adaptive": false}));
    let p_off = plan(&off, 1000).expect("plan");
    let before = plan(&JobRequest::default(), 1000).expect("plan");
    for (a, b) in p_off.cases.iter().zip(&before.cases) {
        assert!(a.spec.warm_start.is_none() && a.spec.measure_targets.is_none());
        assert_ne!(a.id, b.id);
        let mut cold = b.spec.clone();
        cold.warm_start = None;
        cold.measure_targets = None;
        assert_eq!(a.id, case_id(&cold));
    }
    // A warm start in the overrides is the job's own.
    let own = req(
        serde_json::json!({"overrides": {"warm_start": {"mu_g": 0.1, "mu_p": 0.4,
        "mu_w": 0.4, "discharge_s": 0.3, "min_warmup_s": 0.2}}}),
    );
    let p = plan(&own, 1000).expect("plan");
    assert_eq!(p.request.warm_start, Some(false));
    assert_eq!(
        p.cases[5].spec.warm_start.as_ref().map(|w| w.mu_p),
        Some(0.4)
    );
}

/// A preset whose warm-up is shorter than the warm start's floor cannot warm-start: the error
/// names the job option that turns it off.
#[test]
fn a_warm_start_that_does_not_fit_names_the_option() {
    let r = req(
        serde_json::json!({"preset": "smoke", "overrides": {"massflow_bin_s": 0.06},
        "grid": {"mu_p": [0.4]}}),
    );
    let e = plan(&r, 1000).expect_err("the floor covers fewer than 2 bins");
    assert_eq!(e.field, "warm_start");
    assert!(e.reason.contains("\"warm_start\": false"), "{}", e.reason);
}
