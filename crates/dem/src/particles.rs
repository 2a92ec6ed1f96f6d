//! Structure-of-arrays particle storage.

use crate::Vec3;
use rayon::prelude::*;

/// Particles per task of a parallel gather.
pub(crate) const GATHER_MIN: usize = 1024;

/// Moment of inertia of a solid sphere is `SPHERE_INERTIA_FACTOR · m r²`.
pub const SPHERE_INERTIA_FACTOR: f64 = 0.4;

/// Spheres, one entry per index in every array. A particle with `inv_mass == 0` is fixed
/// (grit glued to a wall): it never moves and gives a contact the mobile particle's mass.
#[derive(Clone, Debug, Default)]
pub struct Particles {
    pub pos: Vec<Vec3>,
    pub vel: Vec<Vec3>,
    pub omega: Vec<Vec3>,
    pub force: Vec<Vec3>,
    pub torque: Vec<Vec3>,
    pub radius: Vec<f64>,
    pub inv_mass: Vec<f64>,
    pub inv_inertia: Vec<f64>,
    /// Stable identity; the engine reorders particles for locality and keeps this with them.
    pub id: Vec<u32>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Adds a mobile solid sphere of radius `r` and density `rho` at rest.
    pub fn push_sphere(&mut self, pos: Vec3, r: f64, rho: f64) -> u32 {
        let m = rho * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        self.push_raw(
            pos,
            Vec3::zeros(),
            r,
            1.0 / m,
            1.0 / (SPHERE_INERTIA_FACTOR * m * r * r),
        )
    }

    /// Adds a fixed sphere (infinite mass and inertia).
    pub fn push_fixed(&mut self, pos: Vec3, r: f64) -> u32 {
        self.push_raw(pos, Vec3::zeros(), r, 0.0, 0.0)
    }

    pub fn push_raw(
        &mut self,
        pos: Vec3,
        vel: Vec3,
        r: f64,
        inv_mass: f64,
        inv_inertia: f64,
    ) -> u32 {
        let id = self.pos.len() as u32;
        self.pos.push(pos);
        self.vel.push(vel);
        self.omega.push(Vec3::zeros());
        self.force.push(Vec3::zeros());
        self.torque.push(Vec3::zeros());
        self.radius.push(r);
        self.inv_mass.push(inv_mass);
        self.inv_inertia.push(inv_inertia);
        self.id.push(id);
        id
    }

    pub fn is_fixed(&self, i: usize) -> bool {
        self.inv_mass[i] == 0.0
    }

    pub fn mass(&self, i: usize) -> f64 {
        if self.inv_mass[i] > 0.0 {
            1.0 / self.inv_mass[i]
        } else {
            f64::INFINITY
        }
    }

    /// Reorders every array so that new index `k` holds old particle `perm[k]`.
    ///
    /// Each array is gathered in parallel on the current pool, into the memory the array
    /// before it of the same type gave up (fresh pages for every array cost more than the
    /// gather): a sort moves every array, and serially it was the longest stretch of a
    /// rebuild.
    pub(crate) fn permute(&mut self, perm: &[u32]) {
        fn apply<T: Copy + Send + Sync>(v: &mut Vec<T>, perm: &[u32], spare: &mut Vec<T>) {
            perm.par_iter()
                .with_min_len(GATHER_MIN)
                .map(|&p| v[p as usize])
                .collect_into_vec(spare);
            std::mem::swap(v, spare);
        }
        let (mut v3, mut f, mut u) = (Vec::new(), Vec::new(), Vec::new());
        for v in [
            &mut self.pos,
            &mut self.vel,
            &mut self.omega,
            &mut self.force,
            &mut self.torque,
        ] {
            apply(v, perm, &mut v3);
        }
        for v in [&mut self.radius, &mut self.inv_mass, &mut self.inv_inertia] {
            apply(v, perm, &mut f);
        }
        apply(&mut self.id, perm, &mut u);
    }

    /// Bytes of per-particle state held here.
    pub fn bytes_per_particle() -> usize {
        5 * std::mem::size_of::<Vec3>()
            + 3 * std::mem::size_of::<f64>()
            + std::mem::size_of::<u32>()
    }
}
