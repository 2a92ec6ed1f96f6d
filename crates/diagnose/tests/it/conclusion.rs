//! The end of a diagnosis on synthetic worlds: each contender's recalibration is a set of
//! cases of known field, so which one wins, its parameter, the χ² after and the words of the
//! conclusion follow from the construction (no database, no DEM).
#![allow(clippy::unwrap_used)]

use diagnose::{conclude, Case, Effect, Layout, Recalibration, Residual};
use profile::{Bin, Profile};
use serde_json::{json, Map, Value};

use crate::world::*;

const ALPHA: f64 = 0.01;
const SE: f64 = 0.05;
/// The hidden rolling resistance of the measured field.
const MU_R: f64 = 0.15;

fn point(v: Value) -> Map<String, Value> {
    v.as_object().cloned().unwrap()
}

/// `a + eps (b − a)` bin by bin (the same layout), with the standard error of `a`.
fn blend(a: &Profile, b: &Profile, eps: f64) -> Profile {
    let bins = a
        .bins()
        .iter()
        .zip(b.bins())
        .map(|(x, y)| {
            Bin::new(
                x.r_cm,
                x.theta_deg,
                x.vr_cm_s + eps * (y.vr_cm_s - x.vr_cm_s),
            )
            .with_vr_se(SE)
        })
        .collect();
    Profile::new(bins, THETA_W).unwrap()
}

struct Setup {
    w: World,
    measured: Profile,
    best_params: Map<String, Value>,
}

fn setup(seed: u64) -> Setup {
    Setup {
        w: world(),
        measured: noisy(|r, t| paper(r, t) + MU_R * rolling_shape(r, t), SE, seed),
        best_params: point(json!({"mu_p": 0.4})),
    }
}

fn layout(s: &Setup, extra: &[&Profile]) -> Layout {
    let mut models = vec![&s.w.best];
    models.extend_from_slice(extra);
    Layout::common(&s.measured, &models, (0.0, 100.0)).unwrap()
}

fn residual(s: &Setup, layout: &Layout, p: &Profile) -> Residual {
    Residual::of(layout, &obs(&s.measured, 100.0), &obs(p, 100.0), ALPHA).unwrap()
}

#[test]
fn the_contender_that_fits_wins_with_its_parameter_and_the_error_before_and_after() {
    let s = setup(11);
    let roll: Vec<Profile> = [0.1, MU_R, 0.2]
        .iter()
        .map(|m| field(|r, t| paper(r, t) + m * rolling_shape(r, t), SE))
        .collect();
    let coh: Vec<Profile> = [0.01, 0.02, 0.03]
        .iter()
        .map(|g| field(|r, t| paper(r, t) + g * cohesion_shape(r, t), SE))
        .collect();
    let roll_params: Vec<_> = [0.1, MU_R, 0.2]
        .iter()
        .map(|m| point(json!({"mu_p": 0.4, "mu_r": m})))
        .collect();
    let coh_params: Vec<_> = [0.01, 0.02, 0.03]
        .iter()
        .map(|g| point(json!({"mu_p": 0.4, "surface_energy_j_m2": g})))
        .collect();
    let all: Vec<&Profile> = roll.iter().chain(&coh).collect();
    let layout = layout(&s, &all);
    let before = residual(&s, &layout, &s.w.best);
    let ids = ["r0", "r1", "r2", "c0", "c1", "c2"];
    let recal = [
        Recalibration {
            effect: Effect::RollingResistance,
            cases: (0..3)
                .map(|i| Case {
                    case_id: ids[i],
                    params: &roll_params[i],
                    obs: obs(&roll[i], 100.0),
                })
                .collect(),
        },
        Recalibration {
            effect: Effect::Cohesion,
            cases: (0..3)
                .map(|i| Case {
                    case_id: ids[3 + i],
                    params: &coh_params[i],
                    obs: obs(&coh[i], 100.0),
                })
                .collect(),
        },
    ];
    let best = Case {
        case_id: "best",
        params: &s.best_params,
        obs: obs(&s.w.best, 100.0),
    };
    let attribution = run(&s.measured, &s.w);
    let report = conclude(
        &layout,
        &obs(&s.measured, 100.0),
        &best,
        &before,
        attribution,
        &recal,
        ALPHA,
    )
    .unwrap();
    assert_eq!(report.attribution.effect, Effect::RollingResistance);
    let p = report.parameter.as_ref().unwrap();
    assert_eq!((p.param.as_str(), p.value), ("mu_r", MU_R));
    assert_eq!(report.after.as_ref().unwrap().case_id, "r1");
    assert_eq!(report.before.case_id, "best");
    let after = report.chi2_dof_after.unwrap();
    // The winner is the truth: its χ²/dof is the noise's (≈ ½, the model's own error counted
    // beside the measurement's), the best case's is far above it.
    assert!(
        after < 1.0 && report.chi2_dof_before > 20.0 * after,
        "{after} vs {}",
        report.chi2_dof_before
    );
    assert!(report.residual_after.as_ref().unwrap().within_noise);
    let rolled = report
        .attribution
        .candidates
        .iter()
        .find(|c| c.effect == Effect::RollingResistance)
        .unwrap();
    assert_eq!(rolled.chi2_dof_recalibrated, Some(after));
    assert!(
        report.conclusion.starts_with(&format!(
            "rolling_resistance: adding mu_r = 0.15 cuts the v_r χ²/dof from {:.2} to {after:.2} (the model now fits within noise).",
            report.chi2_dof_before
        )),
        "{}",
        report.conclusion
    );
    assert!(report
        .conclusion
        .ends_with("Recalibrated 2 contenders; it left the least χ²."));
}

