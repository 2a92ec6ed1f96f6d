//! A case: a [`CaseSpec`] validated once, with what every part of a run derives from it (the
//! SI quantities, the geometry, the mean diameter, the step counts). Parse once, keep the
//! type: the bed, the DEM system, the measurement and the benchmark take a `&Case`, so none of
//! them validates or derives again, and none can be handed a spec that was never checked.
//! [`Case::new`] is the only place a spec is validated; [`CaseSpec::from_overrides`] goes
//! through it too.

use serde::Serialize;

use crate::error::{Error, Result};
use crate::geometry::Geometry;
use crate::spec::{
    grit_diameter_mm, CaseSpec, MAX_HEIGHT_CM, MAX_PARTICLES, MAX_SAMPLES, MAX_SIMULATED_S,
    MIN_DT_S,
};

/// A validated spec and what is derived from it, once. The fields are private: a `Case`
/// exists only through [`Case::new`], so its spec is valid and its derived values are its
/// spec's.
#[derive(Clone, Debug)]
pub struct Case {
    spec: CaseSpec,
    derived: Derived,
    geometry: Geometry,
    steps: Steps,
}

/// SI quantities derived from a spec.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Derived {
    pub kn: f64,
    /// Binary collision time of two mean particles (s).
    pub tc: f64,
    pub gamma_n: f64,
    pub dt: f64,
    pub mean_mass: f64,
}

/// The discharge's time in steps of dt: the warm-up, the measurement and the steps between
/// two field samples (at least one).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Steps {
    pub warmup: u64,
    pub measure: u64,
    pub sample_every: u64,
}

impl Case {
    /// Validates `spec` (errors name the field) and derives its SI quantities, geometry and
    /// step counts.
    pub fn new(spec: CaseSpec) -> Result<Self> {
        let derived = spec.validate()?;
        let geometry = Geometry::from_spec(&spec);
        let steps = Steps {
            warmup: (spec.warmup_s / derived.dt).round() as u64,
            measure: (spec.measure_s / derived.dt).round() as u64,
            sample_every: ((spec.sample_interval_s / derived.dt).round() as u64).max(1),
        };
        Ok(Case {
            spec,
            derived,
            geometry,
            steps,
        })
    }

    pub fn spec(&self) -> &CaseSpec {
        &self.spec
    }

    pub fn into_spec(self) -> CaseSpec {
        self.spec
    }

    pub fn derived(&self) -> Derived {
        self.derived
    }

    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    pub fn steps(&self) -> Steps {
        self.steps
    }

    /// Mean bead diameter (m).
    pub fn d_mean_m(&self) -> f64 {
        self.spec.d_mean_mm * 1e-3
    }

    /// [`CaseSpec::bed_key`].
    pub fn bed_key(&self) -> String {
        self.spec.bed_key()
    }

    /// The same case with the friction a bed settles with ([`crate::bed`]): the preset's
    /// reference set (μg = 0.15, μp = 0.4, μw = 0.4), no rolling resistance and no cohesion.
    /// None of these enters the derived quantities or the geometry (nor the bed key), and
    /// each is in range, so the case stays valid and nothing is derived again.
    pub(crate) fn settling(&self) -> Self {
        let mut c = self.clone();
        c.spec.mu_g = 0.15;
        c.spec.mu_p = 0.4;
        c.spec.mu_w = 0.4;
        c.spec.mu_r = 0.0;
        c.spec.surface_energy_j_m2 = 0.0;
        c
    }
}

impl TryFrom<CaseSpec> for Case {
    type Error = Error;

    fn try_from(spec: CaseSpec) -> Result<Self> {
        Case::new(spec)
    }
}

