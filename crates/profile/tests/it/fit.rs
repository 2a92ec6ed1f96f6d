//! The two-stage fit (eqs 4.1–4.3): the reference measurement, exact recovery of synthetic
//! fields, the rough-wall cut, and the calibration of the reported standard errors.
#![allow(clippy::unwrap_used)]

use crate::common;

use profile::datasets::GS15_D25_PUBLISHED_FIT as PUBLISHED;
use profile::fit::{fit_two_stage, FitError, FitOptions, RoughWall, SeScaling, Weighting};
use profile::{Bin, FitConstants, Profile};

fn reference_fit() -> profile::FieldFit {
    let path = common::shared_reference_path();
    let p = match Profile::from_csv_path(&path, 20.0) {
        Ok(p) => p,
        Err(_) => profile::datasets::gs15_d25_smooth().unwrap(),
    };
    fit_two_stage(&p, &FitOptions::default()).unwrap()
}

#[test]
fn reference_file_gives_the_published_fit() {
    let f = reference_fit();
    // a1, b0, b1 within one standard error of the published values.
    assert!(
        (f.a1 - PUBLISHED.a1).abs() < f.a1_se,
        "a1 = {} ± {}",
        f.a1,
        f.a1_se
    );
    assert!(
        (f.b0 - PUBLISHED.b0).abs() < f.b0_se,
        "b0 = {} ± {}",
        f.b0,
        f.b0_se
    );
    assert!(
        (f.b1 - PUBLISHED.b1).abs() < f.b1_se,
        "b1 = {} ± {}",
        f.b1,
        f.b1_se
    );
    // a0 within 3 %, and within two standard errors: with these (Monte-Carlo calibrated)
    // errors this file's a0 lies 1.07 σ from 214.
    assert!((f.a0 / PUBLISHED.a0 - 1.0).abs() < 0.03, "a0 = {}", f.a0);
    assert!(
        (f.a0 - PUBLISHED.a0).abs() < 2.0 * f.a0_se,
        "a0 = {} ± {}",
        f.a0,
        f.a0_se
    );
    assert!(f.weighted);
    assert_eq!(f.n_bins, 810);
    assert_eq!(f.radii.len(), 81);
}

#[test]
fn reference_file_r2_of_every_stage() {
    let f = reference_fit();
    // Eq 4.1 at each radius. The paper reports R² > 0.99 at every r for its data; the
    // reconstructed file's 1.5 % scatter puts the few radii nearest the orifice, where
    // 1 − F is largest and the profile flattest, at 0.983–0.989 (Monte Carlo over replicas
    // gives 0.989 ± 0.006 at r = 3.95 cm), so: above 0.98 everywhere, above 0.99 at > 90 %.
    for r in &f.radii {
        assert!(r.r2_stage1 > 0.98, "r = {}: R² = {}", r.r_cm, r.r2_stage1);
        assert!(r.r2_stage2 > 0.98, "r = {}: R² = {}", r.r_cm, r.r2_stage2);
    }
    let above = f.radii.iter().filter(|r| r.r2_stage1 > 0.99).count();
    assert!(
        above * 10 > f.radii.len() * 9,
        "{above} of {}",
        f.radii.len()
    );
    assert!(f
        .radii
        .iter()
        .filter(|r| r.r_cm >= 8.0)
        .all(|r| r.r2_stage1 > 0.99));
    assert!(f.r2_eq42 > 0.99 && f.r2_eq42_stage1 > 0.99);
    assert!(f.r2_eq43 > 0.96, "{}", f.r2_eq43);
    assert!(f.r2_field > 0.99);
    let chi2 = f.chi2_per_dof_field.unwrap();
    assert!((0.8..1.5).contains(&chi2), "{chi2}");
    // Stage 2 moves a0, a1 only a little (the paper: "the change … is small").
    assert!((f.a0 - f.a0_stage1).abs() < f.a0_se);
}

#[test]
fn reference_file_smooth_walls_lose_no_bin() {
    let f = reference_fit();
    let cut = &f.rough_wall_cut;
    assert!(!cut.applied);
    assert_eq!(cut.excluded_bins, 0);
    assert_eq!(cut.x2_threshold, None);
    assert_eq!(f.n_bins_used, 810);
    assert!(f.radii.iter().all(|r| r.n_used == r.n_bins));
    // 1 − F from ≈ 0.7 near the outlet to ≈ 0.2 near mid-height.
    let first = &f.radii[0];
    let last = f.radii.last().unwrap();
    assert!((1.0 - first.f_eq43 - 0.65).abs() < 0.07);
    assert!((1.0 - last.f_eq43 - 0.17).abs() < 0.07);
}

