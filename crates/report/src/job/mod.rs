//! The job figures: ṁ over the grid (paper figure 22), the measured field against the best
//! case (figures 23, 24a), the per-radius constants (figures 9b, 9c / 24b, c) and the residual
//! map, one file each (figures 23 and 24a share the radii they show, in `radii`); here, what
//! they are drawn from.

use profile::{FieldFit, FitOptions, Profile};

mod constants;
mod mass_flow;
mod posterior;
mod radii;
mod residual;
mod vr_theta;
mod vr_x2;

pub use constants::{f_r, vr0_inverse_r};
pub use mass_flow::mass_flow_grid;
pub use posterior::{convergence, corner, surrogate_maps};
pub use residual::residual_map;
pub use vr_theta::vr_theta;
pub use vr_x2::vr_x2;

/// One finished case on figure 22.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlowPoint {
    pub mu_g: f64,
    pub mu_p: f64,
    pub mu_w: f64,
    pub mass_flow_g_s: f64,
    pub mass_flow_se_g_s: Option<f64>,
}

/// The measured field and its two-stage fit (over all its radii, as the paper fits it).
#[derive(Clone, Debug)]
pub struct Measured {
    pub profile: Profile,
    pub fit: Option<FieldFit>,
    pub fit_error: Option<String>,
}

impl Measured {
    /// Fits `profile` with the default options of the profile crate.
    pub fn new(profile: Profile) -> Self {
        let (fit, fit_error) = match profile::fit::fit_two_stage(&profile, &FitOptions::default()) {
            Ok(f) => (Some(f), None),
            Err(e) => (None, Some(e.to_string())),
        };
        Self {
            profile,
            fit,
            fit_error,
        }
    }
}

/// A case's field (usually the best-ranked case) and its fit.
#[derive(Clone, Debug)]
pub struct Model {
    /// How the figures name it, e.g. `best case μg = 0.15, μp = 0.4, μw = 0.4`.
    pub label: String,
    pub profile: Profile,
    pub fit: Option<FieldFit>,
    pub fit_error: Option<String>,
}

/// Everything the job figures are drawn from.
#[derive(Clone, Debug)]
pub struct JobInputs {
    pub flow_points: Vec<FlowPoint>,
    pub measured_mass_flow_g_s: f64,
    /// Relative, e.g. 0.05.
    pub mass_flow_tolerance: f64,
    pub measured: Measured,
    pub model: Option<Model>,
    /// The r range the ranking compares, cm.
    pub r_range_cm: (f64, f64),
    /// The posterior over the job's parameters (issue 19), or why there is none.
    pub posterior: Result<std::sync::Arc<calib::PosteriorReport>, String>,
}
