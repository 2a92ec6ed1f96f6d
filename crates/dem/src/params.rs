//! Contact-law parameters, validated once when a system is built, and the closed-form
//! relations between stiffness, damping, restitution and collision time.

use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};

/// Binary collision time of a damped Hookean contact: tc = π / √(kn/m_eff − γn²/4).
/// Returns infinity for an overdamped contact.
pub fn collision_time(kn: f64, gamma_n: f64, m_eff: f64) -> f64 {
    let w2 = kn / m_eff - 0.25 * gamma_n * gamma_n;
    if w2 > 0.0 {
        std::f64::consts::PI / w2.sqrt()
    } else {
        f64::INFINITY
    }
}

/// γn that gives restitution `e` for collision time `tc`: e = exp(−γn tc / 2).
pub fn damping_for_restitution(tc: f64, e: f64) -> f64 {
    -2.0 * e.ln() / tc
}

/// kn that gives collision time `tc` with restitution `e` for effective mass `m_eff`:
/// kn = m_eff (π² + ln² e) / tc².
pub fn kn_for_collision_time(tc: f64, e: f64, m_eff: f64) -> f64 {
    let l = e.ln();
    m_eff * (std::f64::consts::PI * std::f64::consts::PI + l * l) / (tc * tc)
}

/// Hookean spring–dashpot law of eq 3.1, in the LAMMPS `gran/hooke/history` convention:
/// the damping coefficients are per unit effective mass, so the normal force is
/// `kn δ − m_eff γn v_n` and the tangential force `−kt Δs − m_eff γt v_t`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactLaw {
    /// Normal stiffness kn (N/m).
    pub kn: f64,
    /// Tangential stiffness kt (N/m); 2/7 kn by default.
    pub kt: f64,
    /// Normal damping γn (1/s).
    pub gamma_n: f64,
    /// Tangential damping γt (1/s); γn/2 by default, as LAMMPS.
    pub gamma_t: f64,
}

impl ContactLaw {
    /// The law for restitution `e` and binary collision time `tc` of a pair whose effective
    /// mass is `m_eff`, with kt = 2/7 kn and γt = γn/2.
    pub fn from_restitution(e: f64, tc: f64, m_eff: f64) -> Result<Self> {
        if !(e > 0.0 && e <= 1.0) {
            return Err(invalid(
                "e",
                format!("restitution must be in (0, 1], got {e}"),
            ));
        }
        if !(tc > 0.0 && tc.is_finite()) {
            return Err(invalid(
                "collision_time_s",
                format!("must be positive, got {tc}"),
            ));
        }
        let kn = kn_for_collision_time(tc, e, m_eff);
        let gamma_n = damping_for_restitution(tc, e);
        Ok(Self {
            kn,
            kt: 2.0 / 7.0 * kn,
            gamma_n,
            gamma_t: 0.5 * gamma_n,
        })
    }

    pub(crate) fn validate(&self) -> Result<()> {
        if !(self.kn > 0.0 && self.kn.is_finite()) {
            return Err(invalid(
                "kn_n_m",
                format!("must be positive, got {}", self.kn),
            ));
        }
        if !(self.kt >= 0.0 && self.kt.is_finite()) {
            return Err(invalid(
                "kt_n_m",
                format!("must be non-negative, got {}", self.kt),
            ));
        }
        if !(self.gamma_n >= 0.0 && self.gamma_n.is_finite()) {
            return Err(invalid(
                "gamma_n",
                format!("must be non-negative, got {}", self.gamma_n),
            ));
        }
        if !(self.gamma_t >= 0.0 && self.gamma_t.is_finite()) {
            return Err(invalid(
                "gamma_t",
                format!("must be non-negative, got {}", self.gamma_t),
            ));
        }
        Ok(())
    }
}

/// Sliding friction between particles.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Friction {
    /// Particle–particle Coulomb coefficient μp.
    pub particle: f64,
    /// Coefficient between a mobile particle and a fixed one (grit glued on a sidewall).
    pub fixed: f64,
}

