//! Filling: random non-overlapping insertion into the closed hopper, settling under gravity
//! until the kinetic energy is negligible, and the settled bed as a file, so that every case
//! of a grid starts from the same packing instead of refilling.
//!
//! The bed is settled with the preset's reference friction (μg = 0.15, μp = 0.4, μw = 0.4,
//! the paper's calibrated set) whatever the case's friction: the bed is the initial
//! condition of the discharge, shared by all cases with the same [`CaseSpec::bed_key`].

use std::collections::HashMap;
use std::path::Path;

use dem::{Particles, Vec3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::case::Case;
use crate::error::{Error, FailureKind, Result};
use crate::geometry::{Geometry, WALL_FLOOR};
use crate::spec::{grit_diameter_mm, CaseSpec};

/// Format version of bed files.
const BED_FORMAT: u32 = 2;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BedParticle {
    pub id: u32,
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    pub radius_m: f64,
    /// Grit glued to a sidewall.
    pub fixed: bool,
}

/// A settled bed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bed {
    pub format: u32,
    pub key: String,
    pub particles: Vec<BedParticle>,
    /// Mobile particles and fixed grit.
    pub mobile: usize,
    pub fixed: usize,
    /// Top of the settled bed: the 99th percentile of the mobile beads' tops.
    pub settled_height_cm: f64,
    /// Solid fraction of the settled bed: bead volume over the hopper's volume up to the top.
    pub solid_fraction: f64,
    pub settle_time_s: f64,
    pub settle_steps: u64,
}

impl Bed {
    /// Writes the bed to `path` atomically ([`crate::cache::save_json`]): a reader sees a
    /// whole bed or none.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::cache::save_json(self, path)
    }

    pub fn load(path: &Path) -> Result<Self> {
        let bed: Bed = crate::cache::load_json(path)?;
        if bed.format != BED_FORMAT {
            return Err(Error::StateFile {
                path: path.display().to_string(),
                reason: format!("format {} (expected {BED_FORMAT})", bed.format),
            });
        }
        Ok(bed)
    }

    /// The particles as DEM state (at rest), with the spec's density.
    pub fn to_particles(&self, rho: f64) -> Particles {
        let mut p = Particles::default();
        let mut sorted: Vec<&BedParticle> = self.particles.iter().collect();
        sorted.sort_by_key(|b| b.id);
        for b in sorted {
            let x = Vec3::new(b.x_m, b.y_m, b.z_m);
            if b.fixed {
                p.push_fixed(x, b.radius_m);
            } else {
                p.push_sphere(x, b.radius_m, rho);
            }
        }
        p
    }
}

/// How much taller than the fill height the poured bed is drawn, at `fill_fraction`: the
/// settled bed is then cut at the fill height, so its top is where the spec says whatever
/// solid fraction the packing actually reaches (about 0.565 for the presets, below the 0.58
/// that sized the bed before, whose top then overshot).
pub const OVERFILL: f64 = 1.06;

/// Diameters (m) drawn from normal(mean, sd) truncated at ±3 sd, until their volume fills
/// `fill_fraction` of the hopper up to `OVERFILL` × the fill height.
fn draw_diameters(case: &Case, rng: &mut rand_pcg::Pcg64) -> Vec<f64> {
    let (spec, g) = (case.spec(), case.geometry());
    let mean = case.d_mean_m();
    let sd = spec.d_sd_mm * 1e-3;
    let h = OVERFILL * spec.fill_height_cm * 1e-2;
    let area = h * (g.d0 + h * g.theta_w.tan());
    let target = spec.fill_fraction * area * g.b;
    let normal = Normal::new(mean, sd.max(1e-300)).ok();
    let mut out = Vec::new();
    let mut vol = 0.0;
    while vol < target {
        let d = loop {
            let d = match (&normal, sd > 0.0) {
                (Some(n), true) => n.sample(rng),
                _ => mean,
            };
            if (d - mean).abs() <= 3.0 * sd {
                break d;
            }
        };
        vol += std::f64::consts::PI / 6.0 * d * d * d;
        out.push(d);
    }
    out
}

