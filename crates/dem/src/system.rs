//! The stepping system: velocity-Verlet integration of translation and rotation, contact
//! forces from the neighbour list and the walls, periodic boundaries, diagnostics.

use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::contact::{hooke_history, ContactInput, Law, Touch};
use crate::error::{invalid, Result};
use crate::forces::{self, Acc, Body, Sphere};
use crate::neighbor::{self, min_image, BuildParams, CellGrid, NeighborList, Periods, CHUNK};
use crate::params::{Adhesion, ContactLaw, Friction, RollingModel};
use crate::particles::Particles;
use crate::walls::Wall;
use crate::Vec3;

/// Walls per system (each particle keeps a bit mask of those within reach).
pub const MAX_WALLS: usize = 16;

/// Boundaries that are not walls.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Domain {
    /// `(z0, z1)`: periodic in z over [z0, z1) (a hopper without front and back walls).
    pub periodic_z: Option<(f64, f64)>,
    /// A recycled vertical column: particles that fall below `y_lo` come back at the top.
    pub recycle_y: Option<Recycle>,
}

/// A column recycled in y: a particle that falls below `y_lo` comes back at the top, with its
/// velocity and spin, at the next neighbour rebuild.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recycle {
    pub y_lo: f64,
    pub y_hi: f64,
    pub mode: RecycleMode,
}

/// What joins the bottom of a recycled column to its top.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecycleMode {
    /// A periodic box, as LAMMPS's `boundary p`: a particle is moved up by `y_hi − y_lo`, and
    /// contacts use the nearest image, so particles just below `y_lo` touch those just below
    /// `y_hi`. In a hopper this couples the exit jet to the feed (issue 14: the beads landing
    /// at the top press on the jet through the period and throttle the outlet unless the
    /// free-fall gap is long); kept for periodic flows such as chutes, and for the study that
    /// replaced it.
    Periodic,
    /// A re-insertion that is not periodic: y is an open axis, so no contact can join the
    /// bottom of the column to its top. A particle that leaves is put back at the depth below
    /// `y_hi` that it had fallen below `y_lo`, at a random (x, z) in the feed box
    /// `x0..x1 × z0..z1` (its centre a radius inside it) where it overlaps nothing: a rain
    /// over the top. Why not the periodic image: the stream leaves as a dense jet whose beads
    /// touch; shifted as a block it arrives packed as densely and overlapping the beads that
    /// went before, whose contacts with it were cut while they were apart, and nudging it
    /// clear piles the stream up (measured in issue 14). Spread over the feed box the same
    /// flux is several times less dense and lands on the whole free surface.
    Reinsert { x: (f64, f64), z: (f64, f64) },
}

/// Random positions a re-inserted particle tries before it is raised over the particles in
/// its way instead ([`StepStats::reinsert_raised`]).
pub const REINSERT_TRIES: u32 = 64;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SystemConfig {
    pub law: ContactLaw,
    pub friction: Friction,
    pub rolling: RollingModel,
    pub adhesion: Adhesion,
    pub gravity: Vec3,
    pub dt: f64,
    /// Verlet skin (m): lists hold pairs closer than r_i + r_j + skin and are rebuilt when a
    /// particle has moved more than half of it.
    pub skin: f64,
    pub domain: Domain,
    /// Worker threads; results do not depend on it.
    pub threads: usize,
    /// Reorder particles along the cell grid every this many rebuilds (0: never).
    pub sort_every: u32,
    /// Count the mass crossing this plane (downward positive).
    pub flux_plane: Option<FluxPlane>,
}

/// Wall-clock seconds spent per stage, for `bench`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    /// Neighbour-list rebuilds (with the periodic shifts and the spatial sort).
    pub neighbor_s: f64,
    /// The pair pass.
    pub pair_force_s: f64,
    /// Wall contacts and the second half kick — and, inside one [`System::run`] call, the
    /// next step's first half kick and drift, made in the same pass.
    pub gather_wall_s: f64,
    /// First half kicks and drifts made on their own (the first step of each `run` call).
    pub integrate_s: f64,
}

