//! Snapshots of every bead during a run (issue 20), for OVITO and ParaView: what a frame holds
//! ([`Frame`], SI units) and the hopper's walls as a surface ([`wall_quads`]). Writing them to
//! files is the `export` crate's; the run only hands frames to a sink
//! ([`crate::RunOptions::snapshots`]) between steps, so a run with snapshots computes exactly
//! what it computes without (a `System::run` split at a frame is the same arithmetic).

use dem::System;

use crate::geometry::Geometry;
use crate::Case;

/// Every bead at one instant, sorted by id (the engine reorders beads for locality; a
/// snapshot series keeps each bead on its row). SI: m, m/s, rad/s.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Simulated time since the orifice opened (the bed's settling excluded), s.
    pub time_s: f64,
    /// Steps since the discharge began (the warm-up's, then the measurement's).
    pub step: u64,
    pub id: Vec<u32>,
    pub pos_m: Vec<[f64; 3]>,
    pub vel_m_s: Vec<[f64; 3]>,
    pub omega_rad_s: Vec<[f64; 3]>,
    pub radius_m: Vec<f64>,
    /// Contacts with other beads and with walls now ([`System::contact_counts`]).
    pub contacts: Vec<u32>,
    /// In the layer one mean diameter thick at either glass wall: the beads the camera sees
    /// and the measured field is made of (as `PolarSampler`'s wall layer).
    pub front_layer: Vec<bool>,
    /// Fixed beads (grit glued to the sidewalls); they never move.
    pub fixed: Vec<bool>,
}

impl Frame {
    /// The frame of `sys` now.
    pub fn of(sys: &System, g: &Geometry, d_mean: f64, step: u64) -> Frame {
        let n = sys.p.len();
        let contacts = sys.contact_counts();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_unstable_by_key(|&i| sys.p.id[i]);
        let v3 = |v: &dem::Vec3| [v.x, v.y, v.z];
        Frame {
            time_s: sys.time(),
            step,
            id: order.iter().map(|&i| sys.p.id[i]).collect(),
            pos_m: order.iter().map(|&i| v3(&sys.p.pos[i])).collect(),
            vel_m_s: order.iter().map(|&i| v3(&sys.p.vel[i])).collect(),
            omega_rad_s: order.iter().map(|&i| v3(&sys.p.omega[i])).collect(),
            radius_m: order.iter().map(|&i| sys.p.radius[i]).collect(),
            contacts: order.iter().map(|&i| contacts[i]).collect(),
            front_layer: order
                .iter()
                .map(|&i| {
                    let z = sys.p.pos[i].z;
                    z < d_mean || z > g.b - d_mean
                })
                .collect(),
            fixed: order.iter().map(|&i| sys.p.is_fixed(i)).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }
}

/// Where a run sends its frames: one every `every_s` of simulated time from the opening of
/// the orifice (the first at t = 0), and one at the end. An error from the sink stops the run.
pub struct Snapshots<'a> {
    pub every_s: f64,
    pub sink: &'a mut dyn FnMut(&Frame) -> std::io::Result<()>,
}

/// The box the beads move in: x across the hopper's top, y from the exit depth below the
/// orifice (where beads are recycled) to the top, z between the glass walls. SI.
pub fn bounds(case: &Case) -> ([f64; 3], [f64; 3]) {
    let g = case.geometry();
    let hw = g.half_width(g.height);
    ([-hw, -g.exit_depth, 0.0], [hw, g.height, g.b])
}

/// The walls as quadrilaterals (corners in order, SI): the two sidewalls from the orifice
/// edge to the top, and the glass walls (when the case has them) over the box of
/// [`bounds`]. The floor is open while beads flow and is left out.
pub fn wall_quads(case: &Case) -> Vec<[[f64; 3]; 4]> {
    let g = case.geometry();
    let (lo, hi) = bounds(case);
    let (h, hw, e) = (g.height, g.half_width(g.height), 0.5 * g.d0);
    let mut q = vec![
        [[-e, 0.0, 0.0], [-hw, h, 0.0], [-hw, h, g.b], [-e, 0.0, g.b]],
        [[e, 0.0, 0.0], [hw, h, 0.0], [hw, h, g.b], [e, 0.0, g.b]],
    ];
    if g.front_back_walls {
        for z in [0.0, g.b] {
            q.push([
                [lo[0], lo[1], z],
                [hi[0], lo[1], z],
                [hi[0], hi[1], z],
                [lo[0], hi[1], z],
            ]);
        }
    }
    q
}
