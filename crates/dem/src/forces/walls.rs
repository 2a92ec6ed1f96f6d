//! The batched kernel of plain wall contacts: the wall contacts of a chunk of particles
//! queued, eq 3.1 ([`eq31`]) evaluated [`LANES`] at a time in vector registers, and the
//! forces added to the particles in queue order.
//!
//! Why: about a third of the beads of a 1.2 cm hopper touch a glass wall at any time, and
//! through the scalar [`hooke_history`] each of those contacts paid eq 3.1's square root and
//! division alone. Without rolling resistance and adhesion a wall contact is eq 3.1 and
//! nothing else, as a plain pair is, so it can run in lanes the same way. A contact's numbers
//! depend on its own inputs only, and the sums on each particle are taken in the same order
//! (the pair forces, then its walls in ascending order), so the result is bit-identical to
//! the scalar path's (the test `plain_and_extension_paths_agree_bitwise` runs both).

use super::batched::{put_lane, LANES};
use super::*;
use crate::walls::Wall;

/// The wall contacts of a batch, one array element per contact.
#[derive(Clone, Copy, Default)]
struct WallLanes {
    n: [[f64; LANES]; 3],
    delta: [f64; LANES],
    v: [[f64; LANES]; 3],
    arm: [[f64; LANES]; 3],
    m_eff: [f64; LANES],
    mu: [f64; LANES],
    shear: [[f64; LANES]; 3],
}

/// What [`wall_lanes`] gives back per lane: the force on the particle, n × F_t, the history.
#[derive(Clone, Copy, Default)]
struct WallOut {
    f: [[f64; LANES]; 3],
    c: [[f64; LANES]; 3],
    shear: [[f64; LANES]; 3],
}

/// Eq 3.1 for a batch of wall contacts in overlap, lane by lane, with no branch.
#[inline(always)]
fn wall_lanes(law: &Law, a: &WallLanes, o: &mut WallOut) {
    for l in 0..LANES {
        let n = [a.n[0][l], a.n[1][l], a.n[2][l]];
        let touch = Touch {
            n,
            delta: a.delta[l],
            v: [a.v[0][l], a.v[1][l], a.v[2][l]],
            arm: [a.arm[0][l], a.arm[1][l], a.arm[2][l]],
            m_eff: a.m_eff[l],
            mu: a.mu[l],
        };
        let shear = [a.shear[0][l], a.shear[1][l], a.shear[2][l]];
        put_lane(
            [&mut o.f, &mut o.c, &mut o.shear],
            l,
            n,
            eq31(law, &touch, shear),
        );
    }
}

/// A chunk of particles as the wall contacts read them.
pub(crate) struct WallChunk<'a> {
    pub spheres: &'a [Sphere],
    pub bodies: &'a [Body],
    /// Per particle, the walls within reach at the last rebuild (missing: none).
    pub masks: &'a [u16],
    pub walls: &'a [Wall],
    pub law: &'a Law,
}

/// The plain wall contacts of a chunk: forces and friction torques added to `acc` (the pair
/// sums), histories updated in `shear` (`walls.len()` per particle), the histories of walls
/// out of contact cleared. Returns the largest overlap / d.
///
/// Compiled for AVX-512, for AVX2 and for the baseline, chosen at run time; the lanes round
/// the same in every width (see [`super::batched`]).
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx2+fma", "x86_64+avx2+fma",))]
pub(crate) fn walls_batched(c: &WallChunk<'_>, acc: &mut [Acc], shear: &mut [Vec3]) -> f64 {
    let nw = c.walls.len();
    let mut lanes = WallLanes::default();
    let mut res = WallOut::default();
    // Particle (in the chunk) and wall of each queued lane.
    let mut queued = [(0usize, 0usize); LANES];
    let mut n = 0;
    let mut max_ov: f64 = 0.0;
    for (k, &mask) in c.masks.iter().enumerate() {
        if mask == 0 {
            continue;
        }
        let (Some(sphere), Some(body)) = (c.spheres.get(k), c.bodies.get(k)) else {
            break;
        };
        let ri = sphere.r;
        let mut mask = mask;
        while mask != 0 {
            let w = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let wall = &c.walls[w];
            let hs = &mut shear[k * nw + w];
            let Some((dist, nrm)) = wall.separation_within(&sphere.x, ri) else {
                if *hs != Vec3::zeros() {
                    *hs = Vec3::zeros();
                }
                continue;
            };
            let delta = ri - dist;
            max_ov = max_ov.max(0.5 * delta / ri);
            let arm = ri * body.w;
            let l = n & (LANES - 1);
            for a in 0..3 {
                lanes.n[a][l] = nrm[a];
                lanes.v[a][l] = body.v[a];
                lanes.arm[a][l] = arm[a];
                lanes.shear[a][l] = hs[a];
            }
            lanes.delta[l] = delta;
            lanes.m_eff[l] = 1.0 / body.im;
            lanes.mu[l] = wall.mu;
            queued[l] = (k, w);
            n = l + 1;
            if n == LANES {
                wall_lanes(c.law, &lanes, &mut res);
                add(c, &queued, &res, acc, shear);
                n = 0;
            }
        }
    }
    if n > 0 {
        // Unused lanes repeat lane 0, so they compute something finite; they are dropped.
        for l in n..LANES {
            for a in 0..3 {
                lanes.n[a][l] = lanes.n[a][0];
                lanes.v[a][l] = lanes.v[a][0];
                lanes.arm[a][l] = lanes.arm[a][0];
                lanes.shear[a][l] = lanes.shear[a][0];
            }
            lanes.delta[l] = lanes.delta[0];
            lanes.m_eff[l] = lanes.m_eff[0];
            lanes.mu[l] = lanes.mu[0];
        }
        wall_lanes(c.law, &lanes, &mut res);
        add(c, &queued[..n], &res, acc, shear);
    }
    max_ov
}

/// Adds a batch's forces and friction torques to the particles in queue order (the torque as
/// [`hooke_history`]'s caller adds it, −r (n × F_t) plus a zero rolling torque) and stores
/// the new histories.
#[inline(always)]
fn add(
    c: &WallChunk<'_>,
    queued: &[(usize, usize)],
    res: &WallOut,
    acc: &mut [Acc],
    shear: &mut [Vec3],
) {
    let nw = c.walls.len();
    for (l, &(k, w)) in queued.iter().enumerate() {
        shear[k * nw + w] = Vec3::new(res.shear[0][l], res.shear[1][l], res.shear[2][l]);
        let f = Vec3::new(res.f[0][l], res.f[1][l], res.f[2][l]);
        let cr = Vec3::new(res.c[0][l], res.c[1][l], res.c[2][l]);
        let ri = c.spheres[k].r;
        let a = &mut acc[k];
        a.f += f;
        a.t += -ri * cr + Vec3::zeros();
    }
}