/// What a run has seen so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepStats {
    pub steps: u64,
    pub rebuilds: u64,
    pub sorts: u64,
    /// Particles moved from the bottom of the recycled column to its top.
    pub recycled: u64,
    /// Of those ([`RecycleMode::Reinsert`]), the random positions tried beyond the first
    /// (a position is rejected when it overlaps a particle), and the particles that found no
    /// free position in [`REINSERT_TRIES`] and were raised over the particles in their way:
    /// the feed landing in a crowd at the very top of the column.
    #[serde(default)]
    pub reinsert_retries: u64,
    #[serde(default)]
    pub reinsert_raised: u64,
    /// Largest overlap seen, over the pair's mean diameter (walls: over the diameter).
    pub max_overlap_over_d: f64,
    /// Set when a position or velocity became NaN or infinite.
    pub non_finite: bool,
    pub times: StageTimes,
}

/// A plane y = `y` through which the mass flux of particles with x in [x_min, x_max] is
/// counted every step (the orifice), in bins of `bin_s` seconds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FluxPlane {
    pub y: f64,
    pub x_min: f64,
    pub x_max: f64,
    pub bin_s: f64,
}

pub struct System {
    /// The particles; positions and velocities may be read (and set) between calls of
    /// [`System::run`] / [`System::step`], when they are current.
    pub p: Particles,
    walls: Vec<Wall>,
    cfg: SystemConfig,
    wall_shear: Vec<Vec3>,
    wall_roll: Vec<Vec3>,
    nl: NeighborList,
    /// The pair kernel's packed copy of the particles, and the forces it sums.
    spheres: Vec<Sphere>,
    bodies: Vec<Body>,
    acc: Vec<Acc>,
    /// Per particle, bit w set when wall w was within reach at the last rebuild.
    wall_mask: Vec<u16>,
    /// Set when the last force pass already made the next step's first kick and drift (see
    /// [`System::run`]): the largest squared displacement since the last rebuild.
    drifted: Option<f64>,
    /// Set while `spheres` and `bodies` hold newer positions and velocities than `p`: inside
    /// a [`System::run`] call the fused passes move only the kernel's records, and `p` is
    /// brought up to date at a rebuild and at the end of the call.
    copies_ahead: bool,
    /// Pairs in contact at the last force evaluation.
    contacts: usize,
    /// Mass (kg) through the flux plane per time bin.
    flux_kg: Vec<f64>,
    pool: std::sync::Arc<rayon::ThreadPool>,
    pub stats: StepStats,
    time: f64,
    max_r: f64,
    need_rebuild: bool,
}

