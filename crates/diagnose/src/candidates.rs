//! The library of candidate missing effects: each is one of the DEM core's model extensions,
//! with the case-spec key of its parameter, the range it may take and the probe step that
//! measures its signature.
//!
//! Adding a candidate is one entry in [`CANDIDATES`] (and a variant of [`Effect`], whose
//! snake-case name is the stable key users see): say which spec key carries the parameter,
//! when the effect is absent from a case (`applies`), the parameter's value in a case without
//! it (`base`), the probe value (`probe`) and any other keys that switch it on (`enable`).
//! The spec key must be one `hopper::CaseSpec` accepts, so probes and recalibration cases are
//! ordinary cases.

use hopper::CaseSpec;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// A physical effect the diagnosis can name. The serialised names are promises to users.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Effect {
    /// Rolling resistance between particles and at walls (μr, elastic–plastic spring–dashpot
    /// by default).
    RollingResistance,
    /// Adhesion at contacts (DMT pull-off 4πγR, surface energy γ).
    Cohesion,
    /// Friction at the front/back glass walls, for a model that has none (periodic in z).
    GlassFriction,
    /// Rough sidewalls: a layer of fixed grit particles of a given diameter.
    RoughSidewalls,
    /// A wider (or narrower) particle size distribution.
    Polydispersity,
    /// No effect explains the residual significantly (or the model fits within noise).
    None,
}

impl Effect {
    /// The stable key, as serialised.
    pub fn key(self) -> &'static str {
        match self {
            Effect::RollingResistance => "rolling_resistance",
            Effect::Cohesion => "cohesion",
            Effect::GlassFriction => "glass_friction",
            Effect::RoughSidewalls => "rough_sidewalls",
            Effect::Polydispersity => "polydispersity",
            Effect::None => "none",
        }
    }
}

/// One candidate effect.
pub struct Candidate {
    pub effect: Effect,
    /// The case-spec key of its parameter.
    pub param: &'static str,
    /// Unit of the parameter, for tables.
    pub unit: &'static str,
    /// The range the parameter may take; estimates are clipped to it.
    pub min: f64,
    pub max: f64,
    /// True when only values above the base are physical (an effect switched on), so a
    /// residual that points below it is not evidence for the effect.
    pub one_sided: bool,
    /// Why this effect, in a sentence (shown in the candidate table).
    pub doc: &'static str,
    /// Whether the case lacks the effect (only those are candidates).
    pub applies: fn(&CaseSpec) -> bool,
    /// The parameter's value in the case as it is.
    pub base: fn(&CaseSpec) -> f64,
    /// The probe value: far enough from the base that the response stands out of the
    /// DEM's sampling noise, near enough that it stays roughly linear.
    pub probe: fn(&CaseSpec) -> f64,
    /// Other spec keys that switch the effect on.
    pub enable: fn(&CaseSpec) -> Map<String, Value>,
}

impl Candidate {
    /// The overrides that give a case this effect with parameter `value`.
    pub fn overrides(&self, spec: &CaseSpec, value: f64) -> Map<String, Value> {
        let mut m = (self.enable)(spec);
        m.insert(self.param.to_string(), Value::from(round_sig(value)));
        m
    }

    /// `value` clipped to the candidate's range.
    pub fn clip(&self, value: f64) -> f64 {
        value.clamp(self.min, self.max)
    }
}

/// A value with 4 significant digits, so that grid values (and the case ids hashed from them)
/// do not carry the noise of a regression's last bits.
pub fn round_sig(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let mag = 10f64.powi(3 - v.abs().log10().floor() as i32);
    (v * mag).round() / mag
}

fn none(_: &CaseSpec) -> Map<String, Value> {
    Map::new()
}