impl Friction {
    /// The Coulomb coefficient of a pair of bodies with inverse masses `im_i`, `im_j`: μw
    /// where one of them is fixed (grit glued on a sidewall is the sidewall's material), μp
    /// between two mobile particles. The one place that rule is written, for both pair paths.
    #[inline(always)]
    pub(crate) fn for_pair(&self, im_i: f64, im_j: f64) -> f64 {
        if im_i == 0.0 || im_j == 0.0 {
            self.fixed
        } else {
            self.particle
        }
    }

    pub(crate) fn validate(&self) -> Result<()> {
        for (field, v) in [("mu_p", self.particle), ("mu_w", self.fixed)] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(invalid(field, format!("friction must be ≥ 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// Rolling resistance, off by default. Both models act on the relative rolling angular
/// velocity ω_roll = (ωi − ωj) projected onto the tangent plane, with the torque limited to
/// μr R_eff |Fn|.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum RollingModel {
    #[default]
    None,
    /// Constant directional torque (Ai et al. 2011, model A): M = −μr R_eff |Fn| ω̂_roll, limited
    /// so that one step cannot reverse the rolling motion (no chatter at rest).
    ConstantTorque { mu_r: f64 },
    /// Elastic–plastic spring–dashpot (after Ai et al. 2011, model C): a rolling spring
    /// kr = 2.25 kn μr² R_eff² with history and a dashpot η_r · 2√(I_r kr), their sum capped
    /// at μr R_eff |Fn| with the spring rescaled to match (as the tangential force of eq 3.1,
    /// and LAMMPS `rolling sds`). Ai et al. cap the spring alone and drop the dashpot at the
    /// cap; that lets a fresh rolling contact exceed μr R_eff |Fn| while its spring fills.
    Epsd { mu_r: f64, eta_r: f64 },
}

impl RollingModel {
    pub fn mu_r(&self) -> f64 {
        match *self {
            RollingModel::None => 0.0,
            RollingModel::ConstantTorque { mu_r } | RollingModel::Epsd { mu_r, .. } => mu_r,
        }
    }

    pub fn is_on(&self) -> bool {
        !matches!(self, RollingModel::None)
    }

    /// Whether the model keeps a rolling history per contact (the spring of EPSD), so that
    /// pair and wall contacts need a rolling-history slot beside the tangential one.
    pub fn keeps_history(&self) -> bool {
        matches!(self, RollingModel::Epsd { .. })
    }

    pub(crate) fn validate(&self) -> Result<()> {
        let mu_r = self.mu_r();
        if !(mu_r >= 0.0 && mu_r.is_finite()) {
            return Err(invalid("mu_r", format!("must be ≥ 0, got {mu_r}")));
        }
        if let RollingModel::Epsd { eta_r, .. } = *self {
            if !(eta_r >= 0.0 && eta_r.is_finite()) {
                return Err(invalid("eta_r", format!("must be ≥ 0, got {eta_r}")));
            }
        }
        Ok(())
    }
}

/// Adhesion (cohesion), off when the surface energy is zero. A DMT-type constant pull
/// F_adh = 4π γ R_eff acts along the contact normal while two surfaces overlap, so a
/// contact needs a pull larger than F_adh to break.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Adhesion {
    /// Surface energy γ (J/m²); work of adhesion is 2γ.
    pub surface_energy_j_m2: f64,
}

impl Adhesion {
    pub fn pull_off_force(&self, r_eff: f64) -> f64 {
        4.0 * std::f64::consts::PI * self.surface_energy_j_m2 * r_eff
    }

    pub(crate) fn validate(&self) -> Result<()> {
        let g = self.surface_energy_j_m2;
        if !(g >= 0.0 && g.is_finite()) {
            return Err(invalid(
                "surface_energy_j_m2",
                format!("must be ≥ 0, got {g}"),
            ));
        }
        Ok(())
    }
}
