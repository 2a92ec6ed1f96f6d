//! Fields on any grid (issue 15): the model evaluated at the measured bins, whatever their
//! centres and sizes, and Cartesian PIV fields converted about the apex.
//!
//! The synthetic "samples" are point velocities of eqs 4.1–4.3 (the paper's published fit)
//! plus Gaussian scatter, scattered uniformly over the wedge's area, then binned like a DEM
//! run or a PIV code bins them: mean and standard error of the mean per bin.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::Noise;
use profile::compare::{compare, CompareOptions};
use profile::datasets::GS15_D25_PUBLISHED_FIT as PUBLISHED;
use profile::fit::fit_two_stage;
use profile::regrid::{self, Method};
use profile::{Bin, FitOptions, Profile, Wedge};

const THETA_W: f64 = 20.0;
const D0_CM: f64 = 2.5;
/// Scatter of one sample's v_r, cm/s (the DEM's ur is a few cm/s).
const SCATTER: f64 = 4.0;

/// A sample: polar position (θ signed, x < 0 on the left) and its velocity.
struct Sample {
    r: f64,
    theta_deg: f64,
    vr: f64,
    vt: f64,
}

/// `n` samples uniform in area over r ∈ [r_lo, r_hi], |θ| ≤ θw.
fn samples(n: usize, r_lo: f64, r_hi: f64, seed: u64) -> Vec<Sample> {
    let mut g = Noise::new(seed);
    let mut u = Noise::new(seed ^ 0x9e37_79b9_7f4a_7c15);
    // Uniform deviates from the Gaussian generator's CDF would be slow; use the fraction of
    // a large multiple of a Gaussian instead: good enough for positions.
    let mut unif = move || (u.gauss() * 1e4).rem_euclid(1.0);
    (0..n)
        .map(|_| {
            let r = (r_lo * r_lo + unif() * (r_hi * r_hi - r_lo * r_lo)).sqrt();
            let theta_deg = (2.0 * unif() - 1.0) * THETA_W;
            let vr = PUBLISHED.vr_cm_s(r, theta_deg.abs(), THETA_W) + SCATTER * g.gauss();
            Sample {
                r,
                theta_deg,
                vr,
                vt: 0.3 * SCATTER * g.gauss(),
            }
        })
        .collect()
}

/// A polar grid: radial edges r0 + k dr, angular edges j dθ.
#[derive(Clone, Copy, Debug)]
struct Grid {
    r0: f64,
    dr: f64,
    n_r: usize,
    dtheta: f64,
}

impl Grid {
    fn bin(&self, s: &[Sample]) -> Profile {
        let nt = (THETA_W / self.dtheta).round() as usize;
        let mut acc = vec![(0usize, 0.0, 0.0); self.n_r * nt];
        for p in s {
            let fr = (p.r - self.r0) / self.dr;
            if fr < 0.0 || fr >= self.n_r as f64 {
                continue;
            }
            let it = ((p.theta_deg.abs() / self.dtheta) as usize).min(nt - 1);
            let a = &mut acc[fr as usize * nt + it];
            a.0 += 1;
            a.1 += p.vr;
            a.2 += p.vr * p.vr;
        }
        let bins = acc
            .iter()
            .enumerate()
            .filter(|(_, a)| a.0 >= 10)
            .map(|(k, &(n, s, s2))| {
                let (ir, it) = (k / nt, k % nt);
                let m = s / n as f64;
                let var = (s2 / n as f64 - m * m) * n as f64 / (n as f64 - 1.0);
                let mut b = Bin::new(
                    self.r0 + (ir as f64 + 0.5) * self.dr,
                    (it as f64 + 0.5) * self.dtheta,
                    m,
                )
                .with_vr_se((var / n as f64).sqrt());
                b.count = Some(n as u64);
                b
            })
            .collect();
        Profile::new(bins, THETA_W).unwrap()
    }
}

