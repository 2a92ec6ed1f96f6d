//! Eq 3.1, written once: [`eq31`] is the normal and tangential law of every contact — the
//! batched plain pairs of `forces` call it lane by lane, and [`hooke_history`] (every wall
//! contact, and pairs when rolling resistance or adhesion is on) calls it before adding the
//! extensions. A change to the law made here reaches every contact; the test
//! `plain_and_extension_paths_agree_bitwise` (tests/it/physics.rs) holds the two paths together.

use crate::params::{Adhesion, ContactLaw, RollingModel};
use crate::Vec3;

/// The constants of eq 3.1 as every contact of a pass reads them.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Law {
    pub kn: f64,
    pub kt: f64,
    /// 1 / kt (0 for kt = 0). The Coulomb cap sets the spring from the capped force; a
    /// multiplication keeps that select cheap in vector lanes, where a division is not.
    pub inv_kt: f64,
    pub gamma_n: f64,
    pub gamma_t: f64,
    pub dt: f64,
}

impl Law {
    pub fn new(law: &ContactLaw, dt: f64) -> Self {
        Self {
            kn: law.kn,
            kt: law.kt,
            inv_kt: if law.kt > 0.0 { 1.0 / law.kt } else { 0.0 },
            gamma_n: law.gamma_n,
            gamma_t: law.gamma_t,
            dt,
        }
    }
}

/// One contact in overlap as eq 3.1 reads it, in components so that a batch of contacts can
/// run in vector lanes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Touch {
    /// Unit normal, pointing from j (or the wall) towards i.
    pub n: [f64; 3],
    /// Overlap δ > 0.
    pub delta: f64,
    /// v_i − v_j at the centres.
    pub v: [f64; 3],
    /// r_i ω_i + r_j ω_j (for a wall r_i ω_i): the rotation's share of the surface velocity.
    pub arm: [f64; 3],
    pub m_eff: f64,
    /// The Coulomb coefficient of this contact ([`crate::Friction::for_pair`], or the wall's).
    pub mu: f64,
}

/// What eq 3.1 gives for one contact.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Eq31 {
    /// Signed normal force along n: kn δ − m_eff γn v_n.
    pub fn_s: f64,
    /// Tangential force on i, |Ft| ≤ μ |Fn|.
    pub ft: [f64; 3],
    /// The tangential history after this step.
    pub shear: [f64; 3],
}

/// Eq 3.1 for one contact in overlap: the normal spring–dashpot, the tangential spring with
/// history (rotated into the current tangent plane without rescaling, as LAMMPS
/// `gran/hooke/history`) plus its dashpot, capped at μ|Fn| with the spring set to match.
///
/// Written without a branch (the cap is a select) so that the batched pair pass runs it in
/// vector registers; each result depends on this contact's inputs only, so a contact gives
/// the same numbers in any batch and through either path.
#[inline(always)]
pub(crate) fn eq31(law: &Law, c: &Touch, shear: [f64; 3]) -> Eq31 {
    let [nx, ny, nz] = c.n;
    let [vx, vy, vz] = c.v;
    let [ax, ay, az] = c.arm;
    let vn = vx * nx + vy * ny + vz * nz;
    let fn_s = law.kn * c.delta - c.m_eff * law.gamma_n * vn;
    // Surface velocity at the contact: v − vn n − (arm × n).
    let vtx = vx - vn * nx - (ay * nz - az * ny);
    let vty = vy - vn * ny - (az * nx - ax * nz);
    let vtz = vz - vn * nz - (ax * ny - ay * nx);
    // History rotated into the tangent plane, then advanced.
    let [sx, sy, sz] = shear;
    let sn = sx * nx + sy * ny + sz * nz;
    let sx = sx - sn * nx + vtx * law.dt;
    let sy = sy - sn * ny + vty * law.dt;
    let sz = sz - sn * nz + vtz * law.dt;
    let damp = c.m_eff * law.gamma_t;
    let ftx = -law.kt * sx - damp * vtx;
    let fty = -law.kt * sy - damp * vty;
    let ftz = -law.kt * sz - damp * vtz;
    let ft2 = ftx * ftx + fty * fty + ftz * ftz;
    let ft_max = c.mu * fn_s.abs();
    let slip = ft2 > ft_max * ft_max;
    // Coulomb cap: the force scaled to μ|Fn|, the spring set to match (ft2 > 0 here).
    let scale = if slip { ft_max / ft2.sqrt() } else { 1.0 };
    let (ftx, fty, ftz) = (ftx * scale, fty * scale, ftz * scale);
    let spring = |ft: f64, vt: f64, s: f64| {
        if slip {
            -(ft + damp * vt) * law.inv_kt
        } else {
            s
        }
    };
    Eq31 {
        fn_s,
        ft: [ftx, fty, ftz],
        shear: [
            spring(ftx, vtx, sx),
            spring(fty, vty, sy),
            spring(ftz, vtz, sz),
        ],
    }
}

/// What one contact needs for eq 3.1 with its extensions.
pub(crate) struct ContactInput {
    pub touch: Touch,
    /// ω_i − ω_j, for rolling resistance.
    pub w_rel: Vec3,
    pub r_eff: f64,
    /// Reduced moment of inertia for rolling, 1 / (1/I_i' + 1/I_j') with I' = I + m r².
    pub i_roll: f64,
    /// 1/I_i + 1/I_j, used to keep the constant-torque model from reversing the rolling.
    pub inv_i_sum: f64,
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

/// Eq 3.1 ([`eq31`]) for one contact in overlap plus the extensions (adhesion, rolling
/// resistance), updating its tangential (and rolling) history.
#[inline(always)]
pub(crate) fn hooke_history(
    c: &ContactInput,
    law: &Law,
    rolling: &RollingModel,
    adhesion: &Adhesion,
    shear: &mut Vec3,
    roll: Option<&mut Vec3>,
) -> ContactOutput {
    let dt = law.dt;
    let n = Vec3::from(c.touch.n);
    let e = eq31(law, &c.touch, (*shear).into());
    *shear = Vec3::from(e.shear);
    let ft = Vec3::from(e.ft);
    let fn_mag = e.fn_s.abs();
    let mut force = e.fn_s * n + ft;
    if adhesion.surface_energy_j_m2 > 0.0 {
        force -= adhesion.pull_off_force(c.r_eff) * n;
    }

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
            touch: Touch {
                n: [0.0, 1.0, 0.0],
                delta: 1e-6,
                v: [0.0; 3],
                arm: [0.0; 3],
                m_eff: 1e-4,
                mu: 0.5,
            },
            w_rel,
            r_eff: 1e-3,
            i_roll: 1.4e-4 * 1e-6,
            inv_i_sum: 1.0,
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
        let l = Law::new(&law(), 1e-6);
        hooke_history(c, &l, &EPSD, &a, &mut shear, Some(mk)).m_roll
    }

    /// The rolling torque never exceeds μr R_eff |Fn|, not even in a fresh contact whose
    /// spring is still empty and whose dashpot alone would be many times the cap.
    #[test]
    fn epsd_torque_is_capped_with_its_dashpot() {
        let c = input(Vec3::new(0.0, 0.0, 50.0));
        let limit = 0.1 * c.r_eff * law().kn * c.touch.delta;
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
