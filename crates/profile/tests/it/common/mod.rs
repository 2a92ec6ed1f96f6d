//! Helpers shared by the integration tests: a seeded Gaussian generator and synthetic fields
//! on the paper's grid.
#![allow(dead_code, clippy::unwrap_used)]

use profile::{Bin, FitConstants, Profile};

/// xorshift64 with Box–Muller: deterministic, dependency-free noise.
pub struct Noise(u64);

impl Noise {
    pub fn new(seed: u64) -> Self {
        Noise(seed.max(1))
    }
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    pub fn gauss(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// The paper's bins: r from `r0` in steps of `dr`, θ = 1°, 3°, …, 19°.
pub fn grid(r0: f64, dr: f64, n_r: usize) -> Vec<(f64, f64)> {
    (0..n_r)
        .flat_map(|i| (0..10).map(move |j| (r0 + dr * i as f64, 1.0 + 2.0 * j as f64)))
        .collect()
}

/// A smooth-wall field from eqs 4.1–4.3, with relative noise `rel` (and se = rel · v when
/// `with_se`).
pub fn smooth_field(c: &FitConstants, rel: f64, with_se: bool, seed: u64) -> Profile {
    let mut noise = Noise::new(seed);
    let bins = grid(3.95, 0.2, 81)
        .into_iter()
        .map(|(r, th)| {
            let v = c.vr_cm_s(r, th, 20.0);
            let se = rel * v;
            let b = Bin::new(r, th, v + se * noise.gauss());
            if with_se {
                b.with_vr_se(se)
            } else {
                b
            }
        })
        .collect();
    Profile::new(bins, 20.0).unwrap()
}

/// A rough-wall field: eq 4.1 where it is above `plateau_cm_s`, the plateau beyond; 1 %
/// noise with se = max(1 % v, 0.05 cm/s).
pub fn rough_field(c: &FitConstants, plateau_cm_s: f64, seed: u64) -> Profile {
    let mut noise = Noise::new(seed);
    let bins = grid(4.0, 0.5, 33)
        .into_iter()
        .map(|(r, th)| {
            let v = c.vr_cm_s(r, th, 20.0).max(plateau_cm_s);
            let se = (0.01 * v).max(0.05);
            Bin::new(r, th, v + se * noise.gauss()).with_vr_se(se)
        })
        .collect();
    Profile::new(bins, 20.0).unwrap()
}

pub fn shared_reference_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/reference/gs15-d25-smooth.csv")
}
