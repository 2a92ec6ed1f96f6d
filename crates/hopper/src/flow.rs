//! Warm start (issue 18, lever 1): the flowing state a case takes over, and the test that
//! decides when the case's own flow has become steady.
//!
//! A cold case opens the orifice under a bed at rest and spends its warm-up (a third of the
//! steps of `quick`) waiting for the discharge to become steady. The cases of a grid share one
//! bed, and their steady flows differ only by their friction, so the grid's centre is
//! discharged once ([`crate::spec::WarmStart`]: its friction and time are part of every
//! case's spec) and each case starts from that flowing state with its own friction. The state
//! is a file like the bed ([`FlowState`], keyed by [`flow_key`]), made once per grid under a
//! lock ([`crate::cache`]). What is carried over: every bead's position, velocity and angular
//! velocity. What is not: the tangential springs of the contacts (they build up again within
//! a few collision times, ~10⁻³ s, far inside the warm-up's floor) and the source's ṁ record.

use serde::{Deserialize, Serialize};

use dem::{Particles, System, Vec3};

use crate::case::Case;
use crate::error::{Error, Result};
use crate::spec::{CaseSpec, SIMULATOR_VERSION};

/// Format version of flowing-state files.
pub const FLOW_FORMAT: u32 = 1;

/// One bead of a flowing state, SI.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlowParticle {
    pub id: u32,
    pub x_m: [f64; 3],
    pub v_m_s: [f64; 3],
    pub omega_rad_s: [f64; 3],
    pub radius_m: f64,
    pub fixed: bool,
}

/// The state of a source discharge at its end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlowState {
    pub format: u32,
    pub key: String,
    pub bed_key: String,
    /// The source's friction and its time since the opening of the orifice.
    pub mu_g: f64,
    pub mu_p: f64,
    pub mu_w: f64,
    pub discharge_s: f64,
    pub steps: u64,
    /// The source's ṁ over the second half of its discharge (g/s): what the state flows at.
    pub mass_flow_g_s: f64,
    pub particles: Vec<FlowParticle>,
}

impl FlowState {
    /// The state of `sys` (in id order), the source discharge of `case` after `steps` steps.
    pub fn capture(case: &Case, sys: &System, steps: u64, mass_flow_g_s: f64) -> Result<Self> {
        let w = warm_start_of(case.spec())?;
        let p = &sys.p;
        let mut order: Vec<usize> = (0..p.len()).collect();
        order.sort_by_key(|&i| p.id[i]);
        let v3 = |v: Vec3| [v.x, v.y, v.z];
        Ok(FlowState {
            format: FLOW_FORMAT,
            key: flow_key(case.spec())?,
            bed_key: case.bed_key(),
            mu_g: w.mu_g,
            mu_p: w.mu_p,
            mu_w: w.mu_w,
            discharge_s: w.discharge_s,
            steps,
            mass_flow_g_s,
            particles: order
                .into_iter()
                .map(|i| FlowParticle {
                    id: p.id[i],
                    x_m: v3(p.pos[i]),
                    v_m_s: v3(p.vel[i]),
                    omega_rad_s: v3(p.omega[i]),
                    radius_m: p.radius[i],
                    fixed: p.is_fixed(i),
                })
                .collect(),
        })
    }

    /// The beads as DEM state with the spec's density, in id order (the ids the bed gave).
    pub fn to_particles(&self, rho: f64) -> Particles {
        let mut p = Particles::default();
        let v = |a: [f64; 3]| Vec3::new(a[0], a[1], a[2]);
        for b in &self.particles {
            if b.fixed {
                p.push_fixed(v(b.x_m), b.radius_m);
            } else {
                let i = p.push_sphere(v(b.x_m), b.radius_m, rho) as usize;
                p.vel[i] = v(b.v_m_s);
                p.omega[i] = v(b.omega_rad_s);
            }
        }
        p
    }

    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        crate::cache::save_json(self, path)
    }

    pub fn load(path: &std::path::Path) -> Result<Self> {
        let s: FlowState = crate::cache::load_json(path)?;
        if s.format != FLOW_FORMAT {
            return Err(Error::StateFile {
                path: path.display().to_string(),
                reason: format!("format {} (expected {FLOW_FORMAT})", s.format),
            });
        }
        Ok(s)
    }
}

fn warm_start_of(spec: &CaseSpec) -> Result<&crate::spec::WarmStart> {
    spec.warm_start
        .as_ref()
        .ok_or_else(|| Error::invalid("warm_start", "the case has no warm start"))
}

/// The source discharge of a warm-started spec: the same spec with the warm start's friction,
/// started cold. Its warm-up is the discharge's time (what the source runs); its measurement
/// (the spec's length, no targets) is unused: the source is not measured.
pub fn source_spec(spec: &CaseSpec) -> Result<CaseSpec> {
    let w = warm_start_of(spec)?;
    let mut s = spec.clone();
    s.mu_g = w.mu_g;
    s.mu_p = w.mu_p;
    s.mu_w = w.mu_w;
    s.warmup_s = w.discharge_s;
    s.warm_start = None;
    s.measure_targets = None;
    Ok(s)
}