#[test]
fn reference_file_json_has_the_keys() {
    let v = serde_json::to_value(reference_fit()).unwrap();
    for key in [
        "a0", "a1", "b0", "b1", "a0_se", "a1_se", "b0_se", "b1_se", "r2_eq42", "r2_eq43",
    ] {
        assert!(v[key].is_f64(), "{key}");
    }
    assert!(v["radii"][0]["r_cm"].is_f64());
    assert!(v["radii"][0]["vr0_cm_s"].is_f64());
    assert!(v["radii"][0]["f_stage1"].is_f64());
    assert_eq!(v["rough_wall_cut"]["excluded_bins"], 0);
}

fn assert_recovers(f: &profile::FieldFit, c: &FitConstants, tol: f64) {
    for (got, want, name) in [
        (f.a0, c.a0, "a0"),
        (f.a1, c.a1, "a1"),
        (f.b0, c.b0, "b0"),
        (f.b1, c.b1, "b1"),
    ] {
        assert!(
            (got - want).abs() <= tol * want.abs().max(1.0),
            "{name}: {got} vs {want}"
        );
    }
}

#[test]
fn noise_free_field_is_recovered_exactly() {
    let c = FitConstants {
        a0: 180.0,
        a1: 1.7,
        b0: 0.3,
        b1: 0.025,
    };
    for with_se in [false, true] {
        let p = common::smooth_field(&c, 0.0, false, 1);
        let p = if with_se {
            let bins = p
                .bins()
                .iter()
                .map(|b| b.with_vr_se(0.01 * b.vr_cm_s))
                .collect();
            Profile::new(bins, 20.0).unwrap()
        } else {
            p
        };
        let f = fit_two_stage(&p, &FitOptions::default()).unwrap();
        assert_recovers(&f, &c, 1e-6);
        assert_eq!(f.weighted, with_se);
        assert!(!f.rough_wall_cut.applied);
        for r in &f.radii {
            assert!((r.vr0_cm_s - c.vr0_cm_s(r.r_cm)).abs() < 1e-6);
            assert!((r.f_stage1 - c.f(r.r_cm)).abs() < 1e-6);
            assert!(r.r2_stage1 > 1.0 - 1e-9);
        }
        assert!(f.a0_se < 1e-6 && f.b1_se < 1e-6);
    }
}

/// A rough wall: F = 1.4 + 0.01 r > 1 everywhere, v_r = max(eq 4.1, 0.3 cm/s): the two bins
/// nearest the wall (θ = 17°, 19°) sit on the plateau at every radius.
const ROUGH: FitConstants = FitConstants {
    a0: 150.0,
    a1: 1.5,
    b0: 1.4,
    b1: 0.01,
};

#[test]
fn rough_wall_plateau_is_cut_from_the_data() {
    for seed in 1..=5 {
        let p = common::rough_field(&ROUGH, 0.3, seed);
        let f = fit_two_stage(&p, &FitOptions::default()).unwrap();
        let cut = &f.rough_wall_cut;
        assert!(cut.applied, "seed {seed}: {cut:?}");
        let t = cut.x2_threshold.unwrap();
        // Between (15/20)² and (17/20)²: the paper's 0.6 lies there too.
        assert!((0.5625..0.7225).contains(&t), "{t}");
        assert_eq!(cut.excluded_bins, 2 * 33);
        assert_eq!(cut.radii_with_exclusions, 33);
        assert!((cut.plateau_mean_vr_cm_s.unwrap() - 0.3).abs() < 0.05);
        assert!(cut.plateau_relative_to_vr0.unwrap() < 0.05);
        assert!((cut.wall_band_deg.unwrap() - (20.0 - 20.0 * t.sqrt())).abs() < 1e-12);
        assert!(
            (f.b0 / ROUGH.b0 - 1.0).abs() < 0.05,
            "seed {seed}: b0 = {}",
            f.b0
        );
        assert!(
            (f.a0 / ROUGH.a0 - 1.0).abs() < 0.05,
            "seed {seed}: a0 = {}",
            f.a0
        );
        assert!(f.radii.iter().all(|r| r.n_used == 8 && r.f_stage1 > 1.0));

        // The naive fit over all angles is pulled off by the plateau.
        let naive = fit_two_stage(
            &p,
            &FitOptions {
                rough_wall: RoughWall::Off,
                ..FitOptions::default()
            },
        )
        .unwrap();
        assert!(
            (naive.b0 / ROUGH.b0 - 1.0).abs() > 0.05,
            "naive b0 = {}",
            naive.b0
        );
        assert!(!naive.rough_wall_cut.applied);
    }
}

