//! Neighbour lists: the rebuild (periodic shifts, the spatial sort, the histories carried
//! along), the kernel's packed copies of the particles, the per-particle wall masks.

use super::*;

impl System {
    /// Applies periodic shifts, optionally reorders particles along the grid, and rebuilds
    /// the lists, carrying the contact history over.
    pub(super) fn rebuild(&mut self) {
        self.sync_particles();
        self.need_rebuild = false;
        self.stats.rebuilds += 1;
        // Per particle and independent, so in parallel: on two threads a rebuild's serial
        // tail is what the second core waits for.
        let (recycle, periodic_z) = (self.cfg.domain.recycle_y, self.cfg.domain.periodic_z);
        if let Some(rc) = recycle {
            // The indices of the particles that left at the bottom, ascending (so that the
            // placement below is the same on any thread count).
            let lo = rc.y_lo;
            let p = &self.p;
            let fallen: Vec<u32> = (0..p.len())
                .into_par_iter()
                .with_min_len(CHUNK)
                .filter(|&i| p.inv_mass[i] > 0.0 && p.pos[i].y < lo)
                .map(|i| i as u32)
                .collect();
            let shift = rc.y_hi - rc.y_lo;
            for &i in &fallen {
                self.p.pos[i as usize].y += shift;
            }
            if let (RecycleMode::Reinsert { x, z }, false) = (rc.mode, fallen.is_empty()) {
                self.reinsert(&fallen, x, z);
            }
            self.stats.recycled += fallen.len() as u64;
        }
        if let Some((z0, z1)) = periodic_z {
            let l = z1 - z0;
            self.p.pos.par_iter_mut().with_min_len(CHUNK).for_each(|x| {
                if x.z < z0 || x.z >= z1 {
                    x.z -= l * ((x.z - z0) / l).floor();
                }
            });
        }
        let h = 2.0 * self.max_r + self.cfg.skin;
        let periods = self.periods();
        let mut grid = CellGrid::build(&self.p.pos, h, periods);
        let sort_now = self.cfg.sort_every > 0
            && (self.stats.rebuilds == 1
                || self
                    .stats
                    .rebuilds
                    .is_multiple_of(self.cfg.sort_every as u64));
        let mut renumbered: Option<(Vec<u32>, Vec<u32>)> = None;
        if sort_now {
            let perm = std::mem::take(&mut grid.order);
            let mut inv = vec![0u32; perm.len()];
            for (new, &old) in perm.iter().enumerate() {
                inv[old as usize] = new as u32;
            }
            self.p.permute(&perm);
            let nw = self.walls.len();
            // Each particle's run of wall histories, gathered as the particles' arrays are.
            let mut spare: Vec<Vec3> = Vec::new();
            for h in [&mut self.wall_shear, &mut self.wall_roll] {
                if h.is_empty() || nw == 0 {
                    continue;
                }
                spare.clear();
                spare.resize(h.len(), Vec3::zeros());
                let src = &*h;
                spare
                    .par_chunks_mut(nw)
                    .zip(perm.par_iter())
                    .with_min_len(crate::particles::GATHER_MIN)
                    .for_each(|(to, &old)| {
                        to.copy_from_slice(&src[old as usize * nw..(old as usize + 1) * nw]);
                    });
                std::mem::swap(h, &mut spare);
            }
            // The cell runs now hold consecutive new indices.
            grid.renumbered();
            self.stats.sorts += 1;
            renumbered = Some((perm, inv));
        }
        let bp = BuildParams {
            pos: &self.p.pos,
            radius: &self.p.radius,
            inv_mass: &self.p.inv_mass,
            skin: self.cfg.skin,
            periods,
            has_roll: self.cfg.rolling.keeps_history(),
            wide: self.listing.runs_wide(),
        };
        let old = std::mem::take(&mut self.nl);
        let renumbering =
            renumbered
                .as_ref()
                .map(|(new_to_old, old_to_new)| neighbor::Renumbering {
                    new_to_old,
                    old_to_new,
                });
        self.nl = neighbor::rebuild(&bp, &grid, old, renumbering, &self.pool);
        self.rebuild_wall_masks();
        self.refill_bodies();
    }

    /// Brings `p` up to date with the kernel's records after fused passes moved only those.
    pub(super) fn sync_particles(&mut self) {
        if !self.copies_ahead {
            return;
        }
        self.copies_ahead = false;
        let p = &mut self.p;
        p.pos
            .par_iter_mut()
            .zip(p.vel.par_iter_mut())
            .zip(p.omega.par_iter_mut())
            .zip(self.bodies.par_iter().zip(self.spheres.par_iter()))
            .with_min_len(CHUNK)
            .for_each(|(((x, v), w), (b, sp))| {
                (*x, *v, *w) = (sp.x, b.v, b.w);
            });
    }

    /// Copies the particles into the pair kernel's records (after a rebuild has moved or
    /// reordered them; between rebuilds the kick–drift keeps them current) and zeroes the
    /// force sums.
    pub(super) fn refill_bodies(&mut self) {
        let p = &self.p;
        (0..p.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| {
                let sphere = Sphere {
                    x: p.pos[i],
                    r: p.radius[i],
                };
                let body = Body {
                    v: p.vel[i],
                    im: p.inv_mass[i],
                    w: p.omega[i],
                    ii: p.inv_inertia[i],
                };
                (sphere, body)
            })
            .unzip_into_vecs(&mut self.spheres, &mut self.bodies);
        self.acc.clear();
        self.acc.resize(p.len(), Acc::default());
    }

    /// Marks, per mobile particle, the enabled walls within r + skin of it, and clears the
    /// history of the others. Between rebuilds no particle moves more than half the skin, so
    /// a wall left out cannot be touched before the next rebuild.
    pub(super) fn rebuild_wall_masks(&mut self) {
        let nw = self.walls.len();
        let reach = self.cfg.skin;
        let (walls, p) = (&self.walls, &self.p);
        let n = p.len();
        let nchunks = n.div_ceil(CHUNK);
        self.wall_mask.resize(n, 0);
        let shear_parts = chunks_or_empty(&mut self.wall_shear, CHUNK * nw.max(1), nchunks);
        let roll_parts = chunks_or_empty(&mut self.wall_roll, CHUNK * nw.max(1), nchunks);
        // Per particle and independent, in one parallel pass (a rebuild's serial tail, and
        // each fork-join, is what a second core waits for).
        self.wall_mask
            .par_chunks_mut(CHUNK)
            .zip(shear_parts)
            .zip(roll_parts)
            .enumerate()
            .for_each(|(c, ((masks, shear), roll))| {
                for (k, mask) in masks.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    let mut m = 0u16;
                    if p.inv_mass[i] != 0.0 {
                        for (w, wall) in walls.iter().enumerate() {
                            if wall.enabled
                                && wall
                                    .separation_within(&p.pos[i], p.radius[i] + reach)
                                    .is_some()
                            {
                                m |= 1 << w;
                            }
                        }
                    }
                    *mask = m;
                    for hist in [&mut *shear, &mut *roll] {
                        let Some(h) = hist.get_mut(k * nw..(k + 1) * nw) else {
                            continue;
                        };
                        for (w, h) in h.iter_mut().enumerate() {
                            if m & (1 << w) == 0 && *h != Vec3::zeros() {
                                *h = Vec3::zeros();
                            }
                        }
                    }
                }
            });
    }
}
