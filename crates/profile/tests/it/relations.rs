//! Eqs 4.4–4.6, Beverloo and the field comparison.
#![allow(clippy::unwrap_used)]

use crate::common;

use profile::beverloo::{self, BeverlooError, BeverlooInputs, BeverlooPoint};
use profile::compare::{compare, CompareError, CompareOptions, CompareWeighting};
use profile::continuity::{compare_vtheta, vtheta_eq44};
use profile::datasets::{
    GS15_D25_DEM_CALIBRATED_FIT, GS15_D25_PUBLISHED_FIT as PUBLISHED,
    GS15_D25_SMOOTH_MEASURED_MASS_FLOW_G_S,
};
use profile::fit::{fit_two_stage, FitOptions};
use profile::massflow::{self, eq46, MassFlowInputs};
use profile::{Bin, FitConstants, Profile, G_CM_S2};

#[test]
fn eq46_with_the_published_fit_matches_the_hand_value() {
    // By hand: 2 · 2.47 · 0.62 · 1.2 · (20π/180) · (214 + 2.4 · 8.75) · [1 − (0.23 + 0.03 · 8.75)/3]
    //        = 1.282936 · 235 · 0.8358333 = 251.99 g/s.
    let inputs = MassFlowInputs {
        rho_p_g_cm3: 2.47,
        phi_b: 0.62,
        b_cm: 1.2,
        theta_w_deg: 20.0,
    };
    assert_eq!(inputs, MassFlowInputs::default());
    let by_hand = 2.0 * 2.47 * 0.62 * 1.2 * (20.0_f64).to_radians() * 235.0 * (1.0 - 0.4925 / 3.0);
    let m = eq46(&PUBLISHED, massflow::DEFAULT_R_CM, &inputs);
    assert!((m - by_hand).abs() < 1e-9, "{m}");
    assert!((m - 252.0).abs() < 0.1, "{m}");
}

#[test]
fn eq46_spread_and_implied_solid_fraction() {
    let inputs = MassFlowInputs::default();
    let radii: Vec<f64> = (0..81).map(|i| 3.95 + 0.2 * i as f64).collect();
    let s = massflow::spread(&PUBLISHED, &radii, &inputs).unwrap();
    assert!(s.min_g_s <= s.mean_g_s && s.mean_g_s <= s.max_g_s);
    assert_eq!((s.r_min_cm, s.r_max_cm), (3.95, 19.95));
    assert!(
        s.relative_spread > 0.0 && s.relative_spread < 0.10,
        "{}",
        s.relative_spread
    );
    assert!(massflow::spread(&PUBLISHED, &[], &inputs).is_none());

    // ṁc = 252 g/s against the measured 229 g/s: φb = 0.62 · 229/252 ≈ 0.563.
    let m = eq46(&PUBLISHED, 8.75, &inputs);
    let phi =
        massflow::implied_bulk_solid_fraction(GS15_D25_SMOOTH_MEASURED_MASS_FLOW_G_S, m, 0.62);
    assert!((phi - 0.62 * 229.0 / m).abs() < 1e-12);
    assert!((phi - 0.5634).abs() < 1e-3, "{phi}");

    // Figure 21 over cases: points on a line of slope 1/φb through the origin.
    let pairs: Vec<(f64, f64)> = [50.0, 80.0, 120.0].iter().map(|&x| (x, x / 0.6)).collect();
    assert!((massflow::bulk_solid_fraction_from_cases(&pairs).unwrap() - 0.6).abs() < 1e-12);
    assert!(massflow::bulk_solid_fraction_from_cases(&[]).is_none());
}

#[test]
fn massflow_report_for_a_fit() {
    let p = profile::datasets::gs15_d25_smooth().unwrap();
    let f = fit_two_stage(&p, &FitOptions::default()).unwrap();
    let r = massflow::report(&f, 8.75, &MassFlowInputs::default(), Some(229.0));
    assert!(
        (r.mass_flow_g_s / 252.0 - 1.0).abs() < 0.01,
        "{}",
        r.mass_flow_g_s
    );
    assert!((r.ratio_to_measured.unwrap() - r.mass_flow_g_s / 229.0).abs() < 1e-12);
    assert!(r.spread.as_ref().unwrap().relative_spread < 0.05);
    let v = serde_json::to_value(&r).unwrap();
    assert!(v["mass_flow_g_s"].is_f64() && v["r_cm"].is_f64());
}