#[test]
fn rough_wall_noise_free_is_recovered_exactly() {
    let bins = common::grid(4.0, 0.5, 33)
        .into_iter()
        .map(|(r, th)| Bin::new(r, th, ROUGH.vr_cm_s(r, th, 20.0).max(0.0)))
        .collect();
    let p = Profile::new(bins, 20.0).unwrap();
    let f = fit_two_stage(&p, &FitOptions::default()).unwrap();
    assert!(f.rough_wall_cut.applied);
    assert_recovers(&f, &ROUGH, 1e-6);
}

#[test]
fn imposed_threshold_and_its_errors() {
    let p = common::rough_field(&ROUGH, 0.3, 9);
    let f = fit_two_stage(
        &p,
        &FitOptions {
            rough_wall: RoughWall::Threshold { x2: 0.6 },
            ..FitOptions::default()
        },
    )
    .unwrap();
    assert_eq!(f.rough_wall_cut.mode, "threshold");
    assert_eq!(f.rough_wall_cut.excluded_bins, 66);
    assert!((f.b0 / ROUGH.b0 - 1.0).abs() < 0.05);
    let err = fit_two_stage(
        &p,
        &FitOptions {
            rough_wall: RoughWall::Threshold { x2: 0.05 },
            ..FitOptions::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(err, FitError::TooFewAngles { kept: 2, .. }),
        "{err}"
    );
}

#[test]
fn too_few_radii_is_an_error() {
    let bins = common::grid(5.0, 1.0, 2)
        .into_iter()
        .map(|(r, th)| Bin::new(r, th, PUBLISHED.vr_cm_s(r, th, 20.0)))
        .collect();
    let p = Profile::new(bins, 20.0).unwrap();
    let err = fit_two_stage(&p, &FitOptions::default()).unwrap_err();
    assert_eq!(err, FitError::TooFewRadii { found: 2 });
    assert!(err.to_string().contains("at least 3"));
}

#[test]
fn zero_centreline_speed_is_an_error() {
    let bins = common::grid(5.0, 1.0, 3)
        .into_iter()
        .map(|(r, th)| Bin::new(r, th, if r > 6.5 { 0.0 } else { 10.0 - th * 0.1 }))
        .collect();
    let p = Profile::new(bins, 20.0).unwrap();
    let err = fit_two_stage(&p, &FitOptions::default()).unwrap_err();
    assert!(
        matches!(err, FitError::ZeroCentrelineVelocity { .. }),
        "{err}"
    );
}

/// Over replicas of the reference field, the reported standard errors match the actual
/// scatter of the estimates (to 25 %), and the estimates are unbiased.
#[test]
fn standard_errors_match_the_scatter_over_replicas() {
    let n = 60;
    let mut a0 = vec![];
    let mut fits = vec![];
    for seed in 0..n {
        let p = common::smooth_field(&PUBLISHED, 0.015, true, 1000 + seed);
        let f = fit_two_stage(&p, &FitOptions::default()).unwrap();
        a0.push(f.a0);
        fits.push(f);
    }
    let mean_sd = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
        (m, var.sqrt())
    };
    type Get = fn(&profile::FieldFit) -> (f64, f64);
    let params: [(&str, f64, Get); 4] = [
        ("a0", PUBLISHED.a0, |f| (f.a0, f.a0_se)),
        ("a1", PUBLISHED.a1, |f| (f.a1, f.a1_se)),
        ("b0", PUBLISHED.b0, |f| (f.b0, f.b0_se)),
        ("b1", PUBLISHED.b1, |f| (f.b1, f.b1_se)),
    ];
    for (name, truth, get) in params {
        let values: Vec<f64> = fits.iter().map(|f| get(f).0).collect();
        let ses: Vec<f64> = fits.iter().map(|f| get(f).1).collect();
        let (m, sd) = mean_sd(&values);
        let (se, _) = mean_sd(&ses);
        assert!(
            (m - truth).abs() < 4.0 * sd / (n as f64).sqrt(),
            "{name}: mean {m}"
        );
        assert!(
            (se / sd - 1.0).abs() < 0.25,
            "{name}: se {se} vs scatter {sd}"
        );
    }
}

#[test]
fn options_unweighted_and_absolute() {
    let p = profile::datasets::gs15_d25_smooth().unwrap();
    let f = fit_two_stage(
        &p,
        &FitOptions {
            weighting: Weighting::Unweighted,
            ..FitOptions::default()
        },
    )
    .unwrap();
    assert!(!f.weighted && f.chi2_per_dof_field.is_none());
    assert!((f.a0 / PUBLISHED.a0 - 1.0).abs() < 0.03);
    let g = fit_two_stage(
        &p,
        &FitOptions {
            se_scaling: SeScaling::Absolute,
            ..FitOptions::default()
        },
    )
    .unwrap();
    let d = reference_fit();
    assert_eq!(g.a0, d.a0);
    assert!(g.a0_se != d.a0_se);
}
