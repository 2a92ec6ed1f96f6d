//! Every figure parses as XML and draws the series it was given: the points are counted
//! against the input data, not just against the figure's own metadata.
#![allow(clippy::unwrap_used)]

use profile::Profile;
use report::{FlowPoint, JobInputs, Mark, Measured, Model, COLORBAR_STEPS};
use testkit::{check, drawn, fake_run, sample_maps, scaled_profile, svgs_in};

fn measured() -> Measured {
    Measured::new(profile::datasets::gs15_d25_smooth().unwrap())
}

fn model(m: &Profile, scale: f64) -> Model {
    let p = scaled_profile(m, scale);
    let fit = profile::fit::fit_two_stage(&p, &profile::FitOptions::default()).ok();
    Model {
        label: "best case".into(),
        profile: p,
        fit,
        fit_error: None,
    }
}

/// The 27-case grid with ṁ falling with each friction, as in the paper.
fn grid() -> Vec<FlowPoint> {
    let mut out = Vec::new();
    for mu_g in [0.10, 0.15, 0.20] {
        for mu_p in [0.4, 0.5, 0.6] {
            for mu_w in [0.4, 0.5, 0.6] {
                out.push(FlowPoint {
                    mu_g,
                    mu_p,
                    mu_w,
                    mass_flow_g_s: 260.0 - 230.0 * (mu_g - 0.1) - 15.0 * mu_p - 5.0 * mu_w,
                    mass_flow_se_g_s: Some(0.6),
                });
            }
        }
    }
    out
}

fn series(meta: &report::FigureMeta, mark: Mark) -> Vec<&report::SeriesMeta> {
    meta.series.iter().filter(|s| s.mark == mark).collect()
}

#[test]
fn mass_flow_grid_has_a_line_and_a_marker_per_case() {
    let svg = report::mass_flow_grid(&grid(), 229.0, 0.05).unwrap();
    let meta = check(&svg).unwrap();
    assert_eq!(meta.figure, "mass-flow");
    let circles = series(&meta, Mark::Circles);
    assert_eq!(circles.len(), 9, "one series per (μg, μp)");
    assert!(circles.iter().all(|s| s.n == 3), "three μw each");
    assert_eq!(drawn(&svg).unwrap().circles, 27);
    assert_eq!(series(&meta, Mark::Band).len(), 1);
    for label in ["ṁ (g/s)", "μw", "μg = 0.10, μp = 0.40"] {
        assert!(svg.contains(label), "{label} missing");
    }
}

#[test]
fn profile_figures_draw_measured_points_and_model_lines() {
    let m = measured();
    let x = model(&m.profile, 1.05);
    let radii = m.profile.radii();

    let svg = report::vr_theta(&m, Some(&x)).unwrap();
    let meta = check(&svg).unwrap();
    let pts = series(&meta, Mark::Circles);
    assert_eq!(pts.len(), 5, "five radii");
    // Each radius shows all its measured bins.
    for s in &pts {
        let r: f64 = s.label.split_whitespace().nth(3).unwrap().parse().unwrap();
        let at = radii.iter().find(|g| (g.r_cm - r).abs() < 0.006).unwrap();
        assert_eq!(s.n, at.bins.len(), "{}", s.label);
    }
    assert_eq!(
        series(&meta, Mark::Line).len(),
        5,
        "a model line per radius"
    );
    let total: usize = pts.iter().map(|s| s.n).sum();
    assert_eq!(drawn(&svg).unwrap().circles, total);
    assert!(svg.contains("θ (degrees)") && svg.contains("v_r (cm/s)"));

    let svg = report::vr_x2(&m, Some(&x)).unwrap();
    let meta = check(&svg).unwrap();
    let d = drawn(&svg).unwrap();
    assert_eq!(d.circles, total, "the same measured bins");
    assert_eq!(d.triangles, total, "the model has the same bins");
    // One eq 4.1 line per radius for the measurement, one for the model.
    assert!(d.polylines >= 10, "{d:?}");
    assert_eq!(series(&meta, Mark::Line).len(), 5);
}

#[test]
fn constants_figures_show_every_fitted_radius() {
    let m = measured();
    let x = model(&m.profile, 0.95);
    let n_radii = m.fit.as_ref().unwrap().radii.len();
    assert!(n_radii > 10);
    for (svg, x_label) in [
        (report::vr0_inverse_r(&m, Some(&x)).unwrap(), "1/r (1/cm)"),
        (report::f_r(&m, Some(&x)).unwrap(), "r (cm)"),
    ] {
        let meta = check(&svg).unwrap();
        let d = drawn(&svg).unwrap();
        assert_eq!(d.circles, n_radii, "measured per-radius values");
        assert_eq!(d.triangles, n_radii, "model per-radius values");
        assert_eq!(series(&meta, Mark::Line).len(), 2, "eq 4.2/4.3 lines");
        assert!(svg.contains(x_label));
    }
}

