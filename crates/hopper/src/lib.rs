//! The paper's quasi-two-dimensional wedge hopper (section 3) on the `dem` core: geometry,
//! presets and the case spec (validated once, into a [`Case`]), filling and settling a bed,
//! and what a run measures (section 2.3): the mass flow rate through the orifice and the
//! binned velocity field.
//!
//! SI inside; the spec, the result file and the CSVs speak the paper's units (cm, cm/s, g/s,
//! degrees) and say so in their field names.

pub mod bed;
pub mod bench;
mod cache;
pub mod case;
mod error;
pub mod flow;
pub mod geometry;
pub mod measure;
mod overrides;
pub mod run;
pub mod snapshot;
pub mod spec;
pub mod system;

pub use case::Case;
pub use error::{Error, FailureKind, Result};
pub use run::{run, run_case, Phase, Progress, RunOptions, RunResult};
pub use spec::{CaseSpec, MeasureTargets, Preset, WarmStart, SIMULATOR_VERSION};

/// SHA-256 of `s`, in hex: case ids and bed keys.
pub fn hash_hex(s: &str) -> String {
    use sha2::Digest;
    let d = sha2::Sha256::digest(s.as_bytes());
    d.iter().map(|b| format!("{b:02x}")).collect()
}
