//! The hopper on the DEM: spec validation, beds, and discharges of the `smoke` preset checked
//! against the paper's trends (section 4.5: ṁ falls as μg rises; without glass walls the
//! flow is faster).
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use hopper::bed::Bed;
use hopper::{Case, CaseSpec, Preset, RunOptions, RunResult};
use serde_json::{json, Map, Value};

/// Beds shared by the tests of this file (settled once per bed key).
fn bed_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("beds");
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn spec(over: Value) -> CaseSpec {
    let m: Map<String, Value> = over.as_object().unwrap().clone();
    CaseSpec::from_overrides(Preset::Smoke, &m).unwrap()
}

fn run(s: &CaseSpec, threads: usize) -> RunResult {
    hopper::run_case(
        s,
        RunOptions {
            threads,
            bed_dir: Some(bed_dir()),
            progress: None,
            cancel: None,
            snapshots: None,
        },
    )
    .unwrap()
}

fn err_of(over: Value) -> String {
    let m: Map<String, Value> = over.as_object().unwrap().clone();
    CaseSpec::from_overrides(Preset::Smoke, &m)
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_specs_name_the_field() {
    for (over, field) in [
        (json!({"mu_p": -0.1}), "mu_p:"),
        (json!({"mu_g": "lots"}), "mu_g:"),
        (json!({"rho_kg_m3": 0.0}), "rho_kg_m3:"),
        (json!({"dt_s": 1e-4}), "dt_s:"),
        (json!({"d0_cm": 0.1}), "d0_cm:"),
        (json!({"b_cm": 0.2}), "b_cm:"),
        (json!({"fill_height_cm": 9.0}), "fill_height_cm:"),
        (json!({"theta_w_deg": 95.0}), "theta_w_deg:"),
        (json!({"no_such_key": 1}), "no_such_key:"),
        (json!({"grit": 7}), "grit:"),
        (json!({"e": 1.5}), "e:"),
        (json!({"preset": "huge"}), "preset:"),
    ] {
        let e = err_of(over.clone());
        assert!(e.starts_with(field), "{over}: {e}");
    }
    // The recycling (issue 14): a bead taken out while it may touch the orifice's beads, or a
    // feed that would enter inside the bed, is refused with the keys named.
    let e = err_of(json!({"exit_depth_cm": 0.2}));
    assert!(
        e.starts_with("exit_depth_cm:") && e.contains("touching"),
        "{e}"
    );
    let e = err_of(json!({"height_cm": 3.5}));
    assert!(
        e.starts_with("height_cm:") && e.contains("fill_height_cm = 3.3"),
        "{e}"
    );
    // A dt above a tenth of the collision time says so.
    let e = err_of(json!({"dt_s": 1e-4}));
    assert!(e.contains("1/10 of the binary collision time"), "{e}");
}

/// Issue 16: no request can make a worker run out of memory or compute for days. Every
/// preset is well inside the bounds; each bound is named when crossed.
#[test]
fn specs_beyond_the_work_budget_are_refused_and_presets_are_inside_it() {
    for p in Preset::ALL {
        CaseSpec::from_overrides(p, &Map::new()).unwrap();
    }
    for (over, field, says) in [
        (
            json!({"height_cm": 250.0, "fill_height_cm": 4.0}),
            "height_cm:",
            "exceeds the limit of 200",
        ),
        (
            json!({"height_cm": 190.0, "fill_height_cm": 180.0}),
            "fill_height_cm:",
            "bead count",
        ),
        (json!({"measure_s": 1000.0}), "measure_s:", "simulated time"),
        (
            json!({"sample_interval_s": 1e-7, "measure_s": 1.0}),
            "sample_interval_s:",
            "field samples",
        ),
        (
            json!({"massflow_bin_s": 1e-7, "measure_s": 1.0}),
            "massflow_bin_s:",
            "mass-flow bins",
        ),
    ] {
        let e = err_of(over.clone());
        assert!(e.starts_with(field) && e.contains(says), "{over}: {e}");
    }
}

#[test]
fn presets_follow_the_issue() {
    let q = Preset::Quick.spec();
    let d = Case::new(q.clone()).unwrap().derived();
    // Collision time 5e-4 s, dt = 1e-5 s (1/50), kn ≈ 164.5 N/m for two mean GS1.5 beads.
    assert_eq!(d.dt, 1e-5);
    assert!((d.kn - 164.5).abs() < 0.5, "kn = {}", d.kn);
    assert_eq!((q.mu_g, q.mu_p, q.mu_w), (0.15, 0.4, 0.4));
    let p = Preset::Paper.spec();
    assert_eq!(Case::new(p.clone()).unwrap().derived().dt, 1.2e-6);
    assert_eq!(p.height_cm, 38.5);
    for preset in Preset::ALL {
        let s = preset.spec();
        Case::new(s).unwrap();
        let (lo, hi) = preset.resolved_r_cm();
        assert!(lo < hi);
    }
}

#[test]
fn smoke_fill_is_small_and_the_bed_round_trips() {
    let case = Case::new(Preset::Smoke.spec()).unwrap();
    let s = case.spec();
    let p = hopper::bed::fresh_fill(&case).unwrap();
    assert!(p.len() <= 2000 && p.len() > 1000, "{} particles", p.len());
    // Non-overlapping insertion.
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = (p.pos[i] - p.pos[j]).norm();
            assert!(
                d >= p.radius[i] + p.radius[j] - 1e-12,
                "{i} and {j} overlap"
            );
        }
    }
    let mut o = RunOptions {
        threads: 2,
        bed_dir: Some(bed_dir()),
        progress: None,
        cancel: None,
        snapshots: None,
    };
    let bed = hopper::run::obtain_bed(&case, &mut o).unwrap();
    assert_eq!(bed.key, s.bed_key());
    // Settled: the bed sits near the target fill height.
    assert!(
        (bed.settled_height_cm - s.fill_height_cm).abs() < 0.5,
        "{}",
        bed.settled_height_cm
    );
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("bed.json");
    bed.save(&path).unwrap();
    assert_eq!(Bed::load(&path).unwrap(), bed);
    std::fs::write(&path, "{\"format\": 1}").unwrap();
    let e = Bed::load(&path).unwrap_err().to_string();
    assert!(e.contains("bed.json"), "{e}");
}