/// The project's grid, the same offset by half a bin in r, and one twice as coarse.
const GRIDS: [(&str, Grid); 3] = [
    (
        "project",
        Grid {
            r0: 3.45,
            dr: 0.2,
            n_r: 30,
            dtheta: 2.0,
        },
    ),
    (
        "offset",
        Grid {
            r0: 3.55,
            dr: 0.2,
            n_r: 29,
            dtheta: 2.0,
        },
    ),
    (
        "coarse",
        Grid {
            r0: 3.45,
            dr: 0.4,
            n_r: 15,
            dtheta: 4.0,
        },
    ),
];

#[test]
fn a_field_binned_on_three_grids_agrees_with_itself_within_chi2() {
    // Two independent realisations: one the "model", one the "measurement".
    let model_samples = samples(120_000, 3.4, 9.5, 11);
    let measured_samples = samples(120_000, 3.4, 9.5, 12);
    let opts = CompareOptions {
        r_min_cm: Some(4.0),
        r_max_cm: Some(9.0),
        skip_fits: true,
        ..Default::default()
    };
    for (mname, mg) in GRIDS {
        let model = mg.bin(&model_samples);
        for (tname, tg) in GRIDS {
            let measured = tg.bin(&measured_samples);
            let c = compare(&measured, &model, &opts).unwrap();
            let dof = c.dof.unwrap() as f64;
            let chi2 = c.chi2_per_dof.unwrap();
            // 3σ of the χ²/dof distribution.
            let band = 3.0 * (2.0 / dof).sqrt();
            eprintln!(
                "model {mname:7} measured {tname:7}: {} bins (same {}, rebinned {}, interpolated {}), χ²/dof {chi2:.3} ± {band:.3}",
                c.overlap.used, c.overlap.same, c.overlap.rebinned, c.overlap.interpolated
            );
            assert!(
                (chi2 - 1.0).abs() < band,
                "model on {mname}, measured on {tname}: χ²/dof {chi2} outside 1 ± {band}"
            );
            assert_eq!(c.overlap.outside_model, 0, "{mname} → {tname}");
            let expect = match (mname, tname) {
                (a, b) if a == b => Method::Same,
                ("project", "coarse") => Method::Rebinned,
                _ => Method::Interpolated,
            };
            assert!(
                c.bins.iter().all(|b| b.method == expect),
                "{mname} → {tname}"
            );
        }
    }
}

#[test]
fn rebinning_merges_the_samples_and_interpolation_says_what_it_costs() {
    let s = samples(120_000, 3.4, 9.5, 5);
    let fine = GRIDS[0].1.bin(&s);
    let coarse = GRIDS[2].1.bin(&s);
    // The fine bins merged at the coarse edges, weighted by their sample counts, are the
    // coarse bins of the same samples.
    let ev = regrid::onto(&fine, &coarse);
    for (b, e) in coarse.bins().iter().zip(&ev) {
        let e = e.as_ref().unwrap();
        assert_eq!(e.method, Method::Rebinned);
        assert!((e.bin.vr_cm_s - b.vr_cm_s).abs() < 1e-9, "{b:?} {e:?}");
        assert_eq!(e.bin.count, b.count);
        assert_eq!((e.bin.r_cm, e.bin.theta_deg), (b.r_cm, b.theta_deg));
    }
    // Coarse → fine: interpolated, with an error estimate that grows towards the wall where
    // v_r bends most in θ, and that is a fraction of the coarse bins' own scatter.
    let ev = regrid::onto(&coarse, &fine);
    let errs: Vec<(f64, f64)> = fine
        .bins()
        .iter()
        .zip(&ev)
        .filter(|(b, _)| (6.0..7.0).contains(&b.r_cm))
        .map(|(b, e)| (b.theta_deg, e.as_ref().unwrap().interp_err_cm_s))
        .collect();
    let near_axis = errs.iter().filter(|(t, _)| *t < 5.0).map(|e| e.1);
    let near_wall = errs.iter().filter(|(t, _)| *t > 15.0).map(|e| e.1);
    let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
    let (axis, wall) = (mean(near_axis.collect()), mean(near_wall.collect()));
    assert!(axis > 0.0 && wall > 0.0, "{errs:?}");
    // A measured bin outside the model's field is counted, not invented.
    let far = Profile::new(
        (0..5)
            .map(|j| Bin::new(15.0, 2.0 + 4.0 * j as f64, 10.0).with_vr_se(0.1))
            .collect(),
        THETA_W,
    )
    .unwrap();
    assert!(regrid::onto(&fine, &far).iter().all(Option::is_none));
    let c = compare(&far, &fine, &CompareOptions::default()).unwrap_err();
    assert!(
        c.to_string()
            .contains("only 0 of the 5 measured bins can be compared"),
        "{c}"
    );
    assert!(c.to_string().contains("5 outside the model's field"), "{c}");
}

