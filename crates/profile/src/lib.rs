//! Binned (r, θ) velocity fields of the quasi-2D wedge hopper and the paper's analysis of them.
//!
//! A [`Profile`] is a set of bins on the polar grid centred on the wedge's virtual apex, as
//! measured in the front layer of the experiment or averaged from a DEM run. From it this crate
//! computes the numbers of Yogi & Khakhar (J. Fluid Mech. 2026, section 4):
//!
//! - [`fit`]: the two-stage fit of eqs 4.1–4.3 (centreline speed `a0/r + a1`, effective wall
//!   friction `b0 + b1 r`), with standard errors, R² of every stage and the rough-wall cut;
//! - [`continuity`]: the tangential velocity that continuity implies, eq 4.4, and its comparison
//!   with the measured one;
//! - [`massflow`]: the mass flow rate from the fitted field, eq 4.6, and the bulk solid fraction
//!   it implies against a measured flow rate (figure 21);
//! - [`beverloo`]: the Beverloo correlation in the linear form of eq 4.5;
//! - [`compare`]: two fields on their common bins (RMSE, χ², per-bin error, fit differences).
//!
//! # Units
//!
//! This crate works in the paper's units, because its inputs and outputs are the paper's CSV
//! format and fit constants: lengths in cm, speeds in cm/s, angles in degrees (converted to
//! radians only inside formulas that need it, eqs 4.4 and 4.6), densities in g/cm³, mass flow
//! rates in g/s, gravity in cm/s². Field names carry their unit (`r_cm`, `mass_flow_g_s`) except
//! the fit constants `a0` (cm²/s), `a1` (cm/s), `b0` (1) and `b1` (1/cm), which keep the paper's
//! names.
//!
//! No IO happens here except [`Profile::from_csv_path`].

pub mod beverloo;
pub mod cartesian;
pub mod compare;
pub mod continuity;
mod csv;
pub mod datasets;
mod error;
mod field;
pub mod fit;
mod linfit;
pub mod massflow;
pub mod regrid;
mod table;

pub use error::ProfileError;
pub use field::{Bin, Profile, RadiusBins};
pub use fit::{FieldFit, FitConstants, FitOptions};
pub use table::Wedge;

/// The hopper's half-angle in the paper's experiments, degrees (θw = 20°).
pub const DEFAULT_THETA_W_DEG: f64 = 20.0;

/// Gravity in the paper's units, cm/s²: the g the DEM runs with (`hopper::run::G` is this in
/// SI), so that ṁ from Beverloo (eq 4.5) and from the field (eq 4.6) use the same g as the
/// runs they are compared with. (Standard gravity, 980.665, is 0.03 % less.)
pub const G_CM_S2: f64 = 981.0;