#[test]
fn smoke_discharge_is_steady_and_slows_with_glass_friction() {
    let lo = run(&spec(json!({"mu_g": 0.10})), 2);
    let hi = run(&spec(json!({"mu_g": 0.30})), 2);
    for r in [&lo, &hi] {
        assert!(r.mass_flow.steady, "unsteady: {:?}", r.mass_flow);
        assert!(!r.reentry.blocked, "{:?}", r.reentry);
        // The re-entry check sees the free surface where the rain lands (the bed's top, a
        // little above the fill height as the flowing bed dilates), not the top of the walls,
        // and every recycled bead found a free place.
        let fill = r.spec.fill_height_cm;
        assert!(
            r.reentry.free_surface_mean_cm > fill - 0.3
                && r.reentry.free_surface_mean_cm < fill + 0.6,
            "{:?}",
            r.reentry
        );
        assert!(r.reentry.top_clearance_cm > 0.5, "{:?}", r.reentry);
        assert!(
            r.reentry.recycled > 1000 && r.reentry.raised_fraction == 0.0,
            "{:?}",
            r.reentry
        );
        assert!(
            r.mass_flow_se_g_s < 0.03 * r.mass_flow_g_s,
            "{:?}",
            r.mass_flow
        );
        assert!(r.max_overlap_over_d < 0.1);
        assert!(!r.profile.is_empty() && !r.profile_bulk.is_empty());
    }
    // The paper's strongest effect: ṁ falls as μg rises.
    assert!(
        hi.mass_flow_g_s < lo.mass_flow_g_s - 3.0 * (lo.mass_flow_se_g_s + hi.mass_flow_se_g_s),
        "ṁ(μg=0.1) = {} ± {}, ṁ(μg=0.3) = {} ± {}",
        lo.mass_flow_g_s,
        lo.mass_flow_se_g_s,
        hi.mass_flow_g_s,
        hi.mass_flow_se_g_s
    );
    // v_r is largest on the centreline and falls towards the wall (eq 4.1 with F > 0), and
    // the profile CSV is in the reference format.
    let r_mid = 3.15;
    let row: Vec<_> = lo
        .profile
        .iter()
        .filter(|b| (b.r_cm - r_mid).abs() < 0.1)
        .collect();
    assert!(row.len() >= 5);
    assert!(row.first().unwrap().vr_cm_s > row.last().unwrap().vr_cm_s);
    let csv = lo.profile_csv();
    assert!(csv.starts_with("r_cm,theta_deg,vr_cm_s,vr_se_cm_s,vtheta_cm_s,vtheta_se_cm_s"));
    assert_eq!(csv.lines().count(), lo.profile.len() + 1);
    // The analysis library reads it (area fractions within [0, 1], ≥ 3 angles per radius) and
    // the paper's fit describes it: v_r0 falls with r (a0 > 0) and 0 < F < 1 on smooth walls.
    let (r_lo, r_hi) = Preset::Smoke.resolved_r_cm();
    let prof = profile::Profile::from_csv_str(&csv, 20.0)
        .unwrap()
        .restrict_r(Some(r_lo), Some(r_hi))
        .unwrap();
    let fit = profile::fit::fit_two_stage(&prof, &profile::FitOptions::default()).unwrap();
    assert!(fit.a0 > 0.0, "a0 = {}", fit.a0);
    let f_mid = fit.b0 + fit.b1 * r_mid;
    assert!(f_mid > 0.0 && f_mid < 1.0, "F({r_mid}) = {f_mid}");
    // (Away from the sidewall: within a bead radius of it no centre can sit.)
    for b in lo
        .profile
        .iter()
        .filter(|b| b.r_cm >= r_lo && b.r_cm <= r_hi && b.theta_deg < 15.0)
    {
        assert!(
            b.phi > 0.3 && b.phi <= 1.0,
            "φ = {} at r = {}",
            b.phi,
            b.r_cm
        );
    }
}