/// Grit spheres centred on each sidewall face, on a jittered triangular lattice one grit
/// diameter apart, from just below the orifice edge to the top.
fn grit_positions(spec: &CaseSpec, g: &Geometry, rng: &mut rand_pcg::Pcg64) -> Vec<(Vec3, f64)> {
    let Some(dg_mm) = spec
        .grit_d_mm
        .or_else(|| spec.grit.and_then(grit_diameter_mm))
    else {
        return Vec::new();
    };
    let dg = dg_mm * 1e-3;
    let (s, c) = g.theta_w.sin_cos();
    let length = g.height / c + 2.0 * dg;
    let row = dg * 3f64.sqrt() / 2.0;
    let mut out = Vec::new();
    for side in [-1.0, 1.0] {
        let origin = [side * 0.5 * g.d0, 0.0];
        let dir = [side * s, c];
        let mut k = 0;
        let mut t = 0.0;
        while t < length {
            let offset = if k % 2 == 0 { 0.0 } else { 0.5 * dg };
            let mut z = offset;
            while z < g.b + 0.5 * dg {
                let jt = (rng.gen::<f64>() - 0.5) * 0.2 * dg;
                let jz = (rng.gen::<f64>() - 0.5) * 0.2 * dg;
                let x = origin[0] + (t + jt) * dir[0];
                let y = origin[1] + (t + jt) * dir[1];
                let zz = z + jz;
                if (0.0..=g.b).contains(&zz) || !g.front_back_walls {
                    out.push((Vec3::new(x, y, zz.rem_euclid(g.b)), 0.5 * dg));
                }
                z += dg;
            }
            t += row;
            k += 1;
        }
    }
    out
}

