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
//! # Where the contact law lives
//!
//! Eq 3.1 is written once, in `contact::eq31` (normal spring–dashpot, tangential spring with
//! history, the Coulomb cap). Two paths call it: `forces::contact_lanes`, the batched kernel
//! of plain pair contacts, and `contact::hooke_history`, which adds the extensions and serves
//! every wall contact and, when an extension is on, every pair. The friction coefficient of a
//! pair comes from [`Friction::for_pair`]; whether a model needs a rolling-history slot, from
//! [`RollingModel::keeps_history`].
//!
//! ## Adding a contact sub-model
//! 1. Its parameters go into `params` (a field of [`SystemConfig`] or a variant of
//!    [`RollingModel`]), with a `validate` that names the field.
//! 2. Its force or torque goes into `hooke_history`, after `eq31`; if it needs per-contact
//!    memory, give it a history slot the way rolling does (`NeighborList::roll`,
//!    `System::wall_roll`), which the neighbour rebuilds and the spatial sort carry along.
//! 3. Route pairs to the extension path when it is on (`pair_pass`'s `ext`): the batched
//!    kernel is plain eq 3.1 only. A change to eq 3.1 itself goes into `eq31` and reaches both
//!    paths; the test `plain_and_extension_paths_agree_bitwise` holds them together.
//! 4. Test it against a closed form (as `rolling_resistance_decelerates_at_five_sevenths_mu_r_g`),
//!    and bump `hopper::SIMULATOR_VERSION`: results change, and so must case ids.
//!
//! Determinism: the pair pass runs fixed blocks of rows in a fixed order whatever the number
//! of threads (see `forces`), so a system gives bit-identical trajectories on any number of
//! threads.

mod config;
mod contact;
mod error;
mod forces;
mod neighbor;
mod params;
mod particles;
#[cfg(target_arch = "x86_64")]
mod simd;
mod slices;
mod stats;
mod system;
mod team;
mod walls;

pub use error::{Error, Result};
pub use forces::Listing;
pub use params::{
    collision_time, damping_for_restitution, kn_for_collision_time, Adhesion, ContactLaw, Friction,
    RollingModel,
};
pub use particles::{Particles, SPHERE_INERTIA_FACTOR};
pub use system::{
    Domain, FluxPlane, Recycle, RecycleMode, StageTimes, StepStats, System, SystemConfig,
    MAX_WALLS, REINSERT_TRIES,
};
pub use walls::{Wall, WallShape};

/// Three-vector used throughout (SI units).
pub type Vec3 = nalgebra::Vector3<f64>;
