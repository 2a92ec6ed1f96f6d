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
        (
            serde_json::json!({"refine": {"budget": 201}}),
            "refine.budget",
        ),
        (
            serde_json::json!({"refine": {"budget": 4}}),
            "refine.budget",
        ),
        (
            serde_json::json!({"refine": {"budget": 1, "batch": 65}}),
            "refine.batch",
        ),
        (
            serde_json::json!({"refine": {"budget": 1, "min_improvement": 0}}),
            "refine.min_improvement",
        ),
        (
            serde_json::json!({"refine": {"budget": 1, "min_distance": 0.9}}),
            "refine.min_distance",
        ),
        (
            serde_json::json!({"refine": {"budget": 1, "mass_flow_rel_sd": 1.5}}),
            "refine.mass_flow_rel_sd",
        ),
        (
            serde_json::json!({"grid": {"seed": [1, 2]}, "refine": {"budget": 1}}),
            "refine",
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

/// A smoke job's cases with made-up results: ṁ falls with μg and μp (the measured rate met
/// on μg + μp = 0.63, between grid points), the field's χ²/dof is least at μw = 0.55.
fn refine_inputs(p: &JobPlan) -> Vec<RankInput> {
    p.cases
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let (g, pp, w) = (c.spec.mu_g, c.spec.mu_p, c.spec.mu_w);
            let rel = 0.63 - (g + pp);
            let chi2 = 1.5 + 40.0 * (w - 0.55).powi(2) + 10.0 * rel * rel;
            RankInput {
                case_id: c.id.clone(),
                ord: i as i64,
                params: c.params.clone(),
                state: wire::CaseState::Done,
                mu_g: g,
                mu_p: pp,
                mu_w: w,
                mass_flow_g_s: Some(229.0 * (1.0 + rel)),
                mass_flow_se_g_s: Some(1.0),
                objectives: Some(Objectives {
                    mass_flow_g_s: 229.0 * (1.0 + rel),
                    measured_mass_flow_g_s: 229.0,
                    mass_flow_rel_err: rel,
                    within_tolerance: rel.abs() <= 0.05,
                    chi2_per_dof: Some(chi2),
                    chi2_per_dof_se: Some(0.02 * chi2),
                    n_bins: Some(80),
                    vr_rmse_cm_s: Some(chi2),
                    ..Default::default()
                }),
                ..Default::default()
            }
        })
        .collect()
}

fn refine_request(budget: u32) -> JobRequest {
    req(serde_json::json!({"preset": "smoke",
        "grid": {"mu_g": [0.10, 0.15, 0.20], "mu_p": [0.4, 0.5, 0.6], "mu_w": [0.4, 0.5, 0.6]},
        "refine": {"budget": budget, "batch": 2}}))
}

/// A finished grid gets a round of ordinary cases between its points: in the box, ids as a
/// plan makes them, params rounded, warm-started from the grid's own source, none the job
/// already holds; the same round twice is the same cases.
#[test]
fn a_finished_grid_gets_a_round_of_ordinary_cases() {
    let r = refine_request(3);
    let p = plan(&r, 1000).expect("plan");
    let stored = p.request.clone();
    let inputs = refine_inputs(&p);
    let next = next_round(&stored, &inputs, 229.0, 2, 1000).expect("round");
    let Next::Run { round, cases, .. } = next.clone() else {
        panic!("expected a round, got {next:?}");
    };
    assert_eq!(round, 1);
    assert_eq!(cases.len(), 2);
    let source = p.cases[13].spec.warm_start.clone();
    assert!(source.is_some(), "the grid is warm-started");
    for c in &cases {
        assert!(!inputs.iter().any(|i| i.case_id == c.id));
        assert_eq!(c.id, case_id(&c.spec));
        for (k, lo, hi) in [("mu_g", 0.1, 0.2), ("mu_p", 0.4, 0.6), ("mu_w", 0.4, 0.6)] {
            let v = c.params[k].as_f64().expect("number");
            assert!((lo..=hi).contains(&v), "{k} = {v}");
            assert_eq!((v * 1e4).round() / 1e4, v, "{k} = {v} is rounded");
        }
        assert_eq!(c.spec.warm_start, source);
        assert!(c.spec.measure_targets.is_some());
    }
    let Next::Run { cases: again, .. } =
        next_round(&stored, &inputs, 229.0, 2, 1000).expect("again")
    else {
        panic!("expected the same round");
    };
    assert_eq!(
        again.iter().map(|c| &c.id).collect::<Vec<_>>(),
        cases.iter().map(|c| &c.id).collect::<Vec<_>>()
    );
}

/// Refinement stops when its budget is spent, and a job without it never starts.
#[test]
fn refinement_ends_at_its_budget() {
    let r = refine_request(2);
    let p = plan(&r, 1000).expect("plan");
    let mut inputs = refine_inputs(&p);
    for (i, extra) in inputs.clone().iter().take(2).enumerate() {
        let mut e = extra.clone();
        e.case_id = format!("refined-{i}");
        e.round = 1;
        inputs.push(e);
    }
    match next_round(&p.request, &inputs, 229.0, 2, 1000).expect("next") {
        Next::Stop(Some(end)) => {
            assert_eq!(end.cases, 2);
            assert!(end.reason.contains("budget"), "{}", end.reason);
        }
        other => panic!("expected the end, got {other:?}"),
    }
    let plain = plan(&JobRequest::default(), 1000).expect("plan");
    assert!(matches!(
        next_round(&plain.request, &[], 229.0, 2, 1000),
        Ok(Next::Stop(None))
    ));
}

/// The posterior of the made-up grid: μw is pinned near 0.55 by the field; ṁ pins μg + μp,
/// not μg − μp, so the least pinned direction is that trade-off.
#[test]
fn the_posterior_of_a_grid_reports_intervals_and_the_trade_off() {
    let r = refine_request(0);
    let p = plan(&r, 1000).expect("plan");
    let inputs = refine_inputs(&p);
    let post = posterior_of(&p.request, &inputs, 229.0).expect("posterior");
    assert_eq!(post.parameters, ["mu_g", "mu_p", "mu_w"]);
    let w = &post.posterior.marginals[2];
    assert!(w.ci95.0 < 0.55 && 0.55 < w.ci95.1, "{w:?}");
    assert!(w.ci95.1 - w.ci95.0 < 0.1, "{w:?}");
    let weakest = &post.posterior.directions[0];
    assert!(weakest.vector[0] * weakest.vector[1] < 0.0, "{weakest:?}");
    assert_eq!(post.convergence.len(), 27);
    assert!(post.cases.iter().any(|c| c.inside_95));
    assert!(
        post.posterior.correlation[0][1] < -0.3,
        "{:?}",
        post.posterior.correlation
    );
}