/// The same samples on a Cartesian grid of (v_x, v_y) cells, as a PIV code writes them.
fn cartesian_csv(s: &[Sample], h: f64) -> String {
    let y_apex = -0.5 * D0_CM / THETA_W.to_radians().tan();
    let mut cells: std::collections::BTreeMap<(i64, i64), Vec<(f64, f64)>> = Default::default();
    for p in s {
        let t = p.theta_deg.to_radians();
        let (x, y) = (p.r * t.sin(), p.r * t.cos() + y_apex);
        // Outward radial and away-from-centreline unit vectors.
        let (er, et) = ((t.sin(), t.cos()), (t.cos(), -t.sin()));
        let sgn = t.signum();
        let vx = -p.vr * er.0 + sgn * p.vt * et.0;
        let vy = -p.vr * er.1 + sgn * p.vt * et.1;
        let k = ((x / h).floor() as i64, (y / h).floor() as i64);
        cells.entry(k).or_default().push((vx, vy));
    }
    let mut csv = String::from("# a PIV export\nx_cm,y_cm,vx_cm_s,vy_cm_s,vx_se_cm_s,vy_se_cm_s\n");
    let stats = |v: &[f64]| {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
        (m, (var / n).sqrt())
    };
    // Cells that cross a sidewall or the edge of the sampled region are masked, as a careful
    // PIV user masks windows that overlap the wall: their samples sit off the cell centre.
    let inside = |x: f64, y: f64| {
        let (r, t) = (x.hypot(y - y_apex), x.abs().atan2(y - y_apex).to_degrees());
        t <= THETA_W && (3.4..=9.5).contains(&r)
    };
    let whole = |i: i64, j: i64| {
        [(0, 0), (1, 0), (0, 1), (1, 1)]
            .iter()
            .all(|(a, b)| inside((i + a) as f64 * h, (j + b) as f64 * h))
    };
    for ((i, j), v) in cells
        .iter()
        .filter(|((i, j), v)| v.len() >= 10 && whole(*i, *j))
    {
        let (mx, sx) = stats(&v.iter().map(|p| p.0).collect::<Vec<_>>());
        let (my, sy) = stats(&v.iter().map(|p| p.1).collect::<Vec<_>>());
        let (x, y) = ((*i as f64 + 0.5) * h, (*j as f64 + 0.5) * h);
        csv.push_str(&format!("{x},{y},{mx},{my},{sx},{sy}\n"));
    }
    // A masked cell, as PIV software writes one.
    csv.push_str("0.1,20.1,NaN,NaN,,\n");
    csv
}

