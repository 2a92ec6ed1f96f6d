//! Synthetic worlds whose answer is known: the paper's field (eqs 4.1–4.3 with the published
//! constants) as the best case, candidate responses of known shape, and measured fields made
//! of them plus Gaussian noise of a stated size.
#![allow(clippy::unwrap_used)]

use diagnose::{attribute, candidate, Attribution, Direction, Effect, Layout, Observation, Probe};
use profile::{Bin, Profile};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

pub const THETA_W: f64 = 20.0;

/// The paper's field, eq 4.1–4.3 with the published constants.
pub fn paper(r: f64, th: f64) -> f64 {
    (214.0 / r + 2.4) * (1.0 - (0.23 + 0.03 * r) * (th / THETA_W).powi(2))
}

/// Response shapes of the two candidates (per unit parameter): rolling resistance slows the
/// whole field; cohesion slows the wall region more than the centre.
pub fn rolling_shape(r: f64, th: f64) -> f64 {
    -0.4 * paper(r, th)
}
pub fn cohesion_shape(r: f64, th: f64) -> f64 {
    -20.0 * paper(r, th) * (th / THETA_W).powi(2) * (r / 5.0)
}
/// Friction direction (per unit μp): also a slowdown, more at the walls.
pub fn friction_shape(r: f64, th: f64) -> f64 {
    -0.2 * paper(r, th) * (0.5 + (th / THETA_W).powi(2))
}

pub fn field(f: impl Fn(f64, f64) -> f64, se: f64) -> Profile {
    let mut bins = Vec::new();
    for i in 0..12 {
        let r = 3.0 + 0.2 * i as f64;
        for k in 0..10 {
            let th = 1.0 + 2.0 * k as f64;
            bins.push(Bin::new(r, th, f(r, th)).with_vr_se(se));
        }
    }
    Profile::new(bins, THETA_W).unwrap()
}

pub fn obs(p: &Profile, mdot: f64) -> Observation<'_> {
    Observation {
        profile: p,
        mass_flow_g_s: mdot,
        mass_flow_se_g_s: 1.0,
    }
}

pub struct World {
    pub best: Profile,
    pub friction: Profile,
    pub roll: Profile,
    pub coh: Profile,
    pub poly: Profile,
}

/// The best case and its probes, each with a small model error.
pub fn world() -> World {
    let se = 0.05;
    World {
        best: field(paper, se),
        friction: field(|r, t| paper(r, t) + 0.1 * friction_shape(r, t), se),
        roll: field(|r, t| paper(r, t) + 0.15 * rolling_shape(r, t), se),
        coh: field(|r, t| paper(r, t) + 0.02 * cohesion_shape(r, t), se),
        // Polydispersity: a response of its own shape (a bulge at mid-radius).
        poly: field(
            |r, t| paper(r, t) + 0.5 * (r - 3.5).cos() * (t / THETA_W),
            se,
        ),
    }
}

pub fn noisy(f: impl Fn(f64, f64) -> f64, se: f64, seed: u64) -> Profile {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let n = Normal::new(0.0, 1.0).unwrap();
    let mut bins = Vec::new();
    for b in field(&f, se).bins() {
        bins.push(
            Bin::new(b.r_cm, b.theta_deg, b.vr_cm_s + se * n.sample(&mut rng)).with_vr_se(se),
        );
    }
    Profile::new(bins, THETA_W).unwrap()
}

/// A probe of `e` from `base` to `v` whose run gave `p`.
pub fn probe(e: Effect, base: f64, v: f64, p: &Profile) -> Probe<'_> {
    Probe {
        candidate: candidate(e).unwrap(),
        base_value: base,
        probe_value: v,
        obs: obs(p, 100.0),
    }
}

/// The screen of `measured` against the world's best case, friction direction and probes.
pub fn run(measured: &Profile, w: &World) -> Attribution {
    let layout = Layout::common(
        measured,
        &[&w.best, &w.friction, &w.roll, &w.coh, &w.poly],
        (0.0, 100.0),
    )
    .unwrap();
    let probes = [
        probe(Effect::RollingResistance, 0.0, 0.15, &w.roll),
        probe(Effect::Cohesion, 0.0, 0.02, &w.coh),
        probe(Effect::Polydispersity, 0.17, 0.32, &w.poly),
    ];
    let friction = [Direction {
        param: "mu_p",
        delta: 0.1,
        obs: obs(&w.friction, 100.0),
    }];
    attribute(
        &layout,
        &obs(measured, 100.0),
        &obs(&w.best, 100.0),
        &friction,
        &probes,
        0.01,
    )
    .unwrap()
}
