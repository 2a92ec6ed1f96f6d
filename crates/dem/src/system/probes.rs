//! What tests, `bench` and snapshots read of a system between steps: energies, the deepest
//! contact, pair and per-particle contact counts, memory.

use super::*;

impl System {
    /// Translational plus rotational kinetic energy of the mobile particles (J).
    pub fn kinetic_energy(&self) -> f64 {
        let mut e = 0.0;
        for i in 0..self.p.len() {
            let im = self.p.inv_mass[i];
            if im > 0.0 {
                e += 0.5 * self.p.vel[i].norm_squared() / im;
                e += 0.5 * self.p.omega[i].norm_squared() / self.p.inv_inertia[i];
            }
        }
        e
    }

    /// Energy stored in the normal springs of all contacts, ½ kn δ² each (J).
    pub fn normal_spring_energy(&self) -> f64 {
        let kn = self.cfg.law.kn;
        let periods = self.periods();
        let mut e = 0.0;
        for i in 0..self.p.len() {
            for k in self.nl.offsets[i] as usize..self.nl.offsets[i + 1] as usize {
                let j = self.nl.j[k] as usize;
                let mut d = self.p.pos[i] - self.p.pos[j];
                min_image(&mut d, &periods);
                let delta = self.p.radius[i] + self.p.radius[j] - d.norm();
                if delta > 0.0 {
                    e += 0.5 * kn * delta * delta;
                }
            }
            if self.p.inv_mass[i] > 0.0 {
                for w in self.walls.iter().filter(|w| w.enabled) {
                    if let Some((dist, _)) = w.separation(&self.p.pos[i]) {
                        let delta = self.p.radius[i] - dist;
                        if delta > 0.0 {
                            e += 0.5 * kn * delta * delta;
                        }
                    }
                }
            }
        }
        e
    }

    /// Gravitational potential energy −Σ m g·x of the mobile particles (J).
    pub fn gravity_energy(&self) -> f64 {
        let g = self.cfg.gravity;
        (0..self.p.len())
            .filter(|&i| self.p.inv_mass[i] > 0.0)
            .map(|i| -g.dot(&self.p.pos[i]) / self.p.inv_mass[i])
            .sum()
    }

    /// The deepest contact now: (i, Some(j) or None for a wall with its index, overlap / d).
    pub fn deepest_contact(&self) -> Option<(usize, Option<usize>, Option<usize>, f64)> {
        let periods = self.periods();
        let mut best: Option<(usize, Option<usize>, Option<usize>, f64)> = None;
        let mut consider = |c: (usize, Option<usize>, Option<usize>, f64)| {
            if best.is_none_or(|b| c.3 > b.3) {
                best = Some(c);
            }
        };
        for i in 0..self.p.len() {
            for k in self.nl.offsets[i] as usize..self.nl.offsets[i + 1] as usize {
                let j = self.nl.j[k] as usize;
                let mut d = self.p.pos[i] - self.p.pos[j];
                min_image(&mut d, &periods);
                let rs = self.p.radius[i] + self.p.radius[j];
                let delta = rs - d.norm();
                if delta > 0.0 {
                    consider((i, Some(j), None, delta / rs));
                }
            }
            if self.p.inv_mass[i] > 0.0 {
                for (w, wall) in self.walls.iter().enumerate().filter(|(_, w)| w.enabled) {
                    if let Some((dist, _)) = wall.separation(&self.p.pos[i]) {
                        let delta = self.p.radius[i] - dist;
                        if delta > 0.0 {
                            consider((i, None, Some(w), 0.5 * delta / self.p.radius[i]));
                        }
                    }
                }
            }
        }
        best
    }

    /// Per particle, the contacts it has now: overlapping particles (through the periodic
    /// boundaries too) and enabled walls, as [`System::deepest_contact`] finds them. For
    /// snapshots (a coordination number to colour by); it reads, never changes, the state.
    pub fn contact_counts(&self) -> Vec<u32> {
        let periods = self.periods();
        let mut n = vec![0u32; self.p.len()];
        for i in 0..self.p.len() {
            for k in self.nl.offsets[i] as usize..self.nl.offsets[i + 1] as usize {
                let j = self.nl.j[k] as usize;
                let mut d = self.p.pos[i] - self.p.pos[j];
                min_image(&mut d, &periods);
                if d.norm() < self.p.radius[i] + self.p.radius[j] {
                    n[i] += 1;
                    n[j] += 1;
                }
            }
            if self.p.inv_mass[i] > 0.0 {
                for wall in self.walls.iter().filter(|w| w.enabled) {
                    if let Some((dist, _)) = wall.separation(&self.p.pos[i]) {
                        if dist < self.p.radius[i] {
                            n[i] += 1;
                        }
                    }
                }
            }
        }
        n
    }

    /// Number of entries in the neighbour list and of those in contact.
    pub fn pair_counts(&self) -> (usize, usize) {
        (self.nl.j.len(), self.contacts)
    }

    /// Heap bytes held for the particles, lists and histories.
    pub fn memory_bytes(&self) -> usize {
        let v3 = std::mem::size_of::<Vec3>();
        let n = self.p.len();
        n * Particles::bytes_per_particle()
            + (self.nl.j.capacity() + self.nl.row_of.capacity()) * 4
            + self.nl.shear.capacity() * v3
            + self.nl.roll.capacity() * v3
            + (self.nl.offsets.capacity() + self.nl.split.capacity()) * 4
            + self.nl.far_rows.capacity() * 4
            + self.nl.x_ref.capacity() * v3
            + self.spheres.capacity() * std::mem::size_of::<Sphere>()
            + self.bodies.capacity() * std::mem::size_of::<Body>()
            + self.acc.capacity() * std::mem::size_of::<Acc>()
            + self.wall_mask.capacity() * 2
            + (self.wall_shear.capacity() + self.wall_roll.capacity()) * v3
    }
}
