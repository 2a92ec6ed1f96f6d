//! What a system is built from: the contact law and friction, gravity and the time step, the
//! domain's periodic boundaries, the recycling of particles, the flux plane.

use serde::{Deserialize, Serialize};

use crate::params::{Adhesion, ContactLaw, Friction, RollingModel};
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

/// A plane y = `y` through which the mass flux of particles with x in [x_min, x_max] is
/// counted every step (the orifice), in bins of `bin_s` seconds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FluxPlane {
    pub y: f64,
    pub x_min: f64,
    pub x_max: f64,
    pub bin_s: f64,
}
