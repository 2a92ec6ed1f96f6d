//! Mass flow rate from the fitted field, eq 4.6, its spread over r, and the bulk solid
//! fraction implied by comparing it with a measured flow rate (figure 21).

use serde::{Deserialize, Serialize};

use crate::fit::{FieldFit, FitConstants};

/// The radius at which the paper compares ṁc with the measured ṁ, cm.
pub const DEFAULT_R_CM: f64 = 8.75;

/// Material and geometry that turn a velocity field into a mass flow rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MassFlowInputs {
    /// Particle density ρp, g/cm³.
    pub rho_p_g_cm3: f64,
    /// Bulk solid fraction φb.
    pub phi_b: f64,
    /// Thickness B between front and back walls, cm.
    pub b_cm: f64,
    /// Hopper half-angle θw, degrees.
    pub theta_w_deg: f64,
}

impl Default for MassFlowInputs {
    /// The paper's glass beads (ρp = 2.47 g/cm³, φb = 0.62) in its hopper (B = 1.2 cm,
    /// θw = 20°).
    fn default() -> Self {
        MassFlowInputs {
            rho_p_g_cm3: 2.47,
            phi_b: 0.62,
            b_cm: 1.2,
            theta_w_deg: crate::DEFAULT_THETA_W_DEG,
        }
    }
}

/// Eq 4.6: ṁc = 2 ρp φb B θw (a0 + a1 r) [1 − (b0 + b1 r)/3], g/s (θw in radians inside).
///
/// It is the integral of ρp φb v_r over the arc of radius r and both halves of the wedge, ∫
/// r v_r dθ from −θw to θw with v_r from eqs 4.1–4.3; it would not depend on r if the fit were
/// exact (continuity), so its spread over r measures the fit's inconsistency.
pub fn eq46(c: &FitConstants, r_cm: f64, inputs: &MassFlowInputs) -> f64 {
    2.0 * inputs.rho_p_g_cm3
        * inputs.phi_b
        * inputs.b_cm
        * inputs.theta_w_deg.to_radians()
        * (c.a0 + c.a1 * r_cm)
        * (1.0 - (c.b0 + c.b1 * r_cm) / 3.0)
}

/// Eq 4.6 over a range of radii.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MassFlowSpread {
    /// Smallest radius, cm.
    pub r_min_cm: f64,
    /// Largest radius, cm.
    pub r_max_cm: f64,
    /// Smallest ṁc, g/s.
    pub min_g_s: f64,
    /// Largest ṁc, g/s.
    pub max_g_s: f64,
    /// Mean ṁc over the radii, g/s.
    pub mean_g_s: f64,
    /// (max − min)/mean; the paper finds < 5 %.
    pub relative_spread: f64,
}

/// Eq 4.6 at each radius given; `None` for an empty list.
pub fn spread(
    c: &FitConstants,
    radii_cm: &[f64],
    inputs: &MassFlowInputs,
) -> Option<MassFlowSpread> {
    if radii_cm.is_empty() {
        return None;
    }
    let values: Vec<f64> = radii_cm.iter().map(|&r| eq46(c, r, inputs)).collect();
    let fold = |init: f64, f: fn(f64, f64) -> f64, xs: &[f64]| xs.iter().copied().fold(init, f);
    let min = fold(f64::INFINITY, f64::min, &values);
    let max = fold(f64::NEG_INFINITY, f64::max, &values);
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    Some(MassFlowSpread {
        r_min_cm: fold(f64::INFINITY, f64::min, radii_cm),
        r_max_cm: fold(f64::NEG_INFINITY, f64::max, radii_cm),
        min_g_s: min,
        max_g_s: max,
        mean_g_s: mean,
        relative_spread: (max - min) / mean,
    })
}

/// The bulk solid fraction implied by a measured flow rate (figure 21): ṁc/(ρp φb) is the
/// volume flux of the fitted field, so the solid fraction that makes it carry the measured ṁ
/// is φb · ṁ / ṁc.
pub fn implied_bulk_solid_fraction(measured_g_s: f64, mdot_c_g_s: f64, phi_b_assumed: f64) -> f64 {
    phi_b_assumed * measured_g_s / mdot_c_g_s
}

/// Figure 21 over several cases of one particle type: the slope of ṁc/(ρp φb) against
/// ṁ/ρp, fitted through the origin (the two are proportional when the field is exact), is
/// 1/φb. Pairs are (ṁ/ρp, ṁc/(ρp φb)), both cm³/s. `None` with no usable pair.
pub fn bulk_solid_fraction_from_cases(pairs: &[(f64, f64)]) -> Option<f64> {
    let sxx: f64 = pairs.iter().map(|(x, _)| x * x).sum();
    let sxy: f64 = pairs.iter().map(|(x, y)| x * y).sum();
    let slope = sxy / sxx;
    (slope.is_finite() && slope > 0.0).then(|| 1.0 / slope)
}

/// Eq 4.6 for a fit: at one radius, over the fitted radii, and against a measured flow rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MassFlowReport {
    /// The radius of comparison, cm.
    pub r_cm: f64,
    /// ṁc at `r_cm`, g/s.
    pub mass_flow_g_s: f64,
    /// ṁc over the fitted radii.
    pub spread: Option<MassFlowSpread>,
    /// The inputs used.
    pub inputs: MassFlowInputs,
    /// The measured ṁ, g/s, when given.
    pub measured_mass_flow_g_s: Option<f64>,
    /// ṁc / ṁ.
    pub ratio_to_measured: Option<f64>,
    /// φb implied by the measured ṁ.
    pub implied_phi_b: Option<f64>,
}

/// Builds a [`MassFlowReport`] for a fit.
pub fn report(
    fit: &FieldFit,
    r_cm: f64,
    inputs: &MassFlowInputs,
    measured_g_s: Option<f64>,
) -> MassFlowReport {
    let c = fit.constants();
    let mdot = eq46(&c, r_cm, inputs);
    MassFlowReport {
        r_cm,
        mass_flow_g_s: mdot,
        spread: spread(&c, &fit.radii_cm(), inputs),
        inputs: *inputs,
        measured_mass_flow_g_s: measured_g_s,
        ratio_to_measured: measured_g_s.map(|m| mdot / m),
        implied_phi_b: measured_g_s.map(|m| implied_bulk_solid_fraction(m, mdot, inputs.phi_b)),
    }
}