/// The re-entry verdict: a surface within a diameter of the re-insertion height, a crowd
/// at the top or an oscillating ṁ blocks; a clear fall does not.
#[test]
fn reentry_is_blocked_only_when_the_feed_lands_at_the_top() {
    use hopper::run::Reentry;
    let d = 1.86e-3;
    assert!(!Reentry::blocks(0.01, d, 0.0, false));
    assert!(
        Reentry::blocks(0.5 * d, d, 0.0, false),
        "surface at the top"
    );
    assert!(
        Reentry::blocks(-0.002, d, 0.0, false),
        "surface above the top"
    );
    assert!(Reentry::blocks(0.01, d, 0.02, false), "a crowd at the top");
    assert!(Reentry::blocks(0.01, d, 0.0, true), "ṁ oscillates");
}

#[test]
fn same_case_same_numbers_on_one_and_two_threads() {
    let s = spec(json!({"warmup_s": 0.05, "measure_s": 0.06}));
    let a = run(&s, 1);
    let b = run(&s, 2);
    assert_eq!(a.mass_flow_g_s.to_bits(), b.mass_flow_g_s.to_bits());
    assert_eq!(a.mass_flow_series, b.mass_flow_series);
    assert_eq!(a.profile, b.profile);
    assert_eq!(
        a.max_overlap_over_d.to_bits(),
        b.max_overlap_over_d.to_bits()
    );
}

/// Without front and back walls the glass friction is gone and the flow is faster (the
/// paper: 306 against 229 g/s).
#[test]
fn no_glass_walls_flow_faster() {
    let short = json!({"warmup_s": 0.2, "measure_s": 0.3});
    let mut with = short.clone();
    with["mu_g"] = json!(0.3);
    let mut without = short.clone();
    without["front_back_walls"] = json!(false);
    let a = run(&spec(with), 2);
    let b = run(&spec(without), 2);
    assert!(
        b.mass_flow_g_s > 1.1 * a.mass_flow_g_s,
        "{} vs {}",
        b.mass_flow_g_s,
        a.mass_flow_g_s
    );
}

