//! Closing the loop (issue 6): once a grid is ranked, what does the best calibrated case still
//! get wrong, which physical effect that the model lacks does the residual point to, and how
//! much does adding it help.
//!
//! The steps, each a module:
//! 1. [`residual`]: the best case against the measured profile and ṁ on their common bins —
//!    per bin, in ṁ, in the paper's terms (Δa0 … Δb1, ΔF(r), Δv_r0(r)) — and its χ² against
//!    the measurement error, so "fits within noise" is an answer;
//! 2. [`candidates`]: the effects the DEM core can add (rolling resistance, cohesion, glass
//!    friction, rough sidewalls, polydispersity), each with a parameter, range and probe;
//! 3. [`attribute`]: probe runs give each candidate's signature; the residual is regressed on
//!    it beside the friction directions, and the candidates are ranked by ΔBIC with a
//!    significance test;
//! 4. the caller recalibrates with each contender's parameter as a new axis, on the grid
//!    [`grid`] draws; [`verdict`] decides between the contenders, and [`conclude`] builds the
//!    [`Report`] of the error before and after, with its conclusion in words.
//!
//! Nothing here runs the DEM or touches a database: the service runs the probes and the
//! recalibration as ordinary cases and hands the results in.

pub mod attribute;
pub mod candidates;
pub mod conclude;
mod error;
pub mod grid;
mod report;
pub mod residual;
pub mod verdict;

pub use attribute::{
    attribute, recalibration_values, Attribution, CandidateScore, Direction, Probe,
};
pub use candidates::{applicable, candidate, Candidate, Effect, CANDIDATES};
pub use conclude::{conclude, Case, Recalibration};
pub use error::Error;
pub use grid::{friction_neighbours, is_adjacent, recalibration_grid};
pub use report::{Fitted, Report, Summary};
pub use residual::{Layout, Observation, Residual};
pub use verdict::{contenders, verdict, Decided, CONTENDER_SHARE, MAX_CONTENDERS};