impl CaseSpec {
    /// Upper bounds, so that no request can make a worker run out of memory or compute for
    /// days: the height, the particle count of the bed, the simulated time, the time step and
    /// the number of samples and mass-flow bins. Far above every preset (the paper's 38.5 cm
    /// wedge holds ~10⁵ beads) and still within one machine.
    fn check_budget(&self) -> Result<()> {
        let over = |name: &'static str, v: f64, max: f64, what: &str| -> Result<()> {
            if v <= max {
                Ok(())
            } else {
                Err(Error::invalid(
                    name,
                    format!("{what} {v:.4} exceeds the limit of {max}"),
                ))
            }
        };
        over(
            "height_cm",
            self.height_cm,
            MAX_HEIGHT_CM,
            "the height (cm)",
        )?;
        over("b_cm", self.b_cm, MAX_HEIGHT_CM, "the thickness (cm)")?;
        // The bed: a trapezoid from the orifice to the fill height, b thick, at the fill
        // fraction, of mean beads.
        let h = self.fill_height_cm;
        let area_cm2 = h * (self.d0_cm + h * self.theta_w_deg.to_radians().tan());
        let d_cm = self.d_mean_mm / 10.0;
        let bead_cm3 = std::f64::consts::PI / 6.0 * d_cm.powi(3);
        let beads = self.fill_fraction * area_cm2 * self.b_cm / bead_cm3;
        over(
            "fill_height_cm",
            beads,
            MAX_PARTICLES,
            "the bed's estimated bead count",
        )?;
        over(
            "measure_s",
            self.warmup_s + self.measure_s,
            MAX_SIMULATED_S,
            "the simulated time warmup_s + measure_s (s)",
        )?;
        if let Some(w) = &self.warm_start {
            over(
                "warm_start.discharge_s",
                w.discharge_s,
                MAX_SIMULATED_S,
                "the source discharge's time (s)",
            )?;
        }
        if let Some(dt) = self.dt_s {
            if dt < MIN_DT_S {
                return Err(Error::invalid(
                    "dt_s",
                    format!("must be at least {MIN_DT_S} s, got {dt}"),
                ));
            }
        }
        over(
            "sample_interval_s",
            self.measure_s / self.sample_interval_s,
            MAX_SAMPLES,
            "the number of field samples measure_s / sample_interval_s",
        )?;
        over(
            "massflow_bin_s",
            self.measure_s / self.massflow_bin_s,
            MAX_SAMPLES,
            "the number of mass-flow bins measure_s / massflow_bin_s",
        )
    }

    /// Checks every range; the message names the field and the reason. The last check is on
    /// the time step against the collision time, so it derives the SI quantities: they are
    /// returned, not derived again.
    fn validate(&self) -> Result<Derived> {
        let pos = |name: &'static str, v: f64| -> Result<()> {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(Error::invalid(name, format!("must be positive, got {v}")))
            }
        };
        let nonneg = |name: &'static str, v: f64| -> Result<()> {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(Error::invalid(name, format!("must be ≥ 0, got {v}")))
            }
        };
        nonneg("mu_g", self.mu_g)?;
        nonneg("mu_p", self.mu_p)?;
        nonneg("mu_w", self.mu_w)?;
        nonneg("mu_r", self.mu_r)?;
        nonneg("eta_r", self.eta_r)?;
        nonneg("surface_energy_j_m2", self.surface_energy_j_m2)?;
        if !(self.e > 0.0 && self.e <= 1.0) {
            return Err(Error::invalid(
                "e",
                format!("restitution must be in (0, 1], got {}", self.e),
            ));
        }
        match (self.collision_time_s, self.kn_n_m) {
            (_, Some(kn)) => pos("kn_n_m", kn)?,
            (Some(tc), None) => pos("collision_time_s", tc)?,
            (None, None) => {
                return Err(Error::invalid("kn_n_m", "give kn_n_m or collision_time_s"))
            }
        }
        nonneg("kt_over_kn", self.kt_over_kn)?;
        nonneg("gamma_t_over_gamma_n", self.gamma_t_over_gamma_n)?;
        pos("d_mean_mm", self.d_mean_mm)?;
        nonneg("d_sd_mm", self.d_sd_mm)?;
        if self.d_mean_mm - 3.0 * self.d_sd_mm <= 0.0 {
            return Err(Error::invalid("d_sd_mm", "mean − 3 sd must stay positive"));
        }
        pos("rho_kg_m3", self.rho_kg_m3)?;
        pos("d0_cm", self.d0_cm)?;
        pos("b_cm", self.b_cm)?;
        if !(self.theta_w_deg > 0.0 && self.theta_w_deg < 60.0) {
            return Err(Error::invalid(
                "theta_w_deg",
                format!("must be in (0, 60), got {}", self.theta_w_deg),
            ));
        }
        pos("height_cm", self.height_cm)?;
        pos("fill_height_cm", self.fill_height_cm)?;
        if self.fill_height_cm >= self.height_cm {
            return Err(Error::invalid(
                "fill_height_cm",
                format!(
                    "the bed ({} cm) must stay below the top ({} cm)",
                    self.fill_height_cm, self.height_cm
                ),
            ));
        }
        // Where the feed re-enters (issue 14): above the bed, not inside it.
        let d_max_cm = (self.d_mean_mm + 3.0 * self.d_sd_mm) / 10.0;
        if self.height_cm - self.fill_height_cm < 2.0 * d_max_cm {
            return Err(Error::invalid(
                "height_cm",
                format!(
                    "recycled beads re-enter at height_cm = {} cm, within two of the largest bead diameters of the bed's top (fill_height_cm = {} cm): the feed would land inside the bed; leave at least {:.2} cm between them",
                    self.height_cm,
                    self.fill_height_cm,
                    2.0 * d_max_cm
                ),
            ));
        }
        if !(self.fill_fraction > 0.1 && self.fill_fraction < 0.75) {
            return Err(Error::invalid(
                "fill_fraction",
                format!("must be in (0.1, 0.75), got {}", self.fill_fraction),
            ));
        }
        if self.front_back_walls && d_max_cm >= self.b_cm {
            return Err(Error::invalid("b_cm", format!("the largest particle ({d_max_cm:.3} cm) does not fit between the walls ({} cm)", self.b_cm)));
        }
        if d_max_cm >= self.d0_cm {
            return Err(Error::invalid(
                "d0_cm",
                format!(
                    "the orifice ({} cm) is narrower than the largest particle ({d_max_cm:.3} cm)",
                    self.d0_cm
                ),
            ));
        }
        // The wedge widens by 2 H tan θw over its height; an orifice wider than that is wider
        // than the hopper above it (the paper's apparatus: 0–5 cm under a 38.5 cm wedge).
        let widening = 2.0 * self.height_cm * self.theta_w_deg.to_radians().tan();
        if self.d0_cm >= widening {
            return Err(Error::invalid(
                "d0_cm",
                format!("the orifice ({} cm) is wider than the hopper's widening over its height ({widening:.2} cm)", self.d0_cm),
            ));
        }
        if let Some(dt) = self.dt_s {
            pos("dt_s", dt)?;
        }
        pos("warmup_s", self.warmup_s)?;
        pos("measure_s", self.measure_s)?;
        if let Some(m) = &self.measure_targets {
            pos("measure_targets.mass_flow_rel_se", m.mass_flow_rel_se)?;
            pos("measure_targets.field_rel_se", m.field_rel_se)?;
            pos("measure_targets.min_measure_s", m.min_measure_s)?;
            if m.min_measure_s > self.measure_s {
                return Err(Error::invalid(
                    "measure_targets.min_measure_s",
                    format!(
                        "the shortest measurement ({} s) exceeds the longest, measure_s ({} s)",
                        m.min_measure_s, self.measure_s
                    ),
                ));
            }
        }
        if let Some(w) = &self.warm_start {
            nonneg("warm_start.mu_g", w.mu_g)?;
            nonneg("warm_start.mu_p", w.mu_p)?;
            nonneg("warm_start.mu_w", w.mu_w)?;
            pos("warm_start.discharge_s", w.discharge_s)?;
            pos("warm_start.min_warmup_s", w.min_warmup_s)?;
            if w.min_warmup_s > self.warmup_s {
                return Err(Error::invalid(
                    "warm_start.min_warmup_s",
                    format!(
                        "the shortest warm-up ({} s) exceeds the longest, warmup_s ({} s)",
                        w.min_warmup_s, self.warmup_s
                    ),
                ));
            }
            if w.min_warmup_s < 2.0 * self.massflow_bin_s {
                return Err(Error::invalid(
                    "warm_start.min_warmup_s",
                    format!(
                        "must cover at least 2 mass-flow bins ({} s) for the steadiness test",
                        2.0 * self.massflow_bin_s
                    ),
                ));
            }
        }
        pos("sample_interval_s", self.sample_interval_s)?;
        pos("massflow_bin_s", self.massflow_bin_s)?;
        self.check_budget()?;
        if self.measure_s < 5.0 * self.massflow_bin_s {
            return Err(Error::invalid(
                "measure_s",
                "must cover at least 5 mass-flow bins",
            ));
        }
        pos("exit_depth_cm", self.exit_depth_cm)?;
        // Issue 14: the recycling must not couple the exit to the feed. Beads are taken out
        // below the exit depth and re-inserted at the top (not periodically); a bead taken
        // out must not still touch the beads in the orifice (the feed's check is with
        // height_cm above).
        if self.exit_depth_cm < d_max_cm {
            return Err(Error::invalid(
                "exit_depth_cm",
                format!(
                    "beads would be recycled {} cm below the orifice, within the largest bead diameter ({d_max_cm:.3} cm) of it: they would be taken out while touching the beads in the orifice",
                    self.exit_depth_cm
                ),
            ));
        }
        pos("skin_over_d", self.skin_over_d)?;
        if let Some(g) = self.grit {
            if self.grit_d_mm.is_none() && grit_diameter_mm(g).is_none() {
                return Err(Error::invalid(
                    "grit",
                    format!("unknown grit {g}; use 40, 60, 80, 100 or 120, or give grit_d_mm"),
                ));
            }
        }
        if let Some(gd) = self.grit_d_mm {
            pos("grit_d_mm", gd)?;
            if gd > self.d_mean_mm {
                return Err(Error::invalid(
                    "grit_d_mm",
                    "grit larger than the beads is not sandpaper",
                ));
            }
        }
        let derived = self.derive()?;
        if derived.dt > derived.tc / 10.0 {
            return Err(Error::invalid(
                "dt_s",
                format!(
                    "{:.3e} s exceeds 1/10 of the binary collision time ({:.3e} s)",
                    derived.dt, derived.tc
                ),
            ));
        }
        Ok(derived)
    }

    /// The SI quantities a run needs, derived from the spec.
    fn derive(&self) -> Result<Derived> {
        let d = self.d_mean_mm * 1e-3;
        let m = self.rho_kg_m3 * std::f64::consts::PI / 6.0 * d * d * d;
        let m_eff = 0.5 * m;
        let (kn, tc, gamma_n) = match (self.kn_n_m, self.collision_time_s) {
            (Some(kn), _) => {
                // Given kn: γn from e and the collision time it implies, solved together:
                // ω0² = kn/m_eff, tc = √(π² + ln²e)/ω0, γn = −2 ln e / tc.
                let w0 = (kn / m_eff).sqrt();
                let l = self.e.ln();
                let tc = (std::f64::consts::PI.powi(2) + l * l).sqrt() / w0;
                (kn, tc, dem::damping_for_restitution(tc, self.e))
            }
            (None, Some(tc)) => (
                dem::kn_for_collision_time(tc, self.e, m_eff),
                tc,
                dem::damping_for_restitution(tc, self.e),
            ),
            (None, None) => {
                return Err(Error::invalid("kn_n_m", "give kn_n_m or collision_time_s"))
            }
        };
        Ok(Derived {
            kn,
            tc,
            gamma_n,
            dt: self.dt_s.unwrap_or(tc / 50.0),
            mean_mass: m,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Preset;

    /// The settling case is the case [`Case::new`] makes of its own spec: the friction,
    /// rolling resistance and cohesion it replaces enter nothing that was derived, nor the
    /// bed key.
    #[test]
    fn settling_keeps_everything_derived() {
        for preset in Preset::ALL {
            let mut spec = preset.spec();
            (spec.mu_g, spec.mu_p, spec.mu_w) = (0.3, 0.7, 0.05);
            (spec.mu_r, spec.surface_energy_j_m2) = (0.1, 0.02);
            let case = Case::new(spec).expect("valid");
            let settling = case.settling();
            let fresh = Case::new(settling.spec().clone()).expect("valid");
            assert_eq!(settling.derived(), fresh.derived());
            assert_eq!(settling.derived(), case.derived());
            assert_eq!(settling.steps(), fresh.steps());
            let g = |c: &Case| format!("{:?}", c.geometry());
            assert_eq!(g(&settling), g(&fresh));
            assert_eq!(settling.bed_key(), case.bed_key());
            assert_eq!(settling.spec().mu_w, 0.4);
        }
    }
}