impl System {
    pub fn new(p: Particles, walls: Vec<Wall>, cfg: SystemConfig) -> Result<Self> {
        cfg.law.validate()?;
        cfg.friction.validate()?;
        cfg.rolling.validate()?;
        cfg.adhesion.validate()?;
        if !(cfg.dt > 0.0 && cfg.dt.is_finite()) {
            return Err(invalid("dt_s", format!("must be positive, got {}", cfg.dt)));
        }
        if !(cfg.skin > 0.0 && cfg.skin.is_finite()) {
            return Err(invalid(
                "skin",
                format!("must be positive, got {}", cfg.skin),
            ));
        }
        if cfg.threads == 0 {
            return Err(invalid("threads", "must be at least 1"));
        }
        if walls.len() > MAX_WALLS {
            return Err(invalid(
                "walls",
                format!("at most {MAX_WALLS} walls, got {}", walls.len()),
            ));
        }
        for w in &walls {
            if !(w.mu >= 0.0 && w.mu.is_finite()) {
                return Err(invalid(
                    "wall.mu",
                    format!("friction must be ≥ 0, got {}", w.mu),
                ));
            }
        }
        let mut max_r: f64 = 0.0;
        for (i, &r) in p.radius.iter().enumerate() {
            if !(r > 0.0 && r.is_finite()) {
                return Err(invalid(
                    "radius",
                    format!("particle {i}: must be positive, got {r}"),
                ));
            }
            if !(p.inv_mass[i] >= 0.0 && p.inv_mass[i].is_finite()) {
                return Err(invalid(
                    "mass",
                    format!("particle {i}: mass must be positive"),
                ));
            }
            max_r = max_r.max(r);
        }
        if let Some((z0, z1)) = cfg.domain.periodic_z {
            if !(z1 > z0) {
                return Err(invalid("periodic_z", "z1 must exceed z0"));
            }
            let h = 2.0 * max_r + cfg.skin;
            if z1 - z0 < 3.0 * h {
                return Err(invalid(
                    "b_cm",
                    format!(
                        "a periodic thickness of {:.4} m is under 3 neighbour cells ({:.4} m)",
                        z1 - z0,
                        3.0 * h
                    ),
                ));
            }
        }
        if let Some(rc) = cfg.domain.recycle_y {
            if !(rc.y_hi - rc.y_lo >= 3.0 * (2.0 * max_r + cfg.skin)) {
                return Err(invalid(
                    "height_cm",
                    "the periodic height must exceed 3 neighbour cells",
                ));
            }
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(cfg.threads)
            .build()
            .map_err(|e| invalid("threads", e.to_string()))?;
        let nw = walls.len();
        let n = p.len();
        let has_epsd = cfg.rolling.keeps_history();
        let mut sys = System {
            p,
            walls,
            wall_shear: vec![Vec3::zeros(); n * nw],
            wall_roll: if has_epsd {
                vec![Vec3::zeros(); n * nw]
            } else {
                Vec::new()
            },
            cfg,
            nl: NeighborList::default(),
            spheres: Vec::new(),
            bodies: Vec::new(),
            drifted: None,
            copies_ahead: false,
            acc: Vec::new(),
            wall_mask: Vec::new(),
            contacts: 0,
            flux_kg: Vec::new(),
            pool: std::sync::Arc::new(pool),
            stats: StepStats::default(),
            time: 0.0,
            max_r,
            need_rebuild: true,
        };
        let pool = sys.pool.clone();
        pool.install(|| {
            sys.rebuild();
            // The force at t = 0 for the first step's first half kick. The velocities stay
            // the given ones (no kick: the state is at a whole step), and so do the contact
            // histories (as LAMMPS's setup pass, which does not update the shear history).
            let kept = (
                sys.nl.shear.clone(),
                sys.nl.roll.clone(),
                sys.wall_shear.clone(),
                sys.wall_roll.clone(),
            );
            sys.compute_forces(Pass::ForceOnly);
            (sys.nl.shear, sys.nl.roll, sys.wall_shear, sys.wall_roll) = kept;
        });
        Ok(sys)
    }

    /// Changes the number of worker threads; the trajectory does not depend on it.
    pub fn set_threads(&mut self, threads: usize) -> Result<()> {
        if threads == 0 {
            return Err(invalid("threads", "must be at least 1"));
        }
        self.pool = std::sync::Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|e| invalid("threads", e.to_string()))?,
        );
        self.cfg.threads = threads;
        Ok(())
    }

    /// Periods per axis for the nearest-image convention.
    fn periods(&self) -> Periods {
        let d = &self.cfg.domain;
        [
            None,
            d.recycle_y
                .filter(|rc| rc.mode == RecycleMode::Periodic)
                .map(|rc| (rc.y_lo, rc.y_hi - rc.y_lo)),
            d.periodic_z.map(|(z0, z1)| (z0, z1 - z0)),
        ]
    }

    pub fn config(&self) -> &SystemConfig {
        &self.cfg
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    pub fn walls(&self) -> &[Wall] {
        &self.walls
    }

    /// Opens or closes a wall (the floor under the orifice). Opening drops its history.
    ///
    /// The change takes effect at the next force evaluation: the next step's first half kick
    /// still uses the force computed with the wall as it was. Where that half kick matters
    /// (opening the floor under a bed at rest gives every bead resting on it half a step of
    /// its support), build the system with the wall already disabled (`Wall::enabled`).
    pub fn set_wall_enabled(&mut self, k: usize, enabled: bool) {
        if let Some(w) = self.walls.get_mut(k) {
            w.enabled = enabled;
            if !enabled {
                let nw = self.walls.len();
                for i in 0..self.p.len() {
                    self.wall_shear[i * nw + k] = Vec3::zeros();
                    if !self.wall_roll.is_empty() {
                        self.wall_roll[i * nw + k] = Vec3::zeros();
                    }
                }
            }
            self.rebuild_wall_masks();
        }
    }

    /// Call after moving particles by hand, so the lists are rebuilt before the next force.
    pub fn invalidate_neighbors(&mut self) {
        self.need_rebuild = true;
    }

    /// Advances one velocity-Verlet step.
    pub fn step(&mut self) {
        self.run(1);
    }

    /// Advances `steps` steps. The stepping runs inside the thread pool, so the parallel
    /// loops of each step start without handing work across threads (on one thread they run
    /// inline).
    ///
    /// Within one call, the second half kick of a step and the first half kick and drift of
    /// the next are made in one pass over the particles (the force between them is the
    /// same), so each particle is read from memory once per step instead of twice. The
    /// arithmetic, and its order, is that of separate passes; a call returns with the state
    /// at a whole step, as [`System::step`] leaves it.
    pub fn run(&mut self, steps: u64) {
        let pool = self.pool.clone();
        // (A single step has nothing to gain: its first section wakes the pool anyway.)
        let threads = if steps > 1 {
            pool.current_num_threads()
        } else {
            1
        };
        pool.install(|| {
            // The pool's other threads stay awake for the call (see `team`): on more than
            // one thread, a run keeps all of its cores busy, as MPI codes do.
            crate::team::with_awake_pool(threads, || {
                for s in 0..steps {
                    self.step_inner(s + 1 < steps);
                }
            })
        });
    }

    /// Mass (kg) that crossed the flux plane downward, per bin of `FluxPlane::bin_s`.
    pub fn flux_kg(&self) -> &[f64] {
        &self.flux_kg
    }

    fn step_inner(&mut self, fuse_next: bool) {
        let t0 = Instant::now();
        let max_disp2 = match self.drifted.take() {
            Some(d2) => d2,
            None => self.kick_drift(),
        };
        let t1 = Instant::now();
        self.stats.times.integrate_s += (t1 - t0).as_secs_f64();
        let half_skin = 0.5 * self.cfg.skin;
        if self.need_rebuild || max_disp2 > half_skin * half_skin {
            self.rebuild();
            self.stats.times.neighbor_s += t1.elapsed().as_secs_f64();
        }
        let next = self.compute_forces(if fuse_next {
            Pass::KickAndNext
        } else {
            Pass::Kick
        });
        self.time += self.cfg.dt;
        self.stats.steps += 1;
        if let Some(d) = next {
            self.stats.non_finite |= d.bad;
            self.record_flux(d.through);
            self.drifted = Some(d.max_disp2);
        }
    }

    /// First half kick and drift; returns the largest squared displacement since the last
    /// neighbour build, and counts the mass through the flux plane.
    fn kick_drift(&mut self) -> f64 {
        let step = StepConsts::of(&self.cfg);
        let p = &mut self.p;
        let x_ref = &self.nl.x_ref;
        let nchunks = p.len().div_ceil(CHUNK);
        let body_parts = chunks_or_empty(&mut self.bodies, CHUNK, nchunks);
        let sphere_parts = chunks_or_empty(&mut self.spheres, CHUNK, nchunks);
        let results: Vec<DriftOut> = p
            .pos
            .par_chunks_mut(CHUNK)
            .zip(p.vel.par_chunks_mut(CHUNK))
            .zip(p.omega.par_chunks_mut(CHUNK))
            .zip(body_parts)
            .zip(sphere_parts)
            .enumerate()
            .map(|(c, ((((pos, vel), omega), bodies), spheres))| {
                let base = c * CHUNK;
                let mut out = DriftOut::default();
                for k in 0..pos.len() {
                    let i = base + k;
                    let im = p.inv_mass[i];
                    if im == 0.0 {
                        continue;
                    }
                    let motion = (&mut pos[k], &mut vel[k], &mut omega[k]);
                    let forcing = (p.force[i], p.torque[i], im, p.inv_inertia[i]);
                    kick_drift_one(step, forcing, motion, &x_ref[i], &mut out);
                    // The pair kernel's copy (radius and masses change only at a rebuild).
                    if let Some(b) = bodies.get_mut(k) {
                        (b.v, b.w) = (vel[k], omega[k]);
                    }
                    if let Some(sp) = spheres.get_mut(k) {
                        sp.x = pos[k];
                    }
                }
                out
            })
            .collect();
        let d = results
            .into_iter()
            .fold(DriftOut::default(), DriftOut::merge);
        self.stats.non_finite |= d.bad;
        self.record_flux(d.through);
        d.max_disp2
    }

    /// Adds the mass that crossed the flux plane in the drift of the step that starts now.
    fn record_flux(&mut self, through: f64) {
        if let Some(fp) = self.cfg.flux_plane {
            let k = ((self.time + 0.5 * self.cfg.dt) / fp.bin_s)
                .floor()
                .max(0.0) as usize;
            if self.flux_kg.len() <= k {
                self.flux_kg.resize(k + 1, 0.0);
            }
            self.flux_kg[k] += through;
        }
    }

    /// Applies periodic shifts, optionally reorders particles along the grid, and rebuilds
    /// the lists, carrying the contact history over.
    fn rebuild(&mut self) {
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
        let mut inv_perm: Option<Vec<u32>> = None;
        if sort_now {
            let perm = std::mem::take(&mut grid.order);
            let mut inv = vec![0u32; perm.len()];
            for (new, &old) in perm.iter().enumerate() {
                inv[old as usize] = new as u32;
            }
            self.p.permute(&perm);
            let nw = self.walls.len();
            let permute_hist = |h: &mut Vec<Vec3>| {
                if h.is_empty() {
                    return;
                }
                let mut out = Vec::with_capacity(h.len());
                for &old in &perm {
                    out.extend_from_slice(&h[old as usize * nw..(old as usize + 1) * nw]);
                }
                *h = out;
            };
            permute_hist(&mut self.wall_shear);
            permute_hist(&mut self.wall_roll);
            // The cell runs now hold consecutive new indices.
            grid.order = (0..perm.len() as u32).collect();
            grid.sorted = true;
            self.stats.sorts += 1;
            inv_perm = Some(inv);
        }
        let bp = BuildParams {
            pos: &self.p.pos,
            radius: &self.p.radius,
            inv_mass: &self.p.inv_mass,
            skin: self.cfg.skin,
            periods,
            has_roll: self.cfg.rolling.keeps_history(),
        };
        let old = std::mem::take(&mut self.nl);
        self.nl = neighbor::rebuild(&bp, &grid, old, inv_perm.as_deref(), &self.pool);
        self.rebuild_wall_masks();
        self.refill_bodies();
    }

    /// Puts each particle just moved to the top of a [`RecycleMode::Reinsert`] column
    /// (`moved`, ascending, already at its depth below `y_hi`) at a random (x, z) of the feed
    /// box where it overlaps no other particle, in index order. The draws come from the
    /// particle's id, the step and the try, so the result does not depend on the thread count
    /// or on how the particles are numbered. A particle that finds no free position in
    /// [`REINSERT_TRIES`] keeps its last and is raised over every particle it overlaps, which
    /// always ends: raising only goes up, over a finite set of particles.
    fn reinsert(&mut self, moved: &[u32], (x0, x1): (f64, f64), (z0, z1): (f64, f64)) {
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

    /// Brings `p` up to date with the kernel's records after fused passes moved only those.
    fn sync_particles(&mut self) {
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
    fn refill_bodies(&mut self) {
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

    /// Pair forces ([`forces::pair_pass`]), then per particle: the walls and the second half
    /// kick (unless `pass` is [`Pass::ForceOnly`]), and with [`Pass::KickAndNext`] the next
    /// step's first half kick and drift (whose report it returns). Every step runs the same blocks in the same order on any number of threads.
    fn compute_forces(&mut self, pass: Pass) -> Option<DriftOut> {
        let fuse_next = pass == Pass::KickAndNext;
        let kick = pass != Pass::ForceOnly;
        let t0 = Instant::now();
        let periods = self.periods();
        let n = self.p.len();
        if self.bodies.len() != n || self.spheres.len() != n || self.acc.len() != n {
            self.refill_bodies();
        }
        let pass = forces::pair_pass(
            &self.spheres,
            &self.bodies,
            &mut self.acc,
            &mut self.nl,
            &self.cfg,
            periods,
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
        let nchunks = n.div_ceil(CHUNK);
        let pp = &mut self.p;
        let x_ref = &self.nl.x_ref;
        let wall_roll_parts = chunks_or_empty(&mut self.wall_roll, CHUNK * nw, nchunks);
        let wall_shear_parts = chunks_or_empty(&mut self.wall_shear, CHUNK * nw, nchunks);
        let body_parts = chunks_or_empty(&mut self.bodies, CHUNK, nchunks);
        let sphere_parts = chunks_or_empty(&mut self.spheres, CHUNK, nchunks);
        let chunk_out: Vec<(f64, DriftOut)> = pp
            .force
            .par_chunks_mut(CHUNK)
            .zip(pp.torque.par_chunks_mut(CHUNK))
            .zip(pp.vel.par_chunks_mut(CHUNK))
            .zip(pp.omega.par_chunks_mut(CHUNK))
            .zip(pp.pos.par_chunks_mut(CHUNK))
            .zip(wall_shear_parts)
            .zip(wall_roll_parts)
            .zip(self.acc.par_chunks_mut(CHUNK))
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
                )| {
                    let base = c * CHUNK;
                    let mut max_ov: f64 = 0.0;
                    let mut drift = DriftOut::default();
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
                        let mut mask = wall_mask.get(i).copied().unwrap_or(0);
                        while mask != 0 {
                            let w = mask.trailing_zeros() as usize;
                            mask &= mask - 1;
                            let wall = &walls[w];
                            let hs = &mut wshear[k * nw + w];
                            let Some((dist, nrm)) = wall.separation_within(&sphere.x, ri) else {
                                if *hs != Vec3::zeros() {
                                    *hs = Vec3::zeros();
                                }
                                if wall_roll_on {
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
                                &law,
                                &cfg.rolling,
                                &cfg.adhesion,
                                hs,
                                if wall_roll_on {
                                    Some(&mut wroll[k * nw + w])
                                } else {
                                    None
                                },
                            );
                            f += out.force;
                            t += -ri * out.n_cross_ft + out.m_roll;
                        }
                        if im > 0.0 && kick {
                            let forcing = (f, t, im, ii);
                            half_kick(step, forcing, &mut body.v, &mut body.w);
                            if fuse_next {
                                let motion = (&mut sphere.x, &mut body.v, &mut body.w);
                                kick_drift_one(step, forcing, motion, &x_ref[i], &mut drift);
                            }
                        }
                        // At the end of a call the particles get the state, and the force
                        // for the next call's first kick.
                        if !fuse_next {
                            force[k] = f;
                            torque[k] = t;
                            (pos[k], vel[k], omega[k]) = (sphere.x, body.v, body.w);
                        }
                    }
                    (max_ov, drift)
                },
            )
            .collect();
        let t2 = Instant::now();
        self.stats.max_overlap_over_d = self.stats.max_overlap_over_d.max(pass.max_overlap_over_d);
        let mut drift = DriftOut::default();
        for (m, d) in chunk_out {
            self.stats.max_overlap_over_d = self.stats.max_overlap_over_d.max(m);
            drift = drift.merge(d);
        }
        self.stats.times.pair_force_s += (t1 - t0).as_secs_f64();
        self.stats.times.gather_wall_s += (t2 - t1).as_secs_f64();
        self.copies_ahead = fuse_next;
        fuse_next.then_some(drift)
    }

    /// Marks, per mobile particle, the enabled walls within r + skin of it, and clears the
    /// history of the others. Between rebuilds no particle moves more than half the skin, so
    /// a wall left out cannot be touched before the next rebuild.
    fn rebuild_wall_masks(&mut self) {
        let nw = self.walls.len();
        let reach = self.cfg.skin;
        let (walls, p) = (&self.walls, &self.p);
        // Per particle, independent: in parallel (a rebuild's serial tail limits two threads).
        self.wall_mask = (0..p.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| {
                if p.inv_mass[i] == 0.0 {
                    return 0;
                }
                let mut m = 0u16;
                for (w, wall) in walls.iter().enumerate() {
                    if wall.enabled
                        && wall
                            .separation_within(&p.pos[i], p.radius[i] + reach)
                            .is_some()
                    {
                        m |= 1 << w;
                    }
                }
                m
            })
            .collect();
        if nw == 0 {
            return;
        }
        let mask = &self.wall_mask;
        let clear = |i: usize, shear: &mut [Vec3]| {
            for (w, h) in shear.iter_mut().enumerate() {
                if mask[i] & (1 << w) == 0 && *h != Vec3::zeros() {
                    *h = Vec3::zeros();
                }
            }
        };
        self.wall_shear
            .par_chunks_mut(nw)
            .enumerate()
            .with_min_len(CHUNK)
            .for_each(|(i, h)| clear(i, h));
        self.wall_roll
            .par_chunks_mut(nw)
            .enumerate()
            .with_min_len(CHUNK)
            .for_each(|(i, h)| clear(i, h));
    }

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

    /// Number of entries in the neighbour list and of those in contact.
    pub fn pair_counts(&self) -> (usize, usize) {
        (self.nl.j.len(), self.contacts)
    }

    /// Heap bytes held for the particles, lists and histories.
    pub fn memory_bytes(&self) -> usize {
        let v3 = std::mem::size_of::<Vec3>();
        let n = self.p.len();
        n * Particles::bytes_per_particle()
            + self.nl.j.capacity() * 4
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

/// What a force pass does after the forces: nothing (the force at t = 0), the second half
/// kick of the step, or that and the next step's first half kick and drift.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Pass {
    ForceOnly,
    Kick,
    KickAndNext,
}

/// What the first half kick and drift of some particles report.
#[derive(Clone, Copy, Default)]
struct DriftOut {
    /// Largest squared displacement since the last rebuild.
    max_disp2: f64,
    /// A position went non-finite.
    bad: bool,
    /// Mass (kg) that crossed the flux plane downward, net.
    through: f64,
}

impl DriftOut {
    fn merge(self, o: DriftOut) -> DriftOut {
        DriftOut {
            max_disp2: self.max_disp2.max(o.max_disp2),
            bad: self.bad | o.bad,
            through: self.through + o.through,
        }
    }
}

/// The step's constants that a kick and drift read.
#[derive(Clone, Copy)]
struct StepConsts {
    dt: f64,
    g: Vec3,
    flux: Option<FluxPlane>,
}

impl StepConsts {
    fn of(cfg: &SystemConfig) -> Self {
        StepConsts {
            dt: cfg.dt,
            g: cfg.gravity,
            flux: cfg.flux_plane,
        }
    }
}

/// Half a step of velocity-Verlet's kick for one mobile particle, with `forcing` (force,
/// torque, 1/m, 1/I).
#[inline(always)]
fn half_kick(
    s: StepConsts,
    (f, t, im, ii): (Vec3, Vec3, f64, f64),
    vel: &mut Vec3,
    omega: &mut Vec3,
) {
    *vel += 0.5 * s.dt * (f * im + s.g);
    *omega += 0.5 * s.dt * ii * t;
}

/// Half kick with `forcing` (force, torque, 1/m, 1/I) and drift of one mobile particle, the
/// flux plane and the displacement since the last rebuild checked.
#[inline(always)]
fn kick_drift_one(
    s: StepConsts,
    (f, t, im, ii): (Vec3, Vec3, f64, f64),
    (pos, vel, omega): (&mut Vec3, &mut Vec3, &mut Vec3),
    x_ref: &Vec3,
    out: &mut DriftOut,
) {
    half_kick(s, (f, t, im, ii), vel, omega);
    let y_old = pos.y;
    *pos += s.dt * *vel;
    if let Some(fp) = s.flux {
        let (yo, yn) = (y_old >= fp.y, pos.y >= fp.y);
        if yo != yn && pos.x >= fp.x_min && pos.x <= fp.x_max {
            out.through += if yo { 1.0 / im } else { -1.0 / im };
        }
    }
    // A non-finite position (x_ref is finite) makes d2 infinite or NaN: one test for both.
    let d2 = (*pos - x_ref).norm_squared();
    if d2.is_finite() {
        out.max_disp2 = out.max_disp2.max(d2);
    } else {
        out.bad = true;
    }
}

/// `data` in pieces of `size`, or `n` empty pieces when `data` is empty.
fn chunks_or_empty<T>(data: &mut [T], size: usize, n: usize) -> Vec<&mut [T]> {
    if data.is_empty() {
        (0..n).map(|_| <&mut [T]>::default()).collect()
    } else {
        data.chunks_mut(size).collect()
    }
}

/// Two uniform numbers in [0, 1) for try `t` of re-inserting particle `id` at step `step`:
/// SplitMix64 of the three, so a draw depends on nothing else.
fn unit_pair(id: u32, step: u64, t: u32) -> (f64, f64) {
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
