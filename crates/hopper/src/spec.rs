//! The case spec: every parameter of a hopper run, in the paper's units (cm, mm, degrees,
//! kg/m³, s), with presets and overrides. Its validation (errors name the offending field)
//! and what is derived from it are [`crate::Case`]'s: a spec is checked once, when it becomes one.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::{Error, Result};

/// Version of the simulator, part of every case id: bump it when a change alters results.
pub const SIMULATOR_VERSION: &str = concat!("hopper-dem-", env!("CARGO_PKG_VERSION"), "+6");

/// Preset names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    Smoke,
    Quick,
    Standard,
    Paper,
}

impl Preset {
    pub const ALL: [Preset; 4] = [
        Preset::Smoke,
        Preset::Quick,
        Preset::Standard,
        Preset::Paper,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Preset::Smoke => "smoke",
            Preset::Quick => "quick",
            Preset::Standard => "standard",
            Preset::Paper => "paper",
        }
    }

    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                Error::invalid(
                    "preset",
                    format!("unknown preset {s:?}; expected smoke, quick, standard or paper"),
                )
            })
    }

    /// The preset's full spec.
    pub fn spec(self) -> CaseSpec {
        let base = CaseSpec {
            preset: self,
            seed: 1,
            mu_g: 0.15,
            mu_p: 0.4,
            mu_w: 0.4,
            e: 0.9,
            collision_time_s: Some(5e-4),
            kn_n_m: None,
            kt_over_kn: 2.0 / 7.0,
            gamma_t_over_gamma_n: 0.5,
            d_mean_mm: 1.86,
            d_sd_mm: 0.17,
            rho_kg_m3: 2470.0,
            d0_cm: 2.5,
            b_cm: 1.2,
            theta_w_deg: 20.0,
            height_cm: 10.0,
            fill_height_cm: 7.5,
            fill_fraction: 0.58,
            dt_s: None,
            warmup_s: 0.5,
            measure_s: 1.0,
            sample_interval_s: 0.002,
            massflow_bin_s: 0.01,
            exit_depth_cm: 0.75,
            skin_over_d: 0.3,
            mu_r: 0.0,
            rolling_model: RollingKind::Epsd,
            eta_r: 0.3,
            surface_energy_j_m2: 0.0,
            front_back_walls: true,
            grit: None,
            grit_d_mm: None,
            warm_start: None,
            measure_targets: None,
        };
        match self {
            Preset::Smoke => CaseSpec {
                d0_cm: 1.5,
                height_cm: 4.5,
                fill_height_cm: 3.3,
                warmup_s: 0.3,
                measure_s: 0.6,
                sample_interval_s: 0.004,
                exit_depth_cm: 0.6,
                ..base
            },
            Preset::Quick => base,
            Preset::Standard => CaseSpec {
                height_cm: 18.5,
                fill_height_cm: 16.0,
                ..base
            },
            Preset::Paper => CaseSpec {
                height_cm: 38.5,
                fill_height_cm: 36.0,
                collision_time_s: Some(6e-5),
                dt_s: Some(1.2e-6),
                warmup_s: 1.0,
                measure_s: 0.6,
                ..base
            },
        }
    }

    /// The r range (cm) over which this preset's front-layer field matches a taller hopper's;
    /// the ranking compares fields only there. From the height study of issue 14 (README:
    /// the quick cross-section with beds of 7.5, 12 and 16 cm under tops 2.5 cm higher,
    /// μg = 0.15, μp = μw = 0.4, stage-1 v_r0 and F per radius against the 16 cm bed):
    /// - `smoke`: from the orifice edge (2.19 cm) to where v_r0 stops falling as a0/r + a1
    ///   under the free surface (D0 = 1.5 cm: no bin in common with the bundled data anyway);
    /// - `quick`: v_r0 within 1.3 % and F within 1.2 σ of the 16 cm bed's up to r = 6.35 cm,
    ///   then both rise towards the free surface (v_r0 +4.3 %, F 4 σ high at 7.15 cm); its
    ///   ṁ is the 16 cm bed's within 0.4 %;
    /// - `standard`: the 12 cm bed agrees with it within noise (v_r0 within 2.1 %, F within
    ///   1.2 σ) up to r = 9.55 cm, 6 cm below its free surface; by the same depth the 16 cm
    ///   bed holds to r ≈ 13 cm. Declared to 9 cm, the range the calibration compares;
    /// - `paper`: by the same depth rule (6 cm below the free surface, r ≈ 33 cm), declared to
    ///   30 cm; not measured.
    pub fn resolved_r_cm(self) -> (f64, f64) {
        match self {
            Preset::Smoke => (2.3, 3.7),
            Preset::Quick => (3.9, 6.4),
            Preset::Standard => (3.9, 9.0),
            Preset::Paper => (3.9, 30.0),
        }
    }
}