#[test]
fn eq44_vanishes_at_the_centreline_and_where_the_wall_condition_holds() {
    // Always zero at θ = 0.
    for r in [4.0, 8.75, 19.0] {
        assert_eq!(vtheta_eq44(&PUBLISHED, r, 0.0, 20.0), 0.0);
    }
    // Zero at θ = θw at every r when a1 b0 + a0 b1 + 2 a1 b1 r = 3 a1 for all r: b1 = 0, b0 = 3.
    let f3 = FitConstants {
        a0: 214.0,
        a1: 2.4,
        b0: 3.0,
        b1: 0.0,
    };
    for r in [4.0, 8.75, 19.0] {
        assert!(vtheta_eq44(&f3, r, 20.0, 20.0).abs() < 1e-12);
        assert!(vtheta_eq44(&f3, r, 10.0, 20.0).abs() > 0.1);
    }
    // And at one chosen radius for a field with b1 ≠ 0: b0 = 3 − (a0 b1 + 2 a1 b1 r)/a1.
    let r0 = 8.75;
    let c = FitConstants {
        b0: 3.0 - (214.0 * 0.03 + 2.0 * 2.4 * 0.03 * r0) / 2.4,
        ..PUBLISHED
    };
    assert!(vtheta_eq44(&c, r0, 20.0, 20.0).abs() < 1e-12);
    assert!(vtheta_eq44(&c, r0 + 2.0, 20.0, 20.0).abs() > 1e-3);
    // A purely radial field (a1 = b1 = 0) has no v_θ anywhere.
    let radial = FitConstants {
        a1: 0.0,
        b1: 0.0,
        ..PUBLISHED
    };
    assert_eq!(vtheta_eq44(&radial, 5.0, 13.0, 20.0), 0.0);
}

#[test]
fn eq44_is_what_continuity_requires() {
    // ∂(r v_r)/∂r = ∂v_θ/∂θ (paper's signs), checked by finite differences.
    let (r, th_deg) = (9.0_f64, 11.0_f64);
    let th = th_deg.to_radians();
    let h = 1e-5;
    let rvr = |r: f64| r * PUBLISHED.vr_cm_s(r, th_deg, 20.0);
    let d_rvr = (rvr(r + h) - rvr(r - h)) / (2.0 * h);
    let vt = |t: f64| vtheta_eq44(&PUBLISHED, r, t.to_degrees(), 20.0);
    let d_vt = (vt(th + h) - vt(th - h)) / (2.0 * h);
    assert!((d_rvr + d_vt).abs() < 1e-5, "{d_rvr} {d_vt}");
}

#[test]
fn measured_vtheta_agrees_with_eq44_on_the_reference() {
    let p = profile::datasets::gs15_d25_smooth().unwrap();
    let f = fit_two_stage(&p, &FitOptions::default()).unwrap();
    let v = compare_vtheta(&p, &f.constants()).unwrap();
    assert_eq!(v.n_bins, 810);
    let chi2 = v.chi2_per_bin.unwrap();
    assert!((0.7..1.3).contains(&chi2), "{chi2}");
    assert!(v.rmse_cm_s < 0.05);
    // v_θ is about 50× smaller than v_r.
    assert!(v.max_predicted_cm_s < 1.5);
    let no_vtheta = Profile::new(
        common::grid(5.0, 1.0, 1)
            .into_iter()
            .map(|(r, t)| Bin::new(r, t, 10.0))
            .collect(),
        20.0,
    )
    .unwrap();
    assert!(compare_vtheta(&no_vtheta, &PUBLISHED).is_none());
}

fn gs15() -> BeverlooInputs {
    BeverlooInputs {
        rho_p_g_cm3: 2.47,
        d_p_cm: 0.186,
        b_cm: 1.2,
        g_cm_s2: G_CM_S2,
    }
}

