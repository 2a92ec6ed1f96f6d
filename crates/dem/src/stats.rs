//! What a run reports besides the particles: counters, the largest overlap, time per stage.

use serde::{Deserialize, Serialize};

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
