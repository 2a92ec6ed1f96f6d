//! The force pass: pair forces ([`crate::forces::pair_pass`]), then the wall contacts and the
//! integration, fused per chunk of particles so that each is read once per step.

use super::*;

impl System {
    /// Pair forces ([`forces::pair_pass`]), then per particle: the walls and the second half
    /// kick (unless `pass` is [`Pass::ForceOnly`]), and with [`Pass::KickAndNext`] the next
    /// step's first half kick and drift (whose report it returns). Every step runs the same blocks in the same order on any number of threads.
    pub(super) fn compute_forces(&mut self, pass: Pass) -> Option<DriftOut> {
        let fuse_next = pass == Pass::KickAndNext;
        let kick = pass != Pass::ForceOnly;
        let t0 = Instant::now();
        let periods = self.periods();
        let n = self.p.len();
        if self.bodies.len() != n || self.spheres.len() != n || self.acc.len() != n {
            self.refill_bodies();
        }
        let (pass, home_rows) = forces::pair_pass(
            &self.spheres,
            &self.bodies,
            &mut self.acc,
            &mut self.nl,
            &self.cfg,
            periods,
            self.listing,
        );
        self.contacts = pass.contacts;
        let t1 = Instant::now();
        let cfg = &self.cfg;
        let walls = &self.walls;
        let nw = walls.len();
        let wall_mask = &self.wall_mask;
        let step = StepConsts::of(cfg);
        let law = Law::new(&cfg.law, cfg.dt);
        let wall_roll_on = !self.wall_roll.is_empty();
        // Plain wall contacts run batched, per chunk, before the chunk's kicks.
        let batched_walls = !forces::has_extensions(cfg);
        let nchunks = n.div_ceil(CHUNK);
        let pp = &mut self.p;
        let x_ref = &self.nl.x_ref;
        let wall_roll_parts = chunks_or_empty(&mut self.wall_roll, CHUNK * nw, nchunks);
        let wall_shear_parts = chunks_or_empty(&mut self.wall_shear, CHUNK * nw, nchunks);
        let body_parts = chunks_or_empty(&mut self.bodies, CHUNK, nchunks);
        let sphere_parts = chunks_or_empty(&mut self.spheres, CHUNK, nchunks);
        // One task per chunk, each thread starting on the rows it summed the forces of.
        let mut tasks: Vec<ChunkTask<'_>> = pp
            .force
            .chunks_mut(CHUNK)
            .zip(pp.torque.chunks_mut(CHUNK))
            .zip(pp.vel.chunks_mut(CHUNK))
            .zip(pp.omega.chunks_mut(CHUNK))
            .zip(pp.pos.chunks_mut(CHUNK))
            .zip(wall_shear_parts)
            .zip(wall_roll_parts)
            .zip(self.acc.chunks_mut(CHUNK))
            .zip(body_parts)
            .zip(sphere_parts)
            .enumerate()
            .map(
                |(
                    c,
                    (
                        ((((((((force, torque), vel), omega), pos), wshear), wroll), acc), bodies),
                        spheres,
                    ),
                )| ChunkTask {
                    c,
                    force,
                    torque,
                    vel,
                    omega,
                    pos,
                    wshear,
                    wroll,
                    acc,
                    bodies,
                    spheres,
                    out: (0.0, DriftOut::default()),
                },
            )
            .collect();
        let home = crate::team::chunk_homes(&home_rows, CHUNK, tasks.len());
        let ctx = ChunkCtx {
            cfg,
            walls,
            wall_mask,
            law: &law,
            step,
            x_ref,
            batched_walls,
            wall_roll_on,
            kick,
            fuse_next,
        };
        crate::team::run_homes(
            &mut tasks,
            &home,
            &|| (),
            &|_: &mut (), task: &mut ChunkTask<'_>| run_chunk(&ctx, task),
        );
        let t2 = Instant::now();
        self.stats.max_overlap_over_d = self.stats.max_overlap_over_d.max(pass.max_overlap_over_d);
        // In chunk order, whoever ran them: the flux is a sum.
        let mut drift = DriftOut::default();
        for (m, d) in tasks.into_iter().map(|t| t.out) {
            self.stats.max_overlap_over_d = self.stats.max_overlap_over_d.max(m);
            drift = drift.merge(d);
        }
        self.stats.times.pair_force_s += (t1 - t0).as_secs_f64();
        self.stats.times.gather_wall_s += (t2 - t1).as_secs_f64();
        self.copies_ahead = fuse_next;
        fuse_next.then_some(drift)
    }
}