/// The key of a flowing state: everything that shapes the source's trajectory — its spec
/// without the measurement's own settings (how long and how often the case measures, its
/// warm-up) — and the simulator version. Cases of one grid that differ only in friction share
/// it; a grid axis that is not friction (the seed, the orifice, μr) gives each value its own.
pub fn flow_key(spec: &CaseSpec) -> Result<String> {
    let src = source_spec(spec)?;
    let mut v = serde_json::to_value(&src).map_err(|e| Error::invalid("spec", e.to_string()))?;
    if let Some(m) = v.as_object_mut() {
        for k in ["measure_s", "sample_interval_s"] {
            m.remove(k);
        }
    }
    let text = format!("{SIMULATOR_VERSION}\nflow {FLOW_FORMAT}\n{v}");
    Ok(crate::hash_hex(&text)[..16].to_string())
}

/// The steadiness test of a warm start's ṁ(t), at a time `t = bins.len() × bin_s`: the mean
/// mass per bin over the last `window` bins and over the `window` before them, and their
/// difference in units of its standard error (each window's bin-to-bin scatter / √window,
/// added in quadrature). The flow is steady when `z ≤` [`STEADY_Z`]: no drift the bins can
/// resolve. Correlated bins make the SE an underestimate, which makes the test stricter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Steadiness {
    /// The later window's mean over the earlier's, less one.
    pub relative_change: f64,
    pub z: f64,
    pub steady: bool,
}

impl Steadiness {
    /// No answer (fewer complete bins than two windows): not steady. `z` is the largest
    /// double, not infinity, so that the result stays valid JSON.
    pub fn unknown() -> Self {
        Steadiness {
            relative_change: 0.0,
            z: f64::MAX,
            steady: false,
        }
    }
}

/// Largest |Δ|/SE between the two windows of [`steadiness`] that counts as steady.
pub const STEADY_Z: f64 = 2.0;

/// [`Steadiness`] of the last `2 window` bins of `bins` (None: fewer bins than that).
pub fn steadiness(bins: &[f64], window: usize) -> Option<Steadiness> {
    let w = window.max(1);
    if bins.len() < 2 * w {
        return None;
    }
    let n = bins.len();
    let (a, b) = (&bins[n - 2 * w..n - w], &bins[n - w..]);
    let stats = |x: &[f64]| {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        let var = if x.len() > 1 {
            x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64
        } else {
            0.0
        };
        (m, var / x.len() as f64)
    };
    let ((ma, va), (mb, vb)) = (stats(a), stats(b));
    let se = (va + vb).sqrt();
    let diff = (mb - ma).abs();
    // Without scatter, any difference is a drift (the largest double, not infinity: the
    // result stays valid JSON).
    let z = if se > 0.0 {
        diff / se
    } else if diff == 0.0 {
        0.0
    } else {
        f64::MAX
    };
    Some(Steadiness {
        relative_change: if ma > 0.0 { mb / ma - 1.0 } else { 0.0 },
        z,
        steady: z <= STEADY_Z,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{Preset, WarmStart};

    fn warm(mu_p: f64) -> CaseSpec {
        let mut s = Preset::Quick.spec();
        s.mu_p = mu_p;
        s.warm_start = Some(WarmStart::from_centre(&s, (0.10, 0.5, 0.5)));
        s
    }

    /// Cases that differ only in their own friction (or in how they measure) share their
    /// flowing state; another source friction or another seed does not.
    #[test]
    fn the_flow_key_is_the_sources() {
        let (a, b) = (warm(0.4), warm(0.6));
        assert_eq!(flow_key(&a).expect("key"), flow_key(&b).expect("key"));
        let mut c = warm(0.4);
        c.measure_s = 0.5;
        c.mu_g = 0.05;
        c.measure_targets = Some(crate::spec::MeasureTargets::default_for(&c));
        assert_eq!(flow_key(&a).expect("key"), flow_key(&c).expect("key"));
        let mut d = warm(0.4);
        if let Some(w) = d.warm_start.as_mut() {
            w.mu_p = 0.4;
        }
        assert_ne!(flow_key(&a).expect("key"), flow_key(&d).expect("key"));
        let mut e = warm(0.4);
        e.seed = 2;
        assert_ne!(flow_key(&a).expect("key"), flow_key(&e).expect("key"));
        assert!(flow_key(&Preset::Quick.spec()).is_err());
    }

    /// A steady series passes, a ramp of 10 % over the windows does not, too few bins give no
    /// answer.
    #[test]
    fn the_steadiness_test_sees_a_drift() {
        let noise = |k: usize| 0.02 * ((k as f64 * 2.399).sin());
        let flat: Vec<f64> = (0..20).map(|k| 1.0 + noise(k)).collect();
        let t = steadiness(&flat, 7).expect("enough bins");
        assert!(t.steady && t.relative_change.abs() < 0.02, "{t:?}");
        let ramp: Vec<f64> = (0..20).map(|k| 1.0 + 0.01 * k as f64 + noise(k)).collect();
        let t = steadiness(&ramp, 7).expect("enough bins");
        assert!(!t.steady && t.relative_change > 0.05, "{t:?}");
        assert!(steadiness(&flat[..13], 7).is_none());
    }
}