/// How rolling resistance is modelled when `mu_r > 0`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RollingKind {
    ConstantTorque,
    Epsd,
}

/// Tallest hopper (and thickest gap) a case may ask for, cm.
pub const MAX_HEIGHT_CM: f64 = 200.0;
/// Most beads a case's bed may hold (estimated from its geometry and fill fraction).
pub const MAX_PARTICLES: f64 = 1.0e6;
/// Longest simulated time of a case, warm-up plus measurement, s.
pub const MAX_SIMULATED_S: f64 = 600.0;
/// Shortest explicit time step, s.
pub const MIN_DT_S: f64 = 1.0e-7;
/// Most field samples, and most mass-flow bins, of a case.
pub const MAX_SAMPLES: f64 = 1.0e6;

/// One hopper run. Keys use the paper's names; units are in the names where they are not
/// the paper's dimensionless coefficients.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSpec {
    pub preset: Preset,
    pub seed: u64,
    /// Friction: particle–glass (front/back walls), particle–particle, particle–sidewall.
    pub mu_g: f64,
    pub mu_p: f64,
    pub mu_w: f64,
    /// Normal restitution coefficient.
    pub e: f64,
    /// Binary collision time of two mean particles; gives kn unless `kn_n_m` is set.
    pub collision_time_s: Option<f64>,
    pub kn_n_m: Option<f64>,
    pub kt_over_kn: f64,
    pub gamma_t_over_gamma_n: f64,
    pub d_mean_mm: f64,
    pub d_sd_mm: f64,
    pub rho_kg_m3: f64,
    /// Orifice width D0, gap between front and back walls B, half-angle θw.
    pub d0_cm: f64,
    pub b_cm: f64,
    pub theta_w_deg: f64,
    /// Height of the sidewalls above the orifice; recycled beads re-enter here.
    pub height_cm: f64,
    /// Target height of the settled bed above the orifice.
    pub fill_height_cm: f64,
    /// Solid fraction assumed to size the bed from `fill_height_cm`.
    pub fill_fraction: f64,
    /// Time step; 1/50 of the collision time when absent.
    pub dt_s: Option<f64>,
    pub warmup_s: f64,
    pub measure_s: f64,
    pub sample_interval_s: f64,
    pub massflow_bin_s: f64,
    /// How far below the orifice a bead falls before it is recycled to the top.
    pub exit_depth_cm: f64,
    pub skin_over_d: f64,
    /// Rolling-friction coefficient μr (0: off), its model and the EPSD damping ratio.
    pub mu_r: f64,
    pub rolling_model: RollingKind,
    pub eta_r: f64,
    /// Cohesion: surface energy γ (J/m²) of a DMT-type adhesive pull (0: off).
    pub surface_energy_j_m2: f64,
    /// Glass front and back walls; `false` makes the hopper periodic in z.
    pub front_back_walls: bool,
    /// Sandpaper grit number of rough sidewalls (60, 80, 100); none: smooth.
    pub grit: Option<u32>,
    /// Grit particle diameter, overriding the FEPA P-grade size of `grit`.
    pub grit_d_mm: Option<f64>,
    /// Start from a flowing state instead of the bed at rest ([`WarmStart`]); absent: the
    /// cold start every case had before (and a cold spec's JSON, so its case id, unchanged).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<WarmStart>,
    /// Stop measuring once the standard errors reach these targets ([`MeasureTargets`]);
    /// absent: measure the whole `measure_s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measure_targets: Option<MeasureTargets>,
}

/// Measure as long as needed (issue 18, lever 2): the measurement, in its ten batches of
/// `measure_s / 10`, stops at the end of the first batch (after `min_measure_s`) where both the
/// relative standard error of ṁ (batch means of its bins) and the field's
/// ([`crate::measure::field_rel_se`]: the RMS over the preset's resolved bins of SE(v_r) over
/// the centreline speed at the bin's radius) are at or below their targets; at most
/// `measure_s`. The SEs come from the run's own trajectory, so where it stops is a function of
/// the spec (and of nothing else: not the thread count).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasureTargets {
    pub mass_flow_rel_se: f64,
    pub field_rel_se: f64,
    pub min_measure_s: f64,
}