/// One chunk of the per-particle pass: its particles' slices and what it reports.
struct ChunkTask<'a> {
    c: usize,
    force: &'a mut [Vec3],
    torque: &'a mut [Vec3],
    vel: &'a mut [Vec3],
    omega: &'a mut [Vec3],
    pos: &'a mut [Vec3],
    wshear: &'a mut [Vec3],
    wroll: &'a mut [Vec3],
    acc: &'a mut [Acc],
    bodies: &'a mut [Body],
    spheres: &'a mut [Sphere],
    /// Largest wall overlap / d, and the next step's drift.
    out: (f64, DriftOut),
}

/// What every chunk of the per-particle pass reads.
struct ChunkCtx<'a> {
    cfg: &'a SystemConfig,
    walls: &'a [Wall],
    wall_mask: &'a [u16],
    law: &'a Law,
    step: StepConsts,
    x_ref: &'a [Vec3],
    batched_walls: bool,
    wall_roll_on: bool,
    kick: bool,
    fuse_next: bool,
}

/// One chunk of the per-particle pass: its wall contacts, the second half kick and, with the
/// next step fused, its first half kick and drift.
///
/// Compiled for AVX-512, for AVX2 and for the baseline, chosen at run time: the arithmetic is
/// scalar and unfused in every build (nothing is contracted into a fused multiply-add), so the
/// three give the same bits; the wider builds only schedule it better (the pass took 10 %
/// less than the baseline build, timed in one process, alternating 500 steps at a time).
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx2+fma", "x86_64+avx2+fma",))]
fn run_chunk(ctx: &ChunkCtx<'_>, task: &mut ChunkTask<'_>) {
    let nw = ctx.walls.len();
    let ChunkTask {
        c,
        ref mut force,
        ref mut torque,
        ref mut vel,
        ref mut omega,
        ref mut pos,
        ref mut wshear,
        ref mut wroll,
        ref mut acc,
        ref mut bodies,
        ref mut spheres,
        ..
    } = *task;
    let base = c * CHUNK;
    let mut max_ov: f64 = 0.0;
    let mut drift = DriftOut::default();
    if ctx.batched_walls {
        let chunk = forces::WallChunk {
            spheres,
            bodies,
            masks: ctx.wall_mask.get(base..base + force.len()).unwrap_or(&[]),
            walls: ctx.walls,
            law: ctx.law,
        };
        max_ov = forces::walls_batched(&chunk, acc, wshear);
    }
    for k in 0..force.len() {
        let i = base + k;
        // Taken, and zeroed for the next pass.
        let Acc { mut f, mut t } = std::mem::take(&mut acc[k]);
        // Within a run the motion lives in the kernel's records alone: this
        // pass reads and writes 200 bytes a bead instead of 400.
        let (body, sphere) = (&mut bodies[k], &mut spheres[k]);
        let (ri, im, ii) = (sphere.r, body.im, body.ii);
        // Only the walls that were within reach at the last rebuild (the others'
        // histories are zero): most beads touch none.
        let mut mask = if ctx.batched_walls {
            0
        } else {
            ctx.wall_mask.get(i).copied().unwrap_or(0)
        };
        while mask != 0 {
            let w = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let wall = &ctx.walls[w];
            let hs = &mut wshear[k * nw + w];
            let Some((dist, nrm)) = wall.separation_within(&sphere.x, ri) else {
                if *hs != Vec3::zeros() {
                    *hs = Vec3::zeros();
                }
                if ctx.wall_roll_on {
                    wroll[k * nw + w] = Vec3::zeros();
                }
                continue;
            };
            let delta = ri - dist;
            max_ov = max_ov.max(0.5 * delta / ri);
            let m = 1.0 / im;
            let input = ContactInput {
                touch: Touch {
                    n: nrm.into(),
                    delta,
                    v: body.v.into(),
                    arm: (ri * body.w).into(),
                    m_eff: m,
                    mu: wall.mu,
                },
                w_rel: body.w,
                r_eff: ri,
                i_roll: 1.0 / ii + m * ri * ri,
                inv_i_sum: ii,
            };
            let out = hooke_history(
                &input,
                ctx.law,
                &ctx.cfg.rolling,
                &ctx.cfg.adhesion,
                hs,
                if ctx.wall_roll_on {
                    Some(&mut wroll[k * nw + w])
                } else {
                    None
                },
            );
            f += out.force;
            t += -ri * out.n_cross_ft + out.m_roll;
        }
        if im > 0.0 && ctx.kick {
            let forcing = (f, t, im, ii);
            half_kick(ctx.step, forcing, &mut body.v, &mut body.w);
            if ctx.fuse_next {
                let motion = (&mut sphere.x, &mut body.v, &mut body.w);
                kick_drift_one(ctx.step, forcing, motion, &ctx.x_ref[i], &mut drift);
            }
        }
        // At the end of a call the particles get the state, and the force
        // for the next call's first kick.
        if !ctx.fuse_next {
            force[k] = f;
            torque[k] = t;
            (pos[k], vel[k], omega[k]) = (sphere.x, body.v, body.w);
        }
    }
    task.out = (max_ov, drift);
}
