//! Data shipped with the crate: the reference measured field that the service uses as its
//! default dataset.

use crate::fit::FitConstants;
use crate::{Profile, ProfileError, DEFAULT_THETA_W_DEG};

/// GS1.5 glass beads, orifice D0 = 2.5 cm, smooth sidewalls, front layer, in the reference CSV
/// format (a copy of `shared/reference/gs15-d25-smooth.csv`).
pub const GS15_D25_SMOOTH: &str = include_str!("../data/gs15-d25-smooth.csv");

/// Where [`GS15_D25_SMOOTH`] comes from.
pub const GS15_D25_SMOOTH_PROVENANCE: &str =
    "Reconstructed, not raw: Yogi & Khakhar, \"Granular flow in a \
quasi-two-dimensional wedge-shaped hopper: experiments and simulations\", J. Fluid Mech. (2026), \
CC BY 4.0, publish the fit for GS1.5 glass beads, D0 = 2.5 cm, smooth walls, not the bins. The \
bins (dr = 0.2 cm, dθ = 2°, θ = 1°…19°) are generated from eqs 4.1–4.4 with the published \
a0 = 214 cm²/s, a1 = 2.4 cm/s, b0 = 0.23, b1 = 0.03 1/cm, with seeded Gaussian scatter at the \
stated standard error (1.5 % of v_r). Measured mass flow rate for this case: 229 g/s.";

/// The measured mass flow rate of the GS1.5, D0 = 2.5 cm, smooth-wall case, g/s.
pub const GS15_D25_SMOOTH_MEASURED_MASS_FLOW_G_S: f64 = 229.0;

/// Orifice width of the GS1.5 reference case, cm.
pub const GS15_D25_SMOOTH_D0_CM: f64 = 2.5;

/// The paper's published fit for the GS1.5, D0 = 2.5 cm, smooth-wall case (section 4.2).
pub const GS15_D25_PUBLISHED_FIT: FitConstants = FitConstants {
    a0: 214.0,
    a1: 2.4,
    b0: 0.23,
    b1: 0.03,
};

/// The fit the paper's calibrated DEM ({μg, μp, μw} = {0.15, 0.4, 0.4}) gives for the same
/// case (section 4.5).
pub const GS15_D25_DEM_CALIBRATED_FIT: FitConstants = FitConstants {
    a0: 221.0,
    a1: 0.2,
    b0: 0.25,
    b1: 0.02,
};

/// [`GS15_D25_SMOOTH`] parsed (θw = 20°).
pub fn gs15_d25_smooth() -> Result<Profile, ProfileError> {
    Profile::from_csv_str(GS15_D25_SMOOTH, DEFAULT_THETA_W_DEG)
}