/// Every candidate, in the order the candidate table lists them when they tie.
pub const CANDIDATES: &[Candidate] = &[
    Candidate {
        effect: Effect::RollingResistance,
        param: "mu_r",
        unit: "",
        min: 0.0,
        max: 0.3,
        one_sided: true,
        doc: "non-spherical or rough beads resist rolling; slows the flow and sharpens the \
              velocity profile near the walls",
        applies: |s| s.mu_r == 0.0,
        base: |s| s.mu_r,
        probe: |_| 0.15,
        enable: none,
    },
    Candidate {
        effect: Effect::Cohesion,
        param: "surface_energy_j_m2",
        unit: "J/m²",
        min: 0.0,
        max: 0.1,
        one_sided: true,
        doc: "humidity or fines make contacts adhesive; slows the flow and thickens the \
              stagnant zones",
        applies: |s| s.surface_energy_j_m2 == 0.0,
        base: |s| s.surface_energy_j_m2,
        probe: |_| 0.02,
        enable: none,
    },
    Candidate {
        effect: Effect::GlassFriction,
        param: "mu_g",
        unit: "",
        min: 0.0,
        max: 0.5,
        one_sided: true,
        doc: "the model has no front/back walls, but a quasi-2D cell has glass; wall friction \
              slows the flow, most near the glass",
        applies: |s| !s.front_back_walls,
        base: |_| 0.0,
        probe: |_| 0.15,
        enable: |_| {
            let mut m = Map::new();
            m.insert("front_back_walls".into(), Value::Bool(true));
            m
        },
    },
    Candidate {
        effect: Effect::RoughSidewalls,
        param: "grit_d_mm",
        unit: "mm",
        min: 0.0,
        max: 0.45,
        one_sided: true,
        doc: "sidewalls rougher than a plane (sandpaper, wear) hold the beads beside them; F(r) \
              rises above 1 and v_r plateaus near zero at the wall",
        applies: |s| s.grit.is_none() && s.grit_d_mm.is_none(),
        base: |_| 0.0,
        probe: |_| 0.201,
        enable: |_| {
            let mut m = Map::new();
            m.insert("grit".into(), Value::from(80));
            m
        },
    },
    Candidate {
        effect: Effect::Polydispersity,
        param: "d_sd_mm",
        unit: "mm",
        min: 0.0,
        max: 0.5,
        one_sided: false,
        doc: "a size distribution wider or narrower than declared changes the packing near the \
              walls and the orifice",
        applies: |_| true,
        base: |s| s.d_sd_mm,
        probe: |s| s.d_sd_mm + 0.15,
        enable: none,
    },
];

/// The candidates a case lacks.
pub fn applicable(spec: &CaseSpec) -> Vec<&'static Candidate> {
    CANDIDATES.iter().filter(|c| (c.applies)(spec)).collect()
}

/// The candidate for an effect.
pub fn candidate(effect: Effect) -> Option<&'static Candidate> {
    CANDIDATES.iter().find(|c| c.effect == effect)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hopper::Preset;

    #[test]
    fn every_probe_is_a_valid_case_inside_the_range() {
        let spec = Preset::Smoke.spec();
        let json = match serde_json::to_value(&spec) {
            Ok(Value::Object(m)) => m,
            other => panic!("spec is not an object: {other:?}"),
        };
        for c in applicable(&spec) {
            let probe = (c.probe)(&spec);
            assert!(
                (c.min..=c.max).contains(&probe),
                "{}: probe {probe}",
                c.effect.key()
            );
            assert_ne!(probe, (c.base)(&spec), "{}", c.effect.key());
            let mut o = json.clone();
            o.remove("preset");
            o.extend(c.overrides(&spec, probe));
            let probed = CaseSpec::from_overrides(Preset::Smoke, &o)
                .unwrap_or_else(|e| panic!("{}: {e}", c.effect.key()));
            // The probe case has the effect: it is no longer absent, or (for a parameter every
            // case has, like the size spread) it carries the probe value.
            let switched_on = !(c.applies)(&probed) || (c.base)(&probed) == probe;
            assert!(switched_on, "{} not switched on", c.effect.key());
        }
    }

    #[test]
    fn a_case_with_the_effect_is_not_a_candidate_for_it() {
        let mut spec = Preset::Smoke.spec();
        assert_eq!(applicable(&spec).len(), 4, "glass walls are in the preset");
        spec.mu_r = 0.1;
        spec.front_back_walls = false;
        let keys: Vec<_> = applicable(&spec).iter().map(|c| c.effect.key()).collect();
        assert_eq!(
            keys,
            [
                "cohesion",
                "glass_friction",
                "rough_sidewalls",
                "polydispersity"
            ]
        );
    }

    #[test]
    fn keys_are_the_serialised_names() {
        for c in CANDIDATES {
            assert_eq!(
                serde_json::to_value(c.effect).ok(),
                Some(Value::from(c.effect.key()))
            );
        }
        assert_eq!(round_sig(0.123456), 0.1235);
        assert_eq!(round_sig(-0.0012345), -0.001235);
    }
}
