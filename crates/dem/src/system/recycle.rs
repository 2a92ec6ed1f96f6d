//! Re-insertion of discharged particles at a free place of the feed box (the recycling that
//! keeps a hopper discharging at a steady head).

use super::*;

impl System {
    /// Puts each particle just moved to the top of a [`RecycleMode::Reinsert`] column
    /// (`moved`, ascending, already at its depth below `y_hi`) at a random (x, z) of the feed
    /// box where it overlaps no other particle, in index order. The draws come from the
    /// particle's id, the step and the try, so the result does not depend on the thread count
    /// or on how the particles are numbered. A particle that finds no free position in
    /// [`REINSERT_TRIES`] keeps its last and is raised over every particle it overlaps, which
    /// always ends: raising only goes up, over a finite set of particles.
    pub(super) fn reinsert(&mut self, moved: &[u32], (x0, x1): (f64, f64), (z0, z1): (f64, f64)) {
        let periods = self.periods();
        let r_max = self.max_r;
        let step = self.stats.steps;
        let p = &self.p;
        // Nothing below this can reach a moved particle, where it is put or raised to.
        let floor = moved
            .iter()
            .map(|&i| p.pos[i as usize].y - p.radius[i as usize] - r_max)
            .fold(f64::INFINITY, f64::min);
        let near: Vec<u32> = (0..p.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .filter(|&j| p.pos[j].y >= floor)
            .map(|j| j as u32)
            .collect();
        let overlapping = |p: &Particles, i: usize, xi: Vec3| -> Vec<usize> {
            near.iter()
                .map(|&j| j as usize)
                .filter(|&j| {
                    let mut d = xi - p.pos[j];
                    min_image(&mut d, &periods);
                    let rs = p.radius[i] + p.radius[j];
                    j != i && d.norm_squared() < rs * rs
                })
                .collect()
        };
        for &i in moved {
            let i = i as usize;
            let ri = self.p.radius[i];
            let mut xi = self.p.pos[i];
            let mut free = false;
            for t in 0..REINSERT_TRIES {
                let (u, w) = unit_pair(self.p.id[i], step, t);
                xi.x = x0 + ri + u * (x1 - x0 - 2.0 * ri).max(0.0);
                xi.z = z0 + ri + w * (z1 - z0 - 2.0 * ri).max(0.0);
                if overlapping(&self.p, i, xi).is_empty() {
                    free = true;
                    self.stats.reinsert_retries += u64::from(t);
                    break;
                }
            }
            if !free {
                self.stats.reinsert_retries += u64::from(REINSERT_TRIES - 1);
                self.stats.reinsert_raised += 1;
                loop {
                    let lift = overlapping(&self.p, i, xi)
                        .into_iter()
                        .map(|j| {
                            let mut d = xi - self.p.pos[j];
                            min_image(&mut d, &periods);
                            let rs = ri + self.p.radius[j];
                            self.p.pos[j].y + (rs * rs - d.x * d.x - d.z * d.z).max(0.0).sqrt()
                        })
                        .fold(f64::NEG_INFINITY, f64::max);
                    if lift == f64::NEG_INFINITY {
                        break;
                    }
                    // Just clear of the highest: a relative nudge keeps the loop going up.
                    xi.y = lift.max(xi.y) + 1e-9 * ri;
                }
            }
            self.p.pos[i] = xi;
        }
    }
}

/// Two uniform numbers in [0, 1) for try `t` of re-inserting particle `id` at step `step`:
/// SplitMix64 of the three, so a draw depends on nothing else.
pub(super) fn unit_pair(id: u32, step: u64, t: u32) -> (f64, f64) {
    let mut z = (u64::from(id) << 32 | u64::from(t))
        ^ step.wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ 0x2545_f491_4f6c_dd1d;
    let mut next = || {
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut x = z;
        x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        x ^= x >> 31;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let u = next();
    (u, next())
}
