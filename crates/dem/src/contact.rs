//! The contact kernel shared by particle pairs and particle–wall contacts (eq 3.1), and the
//! closed-form relations between stiffness, damping, restitution and collision time.

use crate::params::{Adhesion, ContactLaw, RollingModel};
use crate::Vec3;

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

/// What one contact needs besides the law: geometry and kinematics at the current step.
pub(crate) struct ContactInput {
    /// Unit normal, pointing from j (or the wall) towards i.
    pub n: Vec3,
    /// Overlap δ > 0.
    pub delta: f64,
    /// v_i − v_j at the centres.
    pub v_rel: Vec3,
    /// r_i ω_i + r_j ω_j (for a wall r_i ω_i): gives the surface velocity at the contact.
    pub w_arm: Vec3,
    /// ω_i − ω_j, for rolling resistance.
    pub w_rel: Vec3,
    pub m_eff: f64,
    pub r_eff: f64,
    /// Reduced moment of inertia for rolling, 1 / (1/I_i' + 1/I_j') with I' = I + m r².
    pub i_roll: f64,
    /// 1/I_i + 1/I_j, used to keep the constant-torque model from reversing the rolling.
    pub inv_i_sum: f64,
    pub mu: f64,
}

/// Force on i and the torques on i and j (the torque on j of a wall contact is dropped).
pub(crate) struct ContactOutput {
    pub force: Vec3,
    /// n × F_t, so that the friction torque is −r (n × F_t) on either body.
    pub n_cross_ft: Vec3,
    /// Rolling-resistance torque on i (the opposite acts on j).
    pub m_roll: Vec3,
}

/// Projects a history vector onto the current tangent plane, so that a contact that turns
/// keeps only the tangential part of its stored displacement (as LAMMPS `gran/hooke/history`
/// does, without rescaling the length).
#[inline(always)]
fn rotate_into_plane(h: &mut Vec3, n: &Vec3) {
    let hn = h.dot(n);
    *h -= hn * n;
}

/// Eq 3.1 for one contact in overlap, updating its tangential (and rolling) history.
#[inline(always)]
pub(crate) fn hooke_history(
    c: &ContactInput,
    law: &ContactLaw,
    rolling: &RollingModel,
    adhesion: &Adhesion,
    dt: f64,
    shear: &mut Vec3,
    roll: Option<&mut Vec3>,
) -> ContactOutput {
    let n = c.n;
    let vn = c.v_rel.dot(&n);
    // Normal: elastic spring and dashpot, eq 3.1.
    let fn_scalar = law.kn * c.delta - c.m_eff * law.gamma_n * vn;
    let fn_mag = fn_scalar.abs();
    let mut force = fn_scalar * n;
    if adhesion.surface_energy_j_m2 > 0.0 {
        force -= adhesion.pull_off_force(c.r_eff) * n;
    }

    // Tangential: relative surface velocity at the contact point.
    let vt = c.v_rel - vn * n - c.w_arm.cross(&n);
    rotate_into_plane(shear, &n);
    *shear += vt * dt;
    let damp_t = c.m_eff * law.gamma_t;
    let mut ft = -law.kt * *shear - damp_t * vt;
    let ft2 = ft.norm_squared();
    let ft_max = c.mu * fn_mag;
    if ft2 > ft_max * ft_max {
        // Coulomb cap: scale the force to μ|Fn| and the spring to match, as LAMMPS does.
        let ft_mag = ft2.sqrt();
        if ft_mag > 0.0 {
            ft *= ft_max / ft_mag;
        }
        if law.kt > 0.0 {
            *shear = -(ft + damp_t * vt) / law.kt;
        } else {
            *shear = Vec3::zeros();
        }
    }
    force += ft;

    let mut m_roll = Vec3::zeros();
    match *rolling {
        RollingModel::None => {}
        RollingModel::ConstantTorque { mu_r } => {
            let wr = c.w_rel - c.w_rel.dot(&n) * n;
            let wr_mag = wr.norm();
            if wr_mag > 0.0 {
                let limit = mu_r * c.r_eff * fn_mag;
                // A torque that would stop the rolling within this step is cut to just stop it.
                let stop = wr_mag / (dt * c.inv_i_sum);
                m_roll = -(limit.min(stop) / wr_mag) * wr;
            }
        }
        RollingModel::Epsd { mu_r, eta_r } => {
            if let Some(mk) = roll {
                let wr = c.w_rel - c.w_rel.dot(&n) * n;
                let kr = 2.25 * law.kn * mu_r * mu_r * c.r_eff * c.r_eff;
                rotate_into_plane(mk, &n);
                *mk -= kr * dt * wr;
                let limit = mu_r * c.r_eff * fn_mag;
                let mk_mag = mk.norm();
                if mk_mag > limit {
                    *mk *= limit / mk_mag;
                    m_roll = *mk;
                } else {
                    let cr = eta_r * 2.0 * (c.i_roll * kr).sqrt();
                    m_roll = *mk - cr * wr;
                }
            }
        }
    }

    ContactOutput {
        force,
        n_cross_ft: n.cross(&ft),
        m_roll,
    }
}