#[test]
fn beverloo_recovers_known_constants() {
    let inputs = gs15();
    for (c_phi_b, k) in [(0.6, 0.5), (0.62, 1.6), (0.58, -1.2)] {
        let points: Vec<BeverlooPoint> = [1.0, 1.5, 2.0, 2.5, 3.0, 3.5]
            .iter()
            .map(|&d0| BeverlooPoint {
                d0_cm: d0,
                mdot_g_s: beverloo::mass_flow_g_s(c_phi_b, k, d0, &inputs),
            })
            .collect();
        let f = beverloo::fit(&points, &inputs).unwrap();
        assert!((f.c_phi_b - c_phi_b).abs() < 1e-9, "{}", f.c_phi_b);
        assert!((f.k - k).abs() < 1e-9, "{}", f.k);
        assert!(f.r2 > 1.0 - 1e-12);
        assert_eq!(f.n, 6);
    }
}

#[test]
fn beverloo_with_scatter_and_bad_input() {
    let inputs = gs15();
    let mut noise = common::Noise::new(7);
    let points: Vec<BeverlooPoint> = [1.0, 1.5, 2.0, 2.5, 3.0, 3.5]
        .iter()
        .map(|&d0| BeverlooPoint {
            d0_cm: d0,
            mdot_g_s: beverloo::mass_flow_g_s(0.6, 0.8, d0, &inputs) * (1.0 + 0.01 * noise.gauss()),
        })
        .collect();
    let f = beverloo::fit(&points, &inputs).unwrap();
    assert!((f.c_phi_b - 0.6).abs() < 3.0 * f.c_phi_b_se + 1e-3);
    assert!((f.k - 0.8).abs() < 3.0 * f.k_se + 1e-2);
    assert!(f.k_se > 0.0 && f.r2 > 0.99);
    assert_eq!(
        beverloo::fit(&points[..2], &inputs).unwrap_err(),
        BeverlooError::TooFewPoints(2)
    );
    let mut bad = points.clone();
    bad[1].mdot_g_s = -1.0;
    let err = beverloo::fit(&bad, &inputs).unwrap_err();
    assert!(err.to_string().contains("point 1"), "{err}");
    let same: Vec<BeverlooPoint> = (0..3)
        .map(|_| BeverlooPoint {
            d0_cm: 2.0,
            mdot_g_s: 100.0,
        })
        .collect();
    assert!(matches!(
        beverloo::fit(&same, &inputs),
        Err(BeverlooError::Degenerate(_))
    ));
}

#[test]
fn compare_a_field_with_itself_is_zero() {
    let p = profile::datasets::gs15_d25_smooth().unwrap();
    let c = compare(&p, &p, &CompareOptions::default()).unwrap();
    assert_eq!(c.n_bins, 810);
    assert_eq!(c.n_radii, 81);
    assert_eq!(c.weighting, CompareWeighting::BothSe);
    assert_eq!(c.vr_rmse_cm_s, 0.0);
    assert_eq!(c.chi2_per_dof, Some(0.0));
    assert_eq!(c.max_abs_rel_err, Some(0.0));
    let k = c.constants.unwrap();
    assert_eq!(k.a0.diff, 0.0);
    assert_eq!(k.b1.diff, 0.0);
    assert!(c.fit_error.is_none());
}