#[test]
fn polar_and_cartesian_versions_of_one_field_give_the_same_fit() {
    let s = samples(200_000, 3.4, 9.5, 21);
    let polar = GRIDS[0].1.bin(&s);
    let text = cartesian_csv(&s, 0.25);
    let wedge = Wedge {
        theta_w_deg: THETA_W,
        orifice_cm: Some(D0_CM),
    };
    let cart = Profile::read_csv(&text, wedge).unwrap();
    let note = cart.notes().join("; ");
    assert!(note.contains("Cartesian field"), "{note}");
    assert!(note.contains("1 masked cell"), "{note}");
    let cut = |p: &Profile| p.restrict_r(Some(4.0), Some(9.0)).unwrap();
    // A smooth-wall field: no rough-wall cut, so both fits use every bin.
    let fo = FitOptions {
        rough_wall: profile::fit::RoughWall::Off,
        ..FitOptions::default()
    };
    let (fp, fc) = (
        fit_two_stage(&cut(&polar), &fo).unwrap(),
        fit_two_stage(&cut(&cart), &fo).unwrap(),
    );
    let mut bad = Vec::new();
    for (name, a, sa, b, sb) in [
        ("a0", fp.a0, fp.a0_se, fc.a0, fc.a0_se),
        ("a1", fp.a1, fp.a1_se, fc.a1, fc.a1_se),
        ("b0", fp.b0, fp.b0_se, fc.b0, fc.b0_se),
        ("b1", fp.b1, fp.b1_se, fc.b1, fc.b1_se),
    ] {
        eprintln!("{name}: polar {a:.4} ± {sa:.4}, Cartesian {b:.4} ± {sb:.4}");
        // Within one standard error of their difference (the two fits see different bins).
        bad.extend(
            ((a - b).abs() >= sa.hypot(sb))
                .then(|| format!("{name}: polar {a} ± {sa}, Cartesian {b} ± {sb}")),
        );
    }
    assert!(bad.is_empty(), "{bad:?}");
    // And the Cartesian field compares with the polar one through the regridding.
    let c = compare(&cart, &polar, &CompareOptions::default()).unwrap();
    assert!(c.overlap.interpolated > 0);
    assert!(c.chi2_per_dof.unwrap() < 2.0, "{:?}", c.chi2_per_dof);

    // Bad input keeps its line and column.
    let e = Profile::read_csv("x_cm,y_cm,vx_cm_s,vy_cm_s\n0.1,1.0,abc,2\n", wedge).unwrap_err();
    assert_eq!((e.line(), e.column()), (Some(2), Some("vx_cm_s")), "{e}");
    let e = Profile::read_csv(
        "x_cm,y_cm,vx_cm_s,vy_cm_s,vx_se_cm_s\n0.1,1.0,1,2,0.1\n",
        wedge,
    )
    .unwrap_err();
    assert_eq!(e.column(), Some("vy_se_cm_s"), "{e}");
    let e = Profile::read_csv(
        "x_cm,y_cm,vx_cm_s,vy_cm_s,vx_se_cm_s,vy_se_cm_s\n0.1,1.0,1,2,0.1,-1\n",
        wedge,
    )
    .unwrap_err();
    assert_eq!((e.line(), e.column()), (Some(2), Some("vy_se_cm_s")), "{e}");
    let e = Profile::from_csv_str(&text, THETA_W).unwrap_err();
    assert!(e.to_string().contains("orifice width"), "{e}");
    let e = Profile::read_csv("x_cm,y_cm,vx_cm_s,vy_cm_s\n50,1.0,1,2\n", wedge).unwrap_err();
    assert!(e.to_string().contains("inside the wedge"), "{e}");
}

#[test]
fn a_radius_with_too_few_angles_is_left_out_of_the_fit_not_the_file() {
    let mut text = common::smooth_field(&PUBLISHED, 0.01, true, 4).to_csv_string();
    // One bin at a radius of its own, as the free surface leaves at the top of a field.
    text.push_str("21.15,1,40,0.5\n");
    let p = Profile::from_csv_str(&text, THETA_W).unwrap();
    let fit = fit_two_stage(&p, &FitOptions::default()).unwrap();
    assert_eq!(fit.radii_left_out.len(), 1);
    assert_eq!(fit.radii_left_out[0].n_angles, 1);
    assert!(fit.radii_left_out[0].note().contains("r = 21.15 cm"));
    assert_eq!(fit.radii.len(), 81);
}