#[test]
fn residual_map_has_a_cell_per_compared_bin() {
    let m = measured();
    let x = model(&m.profile, 1.02);
    let range = (3.9, 5.6);
    let svg = report::residual_map(&m, Some(&x), range).unwrap();
    let meta = check(&svg).unwrap();
    let expected = m
        .profile
        .bins()
        .iter()
        .filter(|b| b.r_cm >= range.0 && b.r_cm <= range.1)
        .count();
    assert!(expected > 20);
    assert_eq!(series(&meta, Mark::Cells)[0].n, expected);
    let d = drawn(&svg).unwrap();
    // Background + cells + colour bar (+ the colour bar's frame, if any).
    assert!(d.rects >= 1 + expected + COLORBAR_STEPS, "{d:?}");
    assert!(svg.contains("Δv_r (cm/s)"));

    // Too few measured bins in range: a figure that says so and plots nothing.
    let svg = report::residual_map(&m, Some(&x), (50.0, 60.0)).unwrap();
    let meta = check(&svg).unwrap();
    assert!(meta.series.is_empty());
    assert!(meta
        .note
        .unwrap()
        .contains("only 0 measured bin(s) can be compared"));
}

#[test]
fn case_maps_and_mass_flow_series() {
    let maps = sample_maps(24, 30);
    let seen = maps.vx_cm_s.iter().filter(|v| v.is_some()).count();
    assert!(seen > 100 && seen < 24 * 30);
    for q in [
        report::MapQuantity::Vx,
        report::MapQuantity::Vy,
        report::MapQuantity::Phi,
    ] {
        let svg = report::cartesian_map(&maps, q, 20.0, 1.5).unwrap();
        let meta = check(&svg).unwrap();
        assert_eq!(meta.figure, q.key());
        assert_eq!(series(&meta, Mark::Cells)[0].n, seen, "{q:?}");
        assert!(svg.contains("x (cm)") && svg.contains("y above the orifice (cm)"));
    }
    let (run, _) = fake_run(1.0, 229.0);
    let pts: Vec<(f64, f64)> = serde_json::from_value(run["mass_flow_series"].clone()).unwrap();
    let svg = report::mass_flow_time(&pts, 0.5, 228.0, 0.6, Some(229.0)).unwrap();
    let meta = check(&svg).unwrap();
    assert_eq!(series(&meta, Mark::Line)[0].n, pts.len());
    assert_eq!(series(&meta, Mark::Band).len(), 1, "the measuring window");
    assert!(svg.contains("t after opening (s)"));
}

#[test]
fn without_a_finished_case_the_figures_say_so() {
    let m = measured();
    let svg = report::mass_flow_grid(&[], 229.0, 0.05).unwrap();
    assert_eq!(
        check(&svg).unwrap().note.as_deref(),
        Some("no case has finished yet")
    );
    let svg = report::vr_theta(&m, None).unwrap();
    // Measured points alone.
    assert_eq!(series(&check(&svg).unwrap(), Mark::Line).len(), 0);
    let svg = report::residual_map(&m, None, (3.9, 5.6)).unwrap();
    assert!(check(&svg).unwrap().series.is_empty());
    assert!(matches!(
        report::job_figure(
            "nope",
            &JobInputs {
                flow_points: vec![],
                measured_mass_flow_g_s: 229.0,
                mass_flow_tolerance: 0.05,
                measured: m,
                model: None,
                r_range_cm: (3.9, 5.6),
                posterior: Err("fewer than 3 cases".into()),
            }
        ),
        Err(report::Error::UnknownFigure(_))
    ));
}

#[test]
fn html_report_inlines_every_figure_and_the_tables() {
    let m = measured();
    let x = model(&m.profile, 1.01);
    let inputs = JobInputs {
        flow_points: grid(),
        measured_mass_flow_g_s: 229.0,
        mass_flow_tolerance: 0.05,
        measured: m,
        model: Some(x),
        r_range_cm: (3.9, 5.6),
        posterior: Ok(std::sync::Arc::new(posterior_fixture())),
    };
    let figures: Vec<(String, String)> = report::JOB_FIGURES
        .iter()
        .map(|f| {
            (
                f.title.to_string(),
                report::job_figure(f.key, &inputs).unwrap(),
            )
        })
        .collect();
    let ranking: calib::Ranking = serde_json::from_value(serde_json::json!({
        "complete": true, "procedure": "test <&>", "metric": "rmse", "mass_flow_tolerance": 0.05,
        "measured_mass_flow_g_s": 229.0, "r_range_cm": [3.9, 5.6],
        "entries": [{"rank": 1, "case_id": "c1", "state": "done", "mu_g": 0.15, "mu_p": 0.4,
                     "mu_w": 0.4, "params": {}, "mass_flow_g_s": 230.1, "mass_flow_rel_err": 0.0048,
                     "within_tolerance": true, "a0": 221.0, "a1": 0.2, "b0": 0.25, "b1": 0.02,
                     "vr_rmse_cm_s": 0.9, "vr_rel_rmse": 0.03, "chi2_per_dof": 1.2, "n_bins": 90,
                     "score": 0.7, "steady": true, "reentry_blocked": false}]
    }))
    .unwrap();
    let cases: Vec<report::CaseFitRow> = serde_json::from_value(serde_json::json!([
        {"case_id": "c1", "params": {"mu_g": 0.15}, "state": "done", "mass_flow_g_s": 230.1,
         "a0": 221.0, "a1": 0.2, "b0": 0.25, "b1": 0.02}
    ]))
    .unwrap();
    let html = report::report_html(&report::Report {
        job: serde_json::from_value(serde_json::json!({"id": "j1", "name": "GS1.5 <smooth>",
            "state": "done", "preset": "quick", "total": 27, "progress": 1.0}))
        .unwrap(),
        ranking,
        cases,
        measured_fit: Some([214.0, 2.4, 0.23, 0.03]),
        figures,
        generated: "now".into(),
    });
    let svgs = svgs_in(&html);
    assert_eq!(svgs.len(), report::JOB_FIGURES.len());
    for s in svgs {
        check(s).unwrap();
    }
    assert!(html.contains("GS1.5 &lt;smooth&gt;"), "names are escaped");
    assert!(html.contains("test &lt;&amp;&gt;"));
    assert!(html.contains("<td>221.0</td>"), "a0 of the case");
    assert!(html.contains("<td>214.0</td>"), "a0 of the measurement");
    assert!(!html.contains("<script"), "a report runs no code");
}