#[test]
fn compare_measured_with_a_model_field() {
    let measured = profile::datasets::gs15_d25_smooth().unwrap();
    // The paper's calibrated DEM fit as a noise-free model field on a sub-grid, with se.
    let model_bins: Vec<Bin> = common::grid(3.95, 0.4, 41)
        .into_iter()
        .map(|(r, t)| {
            let v = GS15_D25_DEM_CALIBRATED_FIT.vr_cm_s(r, t, 20.0);
            Bin::new(r, t, v).with_vr_se(0.02 * v)
        })
        .collect();
    let model = Profile::new(model_bins, 20.0).unwrap();
    let c = compare(&measured, &model, &CompareOptions::default()).unwrap();
    // Every measured bin is served: on the model's radii and between them, interpolated
    // (the model's bins are twice as wide in r, so none has the same extent).
    assert_eq!(c.n_bins, 810);
    assert_eq!(c.n_measured_bins, 810);
    assert_eq!(c.overlap.interpolated, 810);
    assert_eq!((c.r_min_cm, c.r_max_cm), (3.95, 19.95));
    // The model is noise-free: the interpolated values lie within their estimated error of
    // the exact field (the estimate is an upper bound, plus the bin-average smoothing).
    for b in &c.bins {
        let exact = GS15_D25_DEM_CALIBRATED_FIT.vr_cm_s(b.r_cm, b.theta_deg, 20.0);
        assert!(
            (b.vr_model_cm_s - exact).abs() <= 1.5 * b.interp_err_cm_s + 1e-9,
            "{b:?} exact {exact}"
        );
    }
    assert!(c.bins.iter().any(|b| b.interp_err_cm_s > 0.0));
    // χ²/dof from the per-bin pulls.
    let chi2: f64 = c.bins.iter().map(|b| b.pull.unwrap().powi(2)).sum();
    assert!((c.chi2_per_dof.unwrap() - chi2 / 810.0).abs() < 1e-9);
    assert_eq!(c.dof, Some(810));
    let b0 = &c.bins[0];
    assert!((b0.rel_err.unwrap() - b0.diff_cm_s / b0.vr_measured_cm_s).abs() < 1e-15);
    assert!(c.vr_rmse_cm_s > 0.0 && c.vr_rmse_cm_s <= c.vr_rmse_unweighted_cm_s * 2.0);

    // Constants compared on the same bins: the model's are the DEM fit to interpolation
    // accuracy.
    let k = c.constants.unwrap();
    assert!((k.a0.model - 221.0).abs() < 0.01 * 221.0, "{:?}", k.a0);
    assert!((k.b1.model - 0.02).abs() < 0.002, "{:?}", k.b1);
    assert!((k.a0.diff - (k.a0.model - k.a0.measured)).abs() < 1e-9);
    assert!(k.b1.diff < 0.0 && k.a1.diff < 0.0);
}

#[test]
fn compare_restricted_to_an_r_range() {
    let p = profile::datasets::gs15_d25_smooth().unwrap();
    let q = common::smooth_field(&PUBLISHED, 0.015, true, 3);
    let opts = CompareOptions {
        r_min_cm: Some(6.0),
        r_max_cm: Some(12.0),
        ..CompareOptions::default()
    };
    let c = compare(&p, &q, &opts).unwrap();
    assert_eq!(c.r_min_requested_cm, Some(6.0));
    assert!(c.r_min_cm >= 6.0 && c.r_max_cm <= 12.0);
    assert_eq!(c.n_radii, 30);
    assert_eq!(c.n_bins, 300);
    assert!(c.bins.iter().all(|b| (6.0..=12.0).contains(&b.r_cm)));
    // Two replicas of the same field: χ²/dof ≈ 1.
    let chi2 = c.chi2_per_dof.unwrap();
    assert!((0.7..1.4).contains(&chi2), "{chi2}");

    let far = CompareOptions {
        r_min_cm: Some(30.0),
        ..CompareOptions::default()
    };
    let err = compare(&p, &q, &far).unwrap_err();
    assert!(matches!(
        err,
        CompareError::TooFewBins {
            used: 0,
            outside_range: 810,
            ..
        }
    ));
    assert_eq!(
        err.to_string(),
        "only 0 of the 810 measured bins can be compared (at least 10 are needed): 810 lie outside r ∈ [30, ∞] cm and 0 outside the model's field"
    );
    let inverted = CompareOptions {
        r_min_cm: Some(12.0),
        r_max_cm: Some(6.0),
        ..CompareOptions::default()
    };
    assert!(matches!(
        compare(&p, &q, &inverted),
        Err(CompareError::InvalidRange { .. })
    ));
}

#[test]
fn compare_reports_fit_failures_and_theta_w_mismatch() {
    let p = profile::datasets::gs15_d25_smooth().unwrap();
    // Two radii in range: the bin numbers come, the fits cannot.
    let opts = CompareOptions {
        r_min_cm: Some(6.0),
        r_max_cm: Some(6.4),
        ..CompareOptions::default()
    };
    let c = compare(&p, &p, &opts).unwrap();
    assert_eq!(c.n_radii, 2);
    assert!(c.constants.is_none());
    assert!(c.fit_error.unwrap().contains("at least 3"));

    let text = p.to_csv_string();
    let wide = Profile::from_csv_str(&text, 25.0).unwrap();
    assert!(matches!(
        compare(&p, &wide, &CompareOptions::default()),
        Err(CompareError::ThetaWMismatch { .. })
    ));
}
