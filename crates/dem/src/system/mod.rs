//! The stepping system: velocity-Verlet integration of translation and rotation, contact
//! forces from the neighbour list and the walls, periodic boundaries, diagnostics.
//!
//! One type, [`System`], in files by concern: this one builds it and runs the steps; `pass`
//! is the force pass (pairs, walls, the kicks fused into it); `lists` the neighbour-list
//! rebuild and the spatial sort; `recycle` the re-insertion of discharged particles; `probes`
//! the energies and counts that tests and `bench` read.

mod lists;
mod pass;
mod probes;
mod recycle;

use std::time::Instant;

use rayon::prelude::*;

use crate::contact::{hooke_history, ContactInput, Law, Touch};
use crate::error::{invalid, Result};
use crate::forces::{self, Acc, Body, Listing, Sphere};
use crate::neighbor::{self, min_image, BuildParams, CellGrid, NeighborList, Periods, CHUNK};
use crate::particles::Particles;
use crate::walls::Wall;
use crate::Vec3;

pub use crate::config::{
    Domain, FluxPlane, Recycle, RecycleMode, SystemConfig, MAX_WALLS, REINSERT_TRIES,
};
pub use crate::stats::{StageTimes, StepStats};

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
    /// How the pair kernel lists the pairs (the same forces either way).
    listing: Listing,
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
            listing: Listing::default(),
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

    /// Chooses how the pair kernel lists the pairs: [`Listing::Fastest`] (the default) or
    /// [`Listing::Portable`], for tests and benchmarks that compare the two. The forces, and
    /// so the trajectory, are the same either way.
    pub fn set_listing(&mut self, listing: Listing) {
        self.listing = listing;
    }

    /// How the pair pass lists pairs with this system's settings, for reports: `"avx512"`
    /// (the wide listing), `"portable"` (one pair at a time) or `"scalar"` (rolling
    /// resistance or adhesion on: the scalar kernel with the extensions, whatever the choice).
    pub fn listing_in_use(&self) -> &'static str {
        if forces::has_extensions(&self.cfg) {
            "scalar"
        } else if self.listing.runs_wide() {
            "avx512"
        } else {
            "portable"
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