impl MeasureTargets {
    /// The targets a calibration job sets unless told otherwise: SE(ṁ) at 0.5 % of ṁ (a tenth
    /// of the ranking's 5 % ṁ tolerance) and the field's at 0.8 % (the full 1 s of `quick`
    /// reaches 0.4–0.6 %, and the field's spread over the paper's grid is 2–10 %), after at
    /// least half of `measure_s`.
    pub fn default_for(spec: &CaseSpec) -> Self {
        MeasureTargets {
            mass_flow_rel_se: 0.005,
            field_rel_se: 0.008,
            min_measure_s: 0.5 * spec.measure_s,
        }
    }
}

/// A warm start (issue 18, lever 1): the case does not open the orifice under a bed at rest
/// but takes over a discharge already flowing — the same spec with the friction
/// `(mu_g, mu_p, mu_w)` (a grid's centre), run cold for `discharge_s` from the opening — and
/// switches to its own friction. Its warm-up then lasts until its own ṁ(t) is steady by the
/// test of [`crate::flow::steady`], at least `min_warmup_s` and at most the spec's
/// `warmup_s`. The flowing state is a function of this spec alone (the source's friction and
/// time are part of it, so of the case id): a case gives the same numbers whichever case of
/// its grid ran first, and whether the state was made now or read from its file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WarmStart {
    pub mu_g: f64,
    pub mu_p: f64,
    pub mu_w: f64,
    /// How long the source discharge ran from the opening of the orifice, s.
    pub discharge_s: f64,
    /// Shortest warm-up after the switch to the case's own friction, s.
    pub min_warmup_s: f64,
}

impl WarmStart {
    /// The warm start of `spec` from the friction `(mu_g, mu_p, mu_w)`: the source runs as
    /// long as the spec's cold warm-up (`warmup_s`, the time a discharge from rest takes to
    /// become steady), and the case warms up for at least [`WarmStart::default_min_warmup_s`].
    pub fn from_centre(spec: &CaseSpec, mu: (f64, f64, f64)) -> Self {
        WarmStart {
            mu_g: mu.0,
            mu_p: mu.1,
            mu_w: mu.2,
            discharge_s: spec.warmup_s,
            min_warmup_s: Self::default_min_warmup_s(spec),
        }
    }

    /// The floor of the data-decided warm-up: 0.15 s (0.1 s for the smoke preset's shorter
    /// runs), the time a bead near the orifice takes to cross the field's first centimetres
    /// at the exit speed; never above the cold warm-up.
    pub fn default_min_warmup_s(spec: &CaseSpec) -> f64 {
        let floor: f64 = if spec.preset == Preset::Smoke {
            0.1
        } else {
            0.15
        };
        floor.min(spec.warmup_s)
    }
}

/// Mean particle diameter (mm) of FEPA P-grade sandpaper, by grit number.
pub fn grit_diameter_mm(grit: u32) -> Option<f64> {
    match grit {
        40 => Some(0.425),
        60 => Some(0.269),
        80 => Some(0.201),
        100 => Some(0.162),
        120 => Some(0.125),
        _ => None,
    }
}

impl CaseSpec {
    /// The parameters that shape the settled bed (not the friction of the discharge): a bed
    /// filed under this key serves every case that shares it.
    pub fn bed_key(&self) -> String {
        let v = serde_json::json!({
            "v": SIMULATOR_VERSION,
            "seed": self.seed,
            "e": self.e, "tc": self.collision_time_s, "kn": self.kn_n_m,
            "kt": self.kt_over_kn, "gt": self.gamma_t_over_gamma_n,
            "d": self.d_mean_mm, "sd": self.d_sd_mm, "rho": self.rho_kg_m3,
            "d0": self.d0_cm, "b": self.b_cm, "tw": self.theta_w_deg,
            "h": self.height_cm, "fill": self.fill_height_cm, "phi": self.fill_fraction,
            "dt": self.dt_s, "skin": self.skin_over_d, "fb": self.front_back_walls,
            "grit": self.grit, "gd": self.grit_d_mm,
        });
        crate::hash_hex(&v.to_string())[..16].to_string()
    }
}

/// `--set` values: JSON when they parse as JSON (numbers, booleans, null), else strings.
pub fn parse_value(s: &str) -> Value {
    serde_json::from_str(s).unwrap_or_else(|_| Value::String(s.to_string()))
}