/// Rough sidewalls: a layer of fixed grit on each sidewall slows the beads beside it.
#[test]
fn grit_sidewalls_slow_the_wall_layer() {
    let short = json!({"warmup_s": 0.2, "measure_s": 0.3});
    let mut rough = short.clone();
    rough["grit"] = json!(60);
    let smooth = run(&spec(short.clone()), 2);
    let r = run(&spec(rough), 2);
    assert!(r.fixed_particles > 1000, "{} grit", r.fixed_particles);
    assert_eq!(smooth.fixed_particles, 0);
    // Near-wall bins (θ = 19°): slower against grit.
    let near = |res: &RunResult| {
        let v: Vec<f64> = res
            .profile
            .iter()
            .filter(|b| b.theta_deg > 18.0)
            .map(|b| b.vr_cm_s)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    assert!(
        near(&r) < near(&smooth),
        "{} vs {}",
        near(&r),
        near(&smooth)
    );
}

/// A run stops at its next check once `cancel` is set (a worker whose lease was lost).
#[test]
fn a_cancelled_run_stops_early() {
    let s = spec(json!({}));
    let flag = std::sync::atomic::AtomicBool::new(true);
    let t0 = std::time::Instant::now();
    let err = hopper::run_case(
        &s,
        RunOptions {
            threads: 1,
            bed_dir: Some(bed_dir()),
            progress: None,
            cancel: Some(&flag),
            snapshots: None,
        },
    )
    .unwrap_err();
    match err {
        hopper::Error::Cancelled { sim_time_s } => {
            assert!(sim_time_s < 0.05, "ran to {sim_time_s} s")
        }
        other => panic!("expected Cancelled, got {other}"),
    }
    // Bed settling (cached after the first test) aside, it returns at once.
    assert!(t0.elapsed().as_secs_f64() < 60.0);
}

fn bench(timing: hopper::bench::Timing) -> hopper::Result<Vec<hopper::bench::BenchLine>> {
    hopper::bench::bench(
        &spec(json!({})),
        0.01,
        100,
        &[1, 2],
        dem::Listing::Fastest,
        timing,
        RunOptions {
            threads: 2,
            bed_dir: Some(bed_dir()),
            progress: None,
            cancel: None,
            snapshots: None,
        },
    )
}

/// Taking turns, each thread count is still timed over all of its steps, on one flow that
/// goes on from turn to turn (a turn is 30 timed steps after 20 untimed ones), and each line
/// says what it gained over one thread.
#[test]
fn interleaved_bench_times_every_count_over_all_its_steps() {
    use hopper::bench::Timing;
    let dt = hopper::Case::new(spec(json!({}))).unwrap().derived().dt;
    let lines = bench(Timing::Interleaved(30)).unwrap();
    assert_eq!(lines.len(), 2);
    for l in &lines {
        assert_eq!(l.steps, 100, "{} threads", l.threads);
        assert_eq!(l.interleave_steps, Some(30));
        assert!(l.particle_steps_per_s > 0.0 && l.wall_s > 0.0);
    }
    assert_eq!(lines[0].speedup_vs_1_thread, Some(1.0));
    let gain = lines[1].speedup_vs_1_thread.unwrap();
    let rates = lines[1].particle_steps_per_s / lines[0].particle_steps_per_s;
    assert!((gain - rates).abs() < 1e-12 * rates, "{gain} vs {rates}");
    // The two-thread count's first turn begins one turn and one warm-up after the other's.
    let lag = lines[1].flow_time_before_timing_s - lines[0].flow_time_before_timing_s;
    assert!((lag - 50.0 * dt).abs() < 1e-9, "lag {lag} s, dt {dt} s");

    let in_turn = bench(Timing::InTurn).unwrap();
    assert!(in_turn.iter().all(|l| l.steps == 100
        && l.interleave_steps.is_none()
        && l.speedup_vs_1_thread.is_none()));
    let err = bench(Timing::Interleaved(0)).unwrap_err().to_string();
    assert!(err.contains("interleave"), "{err}");
}
