//! The attribution on synthetic fields whose answer is known: the measured field is the best
//! case plus a known multiple of one candidate's response plus Gaussian noise of the stated
//! size, so the right candidate, its parameter and the χ² statistics follow analytically.
#![allow(clippy::unwrap_used)]

use diagnose::residual::chi2_sf;
use diagnose::{Effect, Layout, Residual};
use profile::{Bin, Profile};

use crate::world::*;

#[test]
fn chi2_tail_matches_tables() {
    // χ²₁ at 3.841 is the 5 % point, χ²₁₀ at 23.209 the 1 % point.
    assert!((chi2_sf(3.841, 1.0) - 0.05).abs() < 1e-3);
    assert!((chi2_sf(23.209, 10.0) - 0.01).abs() < 1e-4);
    assert_eq!(chi2_sf(0.0, 5.0), 1.0);
}

#[test]
fn hidden_rolling_resistance_is_named_with_its_parameter() {
    let w = world();
    // μr = 0.1 hidden, a little friction offset too, and noise of the stated size.
    let measured = noisy(
        |r, t| paper(r, t) + 0.1 * rolling_shape(r, t) + 0.03 * friction_shape(r, t),
        0.07,
        1,
    );
    let a = run(&measured, &w);
    assert_eq!(a.effect, Effect::RollingResistance, "{:#?}", a.candidates);
    let top = &a.candidates[0];
    assert!(top.significant && top.delta_bic < 0.0);
    // The best case's probes carry model noise of 0.05 on 0.07 of measurement noise: the
    // estimate is within a few per cent of 0.1.
    assert!(
        (top.estimate - 0.1).abs() < 0.01,
        "estimate {}",
        top.estimate
    );
    assert!(top.explained_fraction > 0.9, "{}", top.explained_fraction);
    assert!(!a.candidates[1..]
        .iter()
        .any(|c| c.significant && c.delta_bic < top.delta_bic));
}

#[test]
fn hidden_cohesion_is_told_apart_from_rolling_resistance() {
    let w = world();
    let measured = noisy(|r, t| paper(r, t) + 0.03 * cohesion_shape(r, t), 0.07, 2);
    let a = run(&measured, &w);
    assert_eq!(a.effect, Effect::Cohesion, "{:#?}", a.candidates);
    assert!((a.candidates[0].estimate - 0.03).abs() < 0.003);
}

#[test]
fn pure_friction_offset_or_noise_names_nothing() {
    let w = world();
    // A friction offset the grid's direction explains, plus noise: no candidate is needed.
    let measured = noisy(|r, t| paper(r, t) + 0.05 * friction_shape(r, t), 0.07, 3);
    let a = run(&measured, &w);
    assert_eq!(a.effect, Effect::None, "{:#?}", a.candidates);
    assert!(a.chi2_friction_only < a.chi2_best);
    // Pure noise: the residual fits within it.
    let measured = noisy(paper, 0.07, 4);
    let layout = Layout::common(&measured, &[&w.best], (0.0, 100.0)).unwrap();
    let r = Residual::of(&layout, &obs(&measured, 100.0), &obs(&w.best, 100.0), 0.01).unwrap();
    assert!(r.within_noise, "χ² {} over {}", r.chi2_total, r.dof_total);
    // The noise is 0.07 and σ counts the best case's stated 0.05 too (this synthetic best
    // case has none in fact): E[χ²/dof] = 0.07² / (0.07² + 0.05²) = 0.662.
    let expect = 0.07f64.powi(2) / (0.07f64.powi(2) + 0.05f64.powi(2));
    assert!(
        (r.chi2_dof_vr - expect).abs() < 0.15,
        "{} vs {expect}",
        r.chi2_dof_vr
    );
    // The paper-terms residual of identical fields is zero to fit precision.
    let r = Residual::of(&layout, &obs(&w.best, 100.0), &obs(&w.best, 100.0), 0.01).unwrap();
    assert!(r.paper.d_a0.unwrap().abs() < 1e-6 && r.paper.d_b1.unwrap().abs() < 1e-9);
}

#[test]
fn a_measurement_without_errors_is_refused() {
    let w = world();
    let bins: Vec<Bin> = w
        .best
        .bins()
        .iter()
        .map(|b| Bin::new(b.r_cm, b.theta_deg, b.vr_cm_s))
        .collect();
    let bare = Profile::new(bins, THETA_W).unwrap();
    let e = Layout::common(&bare, &[&w.best], (0.0, 100.0)).unwrap_err();
    assert!(e.to_string().contains("vr_se_cm_s"), "{e}");
    let e = Layout::common(&w.best, &[&w.best], (50.0, 60.0)).unwrap_err();
    assert!(e.to_string().contains("share no bin"), "{e}");
}

/// Every run — measurement, best case, friction neighbour, probes — carries its own sampling
/// noise of the stated size. The best case's noise is then in the residual and in every
/// signature; a plain regression would find it "explained" by any probe. The family fit must
/// keep Δχ² at its χ²₁ null: mean about 1, and almost never significant.
#[test]
fn shared_best_case_noise_is_not_an_effect() {
    let se = 0.05;
    let mut total = 0.0;
    let mut rows = 0;
    let mut significant = 0;
    for seed in 0..20u64 {
        let s = 100 * seed;
        let measured = noisy(paper, se, s + 1);
        let w = World {
            best: noisy(paper, se, s + 2),
            friction: noisy(|r, t| paper(r, t) + 0.1 * friction_shape(r, t), se, s + 3),
            roll: noisy(|r, t| paper(r, t) + 0.15 * rolling_shape(r, t), se, s + 4),
            coh: noisy(|r, t| paper(r, t) + 0.02 * cohesion_shape(r, t), se, s + 5),
            poly: noisy(
                |r, t| paper(r, t) + 0.5 * (r - 3.5).cos() * (t / THETA_W),
                se,
                s + 6,
            ),
        };
        let a = run(&measured, &w);
        assert_eq!(a.effect, Effect::None, "seed {seed}: {:#?}", a.candidates);
        for c in &a.candidates {
            total += c.delta_chi2;
            rows += 1;
            significant += usize::from(c.significant);
        }
    }
    let mean = total / rows as f64;
    assert!(mean < 2.0, "mean Δχ² under no effect {mean} (χ²₁: 1)");
    assert_eq!(significant, 0);
}

/// With the gate closed (the best case already fits within noise) nothing is called
/// significant, the answer is `none`, and the scores stay with their reason.
#[test]
fn a_closed_gate_calls_nothing_significant() {
    let w = world();
    let measured = noisy(|r, t| paper(r, t) + 0.1 * rolling_shape(r, t), 0.07, 1);
    let mut a = run(&measured, &w);
    assert!(a.candidates.iter().any(|c| c.significant));
    let scores: Vec<f64> = a.candidates.iter().map(|c| c.delta_chi2).collect();
    a.close_gate("the best case already fits within noise");
    assert_eq!(a.effect, Effect::None);
    assert!(a.candidates.iter().all(|c| !c.significant));
    assert_eq!(
        a.candidates
            .iter()
            .map(|c| c.delta_chi2)
            .collect::<Vec<_>>(),
        scores
    );
    assert!(a.candidates[0].why.starts_with("not tested: the best case"));
}
