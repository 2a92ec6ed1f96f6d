//! The Beverloo correlation for a quasi-2D orifice, fitted in the paper's linear form, eq 4.5:
//! (ṁ/ρp)^{2/3} / dp = (C φb B √g)^{2/3} (D0/dp − k).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::linfit::{wls, SeScaling};

/// One measured (orifice width, mass flow rate) pair.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BeverlooPoint {
    /// Orifice width D0, cm.
    pub d0_cm: f64,
    /// Mass flow rate ṁ, g/s.
    pub mdot_g_s: f64,
}

/// The particle type and hopper of a set of points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BeverlooInputs {
    /// Particle density ρp, g/cm³.
    pub rho_p_g_cm3: f64,
    /// Particle diameter dp, cm.
    pub d_p_cm: f64,
    /// Thickness B, cm.
    pub b_cm: f64,
    /// Gravity, cm/s².
    pub g_cm_s2: f64,
}

/// Result of [`fit`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BeverlooFit {
    /// C φb.
    pub c_phi_b: f64,
    /// Its standard error (propagated from the line fit).
    pub c_phi_b_se: f64,
    /// k, in particle diameters.
    pub k: f64,
    /// Its standard error.
    pub k_se: f64,
    /// Slope of eq 4.5, (C φb B √g)^{2/3}, cm/s^{2/3}.
    pub slope: f64,
    /// Intercept of eq 4.5, −k · slope.
    pub intercept: f64,
    /// R² of the line.
    pub r2: f64,
    /// Points fitted.
    pub n: usize,
}

/// Why a Beverloo fit failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BeverlooError {
    /// The line has two parameters; three points are needed for an error estimate.
    #[error("{0} point(s); the Beverloo fit needs at least 3")]
    TooFewPoints(usize),
    /// A value is not finite or not positive.
    #[error("point {index}: {problem}")]
    BadPoint {
        /// 0-based index.
        index: usize,
        /// What is wrong.
        problem: String,
    },
    /// An input (ρp, dp, B, g) is not finite and positive.
    #[error("invalid input: {0}")]
    BadInput(String),
    /// All D0 equal, or a non-positive slope.
    #[error("the points do not determine the line: {0}")]
    Degenerate(String),
}

/// Eq 1.1: ṁ = C φb B ρp √g (D0 − k dp)^{3/2}, g/s; zero when D0 ≤ k dp.
pub fn mass_flow_g_s(c_phi_b: f64, k: f64, d0_cm: f64, inputs: &BeverlooInputs) -> f64 {
    let opening = (d0_cm - k * inputs.d_p_cm).max(0.0);
    c_phi_b * inputs.b_cm * inputs.rho_p_g_cm3 * inputs.g_cm_s2.sqrt() * opening.powf(1.5)
}

/// Fits C φb and k from (D0, ṁ) pairs of one particle type by the straight line of eq 4.5,
/// Y = s X + c with X = D0/dp and Y = (ṁ/ρp)^{2/3}/dp; then C φb = s^{3/2}/(B √g) and
/// k = −c/s. Standard errors are scaled by the reduced χ² of the line.
pub fn fit(
    points: &[BeverlooPoint],
    inputs: &BeverlooInputs,
) -> Result<BeverlooFit, BeverlooError> {
    for (name, v) in [
        ("rho_p_g_cm3", inputs.rho_p_g_cm3),
        ("d_p_cm", inputs.d_p_cm),
        ("b_cm", inputs.b_cm),
        ("g_cm_s2", inputs.g_cm_s2),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(BeverlooError::BadInput(format!("{name} = {v} must be > 0")));
        }
    }
    if points.len() < 3 {
        return Err(BeverlooError::TooFewPoints(points.len()));
    }
    for (index, p) in points.iter().enumerate() {
        if !(p.d0_cm.is_finite() && p.d0_cm > 0.0) {
            return Err(BeverlooError::BadPoint {
                index,
                problem: format!("orifice width {} cm must be > 0", p.d0_cm),
            });
        }
        if !(p.mdot_g_s.is_finite() && p.mdot_g_s > 0.0) {
            return Err(BeverlooError::BadPoint {
                index,
                problem: format!("mass flow rate {} g/s must be > 0", p.mdot_g_s),
            });
        }
    }
    let n = points.len();
    let dp = inputs.d_p_cm;
    let x = DMatrix::from_fn(n, 2, |i, j| if j == 0 { points[i].d0_cm / dp } else { 1.0 });
    let y = DVector::from_iterator(
        n,
        points
            .iter()
            .map(|p| (p.mdot_g_s / inputs.rho_p_g_cm3).powf(2.0 / 3.0) / dp),
    );
    let line = wls(&x, &y, None, SeScaling::ReducedChi2)
        .map_err(|e| BeverlooError::Degenerate(format!("{e:?}")))?;
    let (s, c) = (line.params[0], line.params[1]);
    if s <= 0.0 {
        return Err(BeverlooError::Degenerate(format!(
            "slope {s} ≤ 0: the flow rate does not grow with the orifice"
        )));
    }
    let bg = inputs.b_cm * inputs.g_cm_s2.sqrt();
    let c_phi_b = s.powf(1.5) / bg;
    let k = -c / s;
    let cov = &line.cov;
    // Delta method: d(Cφb)/ds = 1.5 s^{1/2}/(B√g); dk/ds = c/s², dk/dc = −1/s.
    let d_cphi = 1.5 * s.sqrt() / bg;
    let c_phi_b_se = (d_cphi * d_cphi * cov[(0, 0)]).max(0.0).sqrt();
    let (gs, gc) = (c / (s * s), -1.0 / s);
    let k_var = gs * gs * cov[(0, 0)] + 2.0 * gs * gc * cov[(0, 1)] + gc * gc * cov[(1, 1)];
    Ok(BeverlooFit {
        c_phi_b,
        c_phi_b_se,
        k,
        k_se: k_var.max(0.0).sqrt(),
        slope: s,
        intercept: c,
        r2: line.r2,
        n,
    })
}
