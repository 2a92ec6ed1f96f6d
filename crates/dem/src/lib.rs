//! Soft-sphere discrete-element method (DEM) core.
//!
//! Units are SI throughout (m, kg, s, N, rad). The crate does no I/O, spawns no threads of its
//! own beyond the rayon pool it is given, and has no error path inside [`System::step`]:
//! parameters are validated when a system is built, and non-finite state becomes a diagnostic
//! ([`StepStats::non_finite`]) that the caller reports.
//!
//! The contact law is the paper's eq 3.1 (Hookean normal spring with viscous damping and a
//! tangential spring with history, capped by Coulomb friction), as in LAMMPS
//! `gran/hooke/history` and `fix wall/gran`, plus optional rolling resistance and adhesion.
//!
//! Determinism: the pair pass runs fixed blocks of rows in a fixed order whatever the number
//! of threads (see `forces`), so a system gives bit-identical trajectories on any number of
//! threads.

mod contact;
mod error;
mod forces;
mod neighbor;
mod params;
mod particles;
mod system;
mod team;
mod walls;

pub use contact::{collision_time, damping_for_restitution, kn_for_collision_time};
pub use error::{Error, Result};
pub use params::{Adhesion, ContactLaw, Friction, RollingModel};
pub use particles::{Particles, SPHERE_INERTIA_FACTOR};
pub use system::{
    Domain, FluxPlane, Recycle, RecycleMode, StageTimes, StepStats, System, SystemConfig,
    MAX_WALLS, REINSERT_TRIES,
};
pub use walls::{Wall, WallShape};

/// Three-vector used throughout (SI units).
pub type Vec3 = nalgebra::Vector3<f64>;