/// The rolling contender's case is the truth; the cohesion contender's is the truth moved a
/// share `eps` of the way to the measured noise, so it leaves (1 − (1 − eps)²) of the rolling
/// case's χ² less: a chance difference for a small share, a clear one for a large share.
fn contest(eps: f64) -> diagnose::Report {
    let s = setup(12);
    let truth = field(|r, t| paper(r, t) + MU_R * rolling_shape(r, t), SE);
    let near = blend(&truth, &s.measured, eps);
    let layout = layout(&s, &[&truth, &near]);
    let before = residual(&s, &layout, &s.w.best);
    let rp = point(json!({"mu_r": MU_R}));
    let cp = point(json!({"surface_energy_j_m2": 0.02}));
    let recal = [
        Recalibration {
            effect: Effect::RollingResistance,
            cases: vec![Case {
                case_id: "roll",
                params: &rp,
                obs: obs(&truth, 100.0),
            }],
        },
        Recalibration {
            effect: Effect::Cohesion,
            cases: vec![Case {
                case_id: "coh",
                params: &cp,
                obs: obs(&near, 100.0),
            }],
        },
    ];
    let best = Case {
        case_id: "best",
        params: &s.best_params,
        obs: obs(&s.w.best, 100.0),
    };
    let attribution = run(&s.measured, &s.w);
    assert_eq!(attribution.candidates[0].effect, Effect::RollingResistance);
    let m = obs(&s.measured, 100.0);
    conclude(&layout, &m, &best, &before, attribution, &recal, ALPHA).unwrap()
}

#[test]
fn a_chance_lead_keeps_the_screen_leader_and_a_clear_one_overturns_it() {
    let tie = contest(0.01);
    assert_eq!(tie.attribution.effect, Effect::RollingResistance);
    assert!(
        tie.conclusion.contains("cohesion left")
            && tie.conclusion.ends_with("the screen's leader stands."),
        "{}",
        tie.conclusion
    );
    let clear = contest(0.5);
    assert_eq!(clear.attribution.effect, Effect::Cohesion);
    assert_eq!(clear.parameter.unwrap().param, "surface_energy_j_m2");
    assert!(clear
        .conclusion
        .ends_with("Recalibrated 2 contenders; it left the least χ²."));
}

#[test]
fn a_best_case_within_noise_concludes_none_without_recalibrating() {
    let s = Setup {
        measured: noisy(paper, SE, 13),
        ..setup(13)
    };
    let layout = layout(&s, &[]);
    let before = residual(&s, &layout, &s.w.best);
    assert!(before.within_noise);
    let best = Case {
        case_id: "best",
        params: &s.best_params,
        obs: obs(&s.w.best, 100.0),
    };
    let mut attribution = run(&s.measured, &s.w);
    attribution.close_gate("the best case already fits within noise");
    let m = obs(&s.measured, 100.0);
    let report = conclude(&layout, &m, &best, &before, attribution, &[], ALPHA).unwrap();
    assert_eq!(report.attribution.effect, Effect::None);
    assert!(report.parameter.is_none() && report.after.is_none());
    assert!(
        report
            .conclusion
            .starts_with("none: the best case already fits within noise (χ²/dof"),
        "{}",
        report.conclusion
    );
}