/// Random sequential insertion, layer by layer from the floor up: each sphere is tried at up
/// to 200 random positions in the current layer, and the layer moves up when none fits.
fn insert(diam: &[f64], g: &Geometry, margin: f64, rng: &mut rand_pcg::Pcg64) -> Vec<Vec3> {
    let d_max = diam.iter().cloned().fold(0.0, f64::max);
    let cell = d_max;
    let key = |p: &Vec3| {
        (
            (p.x / cell).floor() as i64,
            (p.y / cell).floor() as i64,
            (p.z / cell).floor() as i64,
        )
    };
    let mut hash: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
    let mut placed: Vec<Vec3> = Vec::with_capacity(diam.len());
    let mut radii: Vec<f64> = Vec::with_capacity(diam.len());
    let layer = 3.0 * d_max;
    let mut y0 = 0.0;
    for &d in diam {
        let r = 0.5 * d;
        let mut done = false;
        while !done {
            for _ in 0..200 {
                let y = y0 + rng.gen::<f64>() * layer;
                let hw = g.half_width(y);
                let x = (rng.gen::<f64>() * 2.0 - 1.0) * hw;
                let z = if g.front_back_walls {
                    r + rng.gen::<f64>() * (g.b - 2.0 * r)
                } else {
                    rng.gen::<f64>() * g.b
                };
                if !g.inside(x, y, r, margin) {
                    continue;
                }
                let p = Vec3::new(x, y, z);
                let (kx, ky, kz) = key(&p);
                let mut free = true;
                'scan: for ix in kx - 1..=kx + 1 {
                    for iy in ky - 1..=ky + 1 {
                        for iz in kz - 1..=kz + 1 {
                            if let Some(list) = hash.get(&(ix, iy, iz)) {
                                for &q in list {
                                    let mut dv = p - placed[q];
                                    if !g.front_back_walls {
                                        dv.z -= g.b * (dv.z / g.b).round();
                                    }
                                    if dv.norm() < r + radii[q] {
                                        free = false;
                                        break 'scan;
                                    }
                                }
                            }
                        }
                    }
                }
                // Periodic z: also check the images across the boundary.
                if free && !g.front_back_walls {
                    for shift in [-g.b, g.b] {
                        let img = Vec3::new(x, y, z + shift);
                        let (kx, ky, kz) = key(&img);
                        for ix in kx - 1..=kx + 1 {
                            for iy in ky - 1..=ky + 1 {
                                for iz in kz - 1..=kz + 1 {
                                    if let Some(list) = hash.get(&(ix, iy, iz)) {
                                        if list
                                            .iter()
                                            .any(|&q| (img - placed[q]).norm() < r + radii[q])
                                        {
                                            free = false;
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
                if free {
                    hash.entry(key(&p)).or_default().push(placed.len());
                    placed.push(p);
                    radii.push(r);
                    done = true;
                    break;
                }
            }
            if !done {
                y0 += 0.5 * layer;
            }
        }
    }
    placed
}

/// What the caller sees while a bed settles.
pub type SettleProgress<'a> = &'a mut dyn FnMut(f64, f64);

/// The inserted, not yet settled particles (mobile first, then grit).
pub fn fresh_fill(case: &Case) -> Result<Particles> {
    let (spec, g) = (case.spec(), case.geometry());
    let mut rng = rand_pcg::Pcg64::seed_from_u64(spec.seed);
    let diam = draw_diameters(case, &mut rng);
    let grit = grit_positions(spec, g, &mut rng);
    let grit_margin = grit.iter().map(|gr| 2.0 * gr.1).fold(0.0, f64::max);
    let pos = insert(&diam, g, grit_margin, &mut rng);
    let mut p = Particles::default();
    for (x, d) in pos.iter().zip(&diam) {
        p.push_sphere(*x, 0.5 * d, spec.rho_kg_m3);
    }
    for (x, r) in &grit {
        p.push_fixed(*x, *r);
    }
    Ok(p)
}

/// Fills and settles a bed for `case`: pours an over-filled bed ([`OVERFILL`]), lets it come
/// to rest, removes the beads that reach above the fill height and lets the rest settle again.
/// The bed's top is then the fill height, and its solid fraction is measured, not assumed.
pub fn make_bed(case: &Case, threads: usize, progress: SettleProgress<'_>) -> Result<Bed> {
    let p = fresh_fill(case)?;
    let top = p.pos.iter().map(|x| x.y).fold(0.0, f64::max);
    let settling = case.settling();
    let max_time = 5.0 + 2.0 * (2.0 * top / crate::system::G).sqrt();
    let mut sys = crate::system::build_system(&settling, p, threads, false)?;
    let (t1, steps1) = settle(&mut sys, case, max_time, 0.0, progress)?;
    // The cut: every mobile bead whose top is above the fill height goes.
    let fill = case.spec().fill_height_cm * 1e-2;
    let kept = cut_above(&sys.p, fill);
    let mut sys = crate::system::build_system(&settling, kept, threads, false)?;
    let (t2, steps2) = settle(&mut sys, case, max_time, t1, progress)?;
    debug_assert!(sys.walls()[WALL_FLOOR].enabled);
    let n_mobile = (0..sys.p.len()).filter(|&i| !sys.p.is_fixed(i)).count();
    let n_fixed = sys.p.len() - n_mobile;
    let mut tops: Vec<f64> = (0..sys.p.len())
        .filter(|&i| !sys.p.is_fixed(i))
        .map(|i| sys.p.pos[i].y + sys.p.radius[i])
        .collect();
    tops.sort_by(f64::total_cmp);
    // The free surface: the 99th percentile of the particle tops, robust to a lone bead
    // resting on the heap.
    let settled = tops
        .get((tops.len() as f64 * 0.99) as usize)
        .copied()
        .unwrap_or(0.0);
    let g = case.geometry();
    let volume: f64 = (0..sys.p.len())
        .filter(|&i| !sys.p.is_fixed(i))
        .map(|i| 4.0 / 3.0 * std::f64::consts::PI * sys.p.radius[i].powi(3))
        .sum();
    let hopper_volume = settled * (g.d0 + settled * g.theta_w.tan()) * g.b;
    let particles = (0..sys.p.len())
        .map(|i| BedParticle {
            id: sys.p.id[i],
            x_m: sys.p.pos[i].x,
            y_m: sys.p.pos[i].y,
            z_m: sys.p.pos[i].z,
            radius_m: sys.p.radius[i],
            fixed: sys.p.is_fixed(i),
        })
        .collect();
    Ok(Bed {
        format: BED_FORMAT,
        key: case.bed_key(),
        particles,
        mobile: n_mobile,
        fixed: n_fixed,
        settled_height_cm: settled * 100.0,
        solid_fraction: volume / hopper_volume,
        settle_time_s: t1 + t2,
        settle_steps: steps1 + steps2,
    })
}

/// The particles of `p` (mobile first, then grit, in id order) without the mobile beads whose
/// top is above `y_max`, at rest and numbered afresh.
fn cut_above(p: &Particles, y_max: f64) -> Particles {
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by_key(|&i| (p.is_fixed(i), p.id[i]));
    let mut out = Particles::default();
    for i in order {
        if p.is_fixed(i) {
            out.push_fixed(p.pos[i], p.radius[i]);
        } else if p.pos[i].y + p.radius[i] <= y_max {
            out.push_raw(
                p.pos[i],
                Vec3::zeros(),
                p.radius[i],
                p.inv_mass[i],
                p.inv_inertia[i],
            );
        }
    }
    out
}

/// Runs `sys` until its kinetic energy is negligible (mean below 10⁻⁶ m g d per mobile bead,
/// after at least 0.05 s); returns the time and steps it took. `t0` offsets the progress.
fn settle(
    sys: &mut dem::System,
    case: &Case,
    max_time: f64,
    t0: f64,
    progress: SettleProgress<'_>,
) -> Result<(f64, u64)> {
    let n = (0..sys.p.len()).filter(|&i| !sys.p.is_fixed(i)).count() as f64;
    let d = case.derived();
    let dm = case.d_mean_m();
    let threshold = 1e-6 * n * d.mean_mass * crate::system::G * dm;
    let check_every = ((0.01 / d.dt).round() as u64).max(1);
    loop {
        sys.run(check_every);
        let ke = sys.kinetic_energy();
        progress(t0 + sys.time(), ke / threshold);
        if sys.stats.non_finite {
            return Err(Error::Failed {
                kind: FailureKind::NonFinite,
                detail: format!("while settling, at t = {:.3} s", t0 + sys.time()),
            });
        }
        if sys.time() > 0.05 && ke < threshold {
            return Ok((sys.time(), sys.stats.steps));
        }
        if sys.time() > max_time {
            return Err(Error::Failed {
                kind: FailureKind::NotSettled,
                detail: format!(
                    "kinetic energy {ke:.3e} J after {:.2} s (threshold {threshold:.3e} J)",
                    t0 + sys.time()
                ),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A bed read back is the bed that was written, to the bit: the determinism of a case
    /// must not depend on whether its bed was settled now or loaded from the cache.
    #[test]
    fn bed_files_round_trip_exactly() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let particles: Vec<BedParticle> = (0..2000)
            .map(|i| BedParticle {
                id: i,
                x_m: rng.gen_range(-0.05..0.05),
                y_m: rng.gen_range(0.0..0.4),
                z_m: rng.gen::<f64>() * 0.012,
                radius_m: 0.00093 * (1.0 + 0.1 * rng.gen::<f64>()),
                fixed: i % 97 == 0,
            })
            .collect();
        let bed = Bed {
            format: BED_FORMAT,
            key: "k".into(),
            mobile: particles.len(),
            fixed: 0,
            particles,
            settled_height_cm: 1.0 / 3.0,
            solid_fraction: 0.565,
            settle_time_s: 0.1 + 0.2,
            settle_steps: 7,
        };
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("bed.json");
        bed.save(&p).expect("save");
        let back = Bed::load(&p).expect("load");
        let bits = |b: &Bed| -> Vec<u64> {
            b.particles
                .iter()
                .flat_map(|q| [q.x_m, q.y_m, q.z_m, q.radius_m])
                .map(f64::to_bits)
                .collect()
        };
        assert_eq!(bits(&bed), bits(&back));
        assert_eq!(bed, back);
    }
}
