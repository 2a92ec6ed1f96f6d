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
                // Spring plus dashpot, capped together at μr R_eff |Fn| with the spring set to
                // match, as the tangential force above. Capping the spring alone (Ai et al.
                // 2011, model C) lets a fresh rolling contact add the dashpot on top of the
                // cap while its spring fills, an angular impulse of about cap · cr/kr per
                // contact (1.5 ms of the cap for mean beads), so μr would no longer be the
                // bound on the rolling torque. LAMMPS's `rolling sds` caps the sum too.
                let limit = mu_r * c.r_eff * fn_mag;
                let cr = eta_r * 2.0 * (c.i_roll * kr).sqrt();
                m_roll = *mk - cr * wr;
                let m2 = m_roll.norm_squared();
                if m2 > limit * limit {
                    m_roll *= limit / m2.sqrt();
                    *mk = m_roll + cr * wr;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn input(w_rel: Vec3) -> ContactInput {
        ContactInput {
            n: Vec3::y(),
            delta: 1e-6,
            v_rel: Vec3::zeros(),
            w_arm: Vec3::zeros(),
            w_rel,
            m_eff: 1e-4,
            r_eff: 1e-3,
            i_roll: 1.4e-4 * 1e-6,
            inv_i_sum: 1.0,
            mu: 0.5,
        }
    }

    fn law() -> ContactLaw {
        ContactLaw {
            kn: 500.0,
            kt: 250.0,
            gamma_n: 1e3,
            gamma_t: 5e2,
        }
    }

    const EPSD: RollingModel = RollingModel::Epsd {
        mu_r: 0.1,
        eta_r: 0.3,
    };

    fn roll_step(c: &ContactInput, mk: &mut Vec3) -> Vec3 {
        let mut shear = Vec3::zeros();
        let a = Adhesion::default();
        hooke_history(c, &law(), &EPSD, &a, 1e-6, &mut shear, Some(mk)).m_roll
    }

    /// The rolling torque never exceeds μr R_eff |Fn|, not even in a fresh contact whose
    /// spring is still empty and whose dashpot alone would be many times the cap.
    #[test]
    fn epsd_torque_is_capped_with_its_dashpot() {
        let c = input(Vec3::new(0.0, 0.0, 50.0));
        let limit = 0.1 * c.r_eff * law().kn * c.delta;
        let mut mk = Vec3::zeros();
        for step in 0..200 {
            let m = roll_step(&c, &mut mk);
            assert!(
                m.norm() <= limit * (1.0 + 1e-12),
                "step {step}: {m} > {limit}"
            );
            // Steady rolling: the torque sits at the cap and opposes the rolling.
            assert!((m.norm() / limit - 1.0).abs() < 1e-12 && m.z < 0.0, "{m}");
        }
    }

    /// Below the cap the law is the spring plus the dashpot, and the spring holds a small
    /// rotation elastically (the torque of a stopped contact is kr θ).
    #[test]
    fn epsd_below_the_cap_is_spring_and_dashpot() {
        let slow = input(Vec3::new(0.0, 0.0, 1e-3));
        let (l, dt) = (law(), 1e-6);
        let kr = 2.25 * l.kn * 0.01 * slow.r_eff * slow.r_eff;
        let cr = 0.3 * 2.0 * (slow.i_roll * kr).sqrt();
        let mut mk = Vec3::zeros();
        let m = roll_step(&slow, &mut mk);
        let expect = -(kr * dt + cr) * 1e-3;
        assert!((m.z / expect - 1.0).abs() < 1e-12, "{} vs {expect}", m.z);
        let stopped = input(Vec3::zeros());
        let held = roll_step(&stopped, &mut mk);
        assert!((held.z / (-kr * dt * 1e-3) - 1.0).abs() < 1e-12, "{held}");
    }
}