/// A posterior of made-up results on the paper's grid (ṁ met on μg + μp = 0.63, the field
/// best at μw = 0.55) with two refined cases, through `calib::posterior_of`.
fn posterior_fixture() -> calib::PosteriorReport {
    let r: calib::JobRequest =
        serde_json::from_value(serde_json::json!({"preset": "smoke"})).expect("request");
    let p = calib::plan(&r, 1000).expect("plan");
    let mut inputs: Vec<calib::RankInput> = p
        .cases
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let (g, pp, w) = (c.spec.mu_g, c.spec.mu_p, c.spec.mu_w);
            let rel = 0.63 - (g + pp);
            let chi2 = 1.5 + 40.0 * (w - 0.55).powi(2) + 10.0 * rel * rel;
            calib::RankInput {
                case_id: c.id.clone(),
                ord: i as i64,
                params: c.params.clone(),
                state: wire::CaseState::Done,
                mu_g: g,
                mu_p: pp,
                mu_w: w,
                mass_flow_g_s: Some(229.0 * (1.0 + rel)),
                mass_flow_se_g_s: Some(1.0),
                objectives: Some(calib::Objectives {
                    mass_flow_rel_err: rel,
                    within_tolerance: rel.abs() <= 0.05,
                    chi2_per_dof: Some(chi2),
                    n_bins: Some(80),
                    ..Default::default()
                }),
                ..Default::default()
            }
        })
        .collect();
    for k in 0..2 {
        let mut e = inputs[13 + k].clone();
        e.case_id = format!("refined-{k}");
        e.round = 1;
        e.params.insert(
            "mu_w".into(),
            serde_json::Value::from(0.55 - 0.02 * k as f64),
        );
        inputs.push(e);
    }
    calib::posterior_of(&p.request, &inputs, 229.0).expect("posterior")
}

/// The three posterior figures hold what their metadata says: the corner plot's marginals,
/// samples and cases in each of the three pair panels, the surrogate maps' cells (one colour
/// bar) and dots, the convergence lines over every case.
#[test]
fn the_posterior_figures_draw_what_they_declare() {
    let post = posterior_fixture();
    let svg = report::corner(Some(&post), "").unwrap();
    let meta = check(&svg).unwrap();
    assert_eq!(series(&meta, Mark::Line).len(), 3, "three marginals");
    let cases = meta
        .series
        .iter()
        .find(|s| s.label == "grid cases")
        .unwrap();
    assert_eq!(cases.n, 3 * 27, "27 grid cases in three pair panels");
    let refined = meta
        .series
        .iter()
        .find(|s| s.label == "refined cases")
        .unwrap();
    assert_eq!(refined.n, 3 * 2);
    let svg = report::surrogate_maps(Some(&post), "").unwrap();
    let meta = check(&svg).unwrap();
    let cells = series(&meta, Mark::Cells);
    assert_eq!(cells[0].n, 3 * calib::PAIR_MAP_N * calib::PAIR_MAP_N);
    let svg = report::convergence(Some(&post), "").unwrap();
    let meta = check(&svg).unwrap();
    assert_eq!(series(&meta, Mark::Line).len(), 2);
    let in_tolerance = post
        .convergence
        .iter()
        .filter(|c| c.best_chi2_per_dof.is_some())
        .count();
    assert!(in_tolerance > 0 && in_tolerance < 29);
    assert_eq!(
        meta.series[0].n, in_tolerance,
        "χ²/dof from the first case in tolerance"
    );
    assert_eq!(meta.series[1].n, 29, "|Δṁ| over every case");
    let svg = report::corner(None, "fewer than 3 cases").unwrap();
    assert_eq!(
        check(&svg).unwrap().note.as_deref(),
        Some("fewer than 3 cases")
    );
}
