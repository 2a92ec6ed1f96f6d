//! The tangential velocity that continuity implies for the fitted radial field, eq 4.4, and
//! its comparison with a measured v_θ (figure 10): a check of the paper's assumption of a
//! constant bulk density.

use serde::{Deserialize, Serialize};

use crate::fit::FitConstants;
use crate::Profile;

/// Eq 4.4: v_θ(r, θ) = −a1 θ + [a1 b0 + a0 b1 + 2 a1 b1 r] θ³ / (3 θw²), cm/s, θ in radians
/// inside the formula (this takes degrees).
///
/// It follows from ∂(r v_r)/∂r + ∂v_θ/∂θ = 0 with v_r from eqs 4.1–4.3 and v_θ(θ = 0) = 0,
/// in the paper's sign convention; measured speeds are absolute values, so compare
/// `vtheta_eq44(..).abs()` with them. It vanishes at θ = 0 always, and at θ = θw where
/// a1 b0 + a0 b1 + 2 a1 b1 r = 3 a1 (the wall condition).
pub fn vtheta_eq44(c: &FitConstants, r_cm: f64, theta_deg: f64, theta_w_deg: f64) -> f64 {
    let th = theta_deg.to_radians();
    let thw = theta_w_deg.to_radians();
    -c.a1 * th
        + (c.a1 * c.b0 + c.a0 * c.b1 + 2.0 * c.a1 * c.b1 * r_cm) * th.powi(3) / (3.0 * thw * thw)
}

/// One bin of [`VthetaComparison`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VthetaBin {
    /// Bin radius, cm.
    pub r_cm: f64,
    /// Bin angle, degrees.
    pub theta_deg: f64,
    /// Measured |v_θ|, cm/s.
    pub measured_cm_s: f64,
    /// |eq 4.4|, cm/s.
    pub predicted_cm_s: f64,
    /// Standard error of the measurement, cm/s.
    pub se_cm_s: Option<f64>,
}

/// Measured v_θ against eq 4.4 over the bins that carry a v_θ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VthetaComparison {
    /// Bins compared.
    pub n_bins: usize,
    /// Root-mean-square of measured − predicted, cm/s.
    pub rmse_cm_s: f64,
    /// Mean of measured − predicted, cm/s (a bias, e.g. from taking absolute values of noise).
    pub mean_diff_cm_s: f64,
    /// Largest |v_θ| predicted, cm/s.
    pub max_predicted_cm_s: f64,
    /// Largest |v_θ| measured, cm/s.
    pub max_measured_cm_s: f64,
    /// Σ ((measured − predicted)/se)² / n when every compared bin has a standard error.
    pub chi2_per_bin: Option<f64>,
    /// Per-bin values.
    pub bins: Vec<VthetaBin>,
}

/// Compares the profile's measured v_θ with |eq 4.4| for the given constants; `None` when no
/// bin carries a v_θ.
pub fn compare_vtheta(profile: &Profile, c: &FitConstants) -> Option<VthetaComparison> {
    let theta_w = profile.theta_w_deg;
    let bins: Vec<VthetaBin> = profile
        .bins()
        .iter()
        .filter_map(|b| {
            b.vtheta_cm_s.map(|m| VthetaBin {
                r_cm: b.r_cm,
                theta_deg: b.theta_deg,
                measured_cm_s: m.abs(),
                predicted_cm_s: vtheta_eq44(c, b.r_cm, b.theta_deg, theta_w).abs(),
                se_cm_s: b.vtheta_se_cm_s,
            })
        })
        .collect();
    if bins.is_empty() {
        return None;
    }
    let n = bins.len() as f64;
    let diff = |b: &VthetaBin| b.measured_cm_s - b.predicted_cm_s;
    let rmse = (bins.iter().map(|b| diff(b).powi(2)).sum::<f64>() / n).sqrt();
    let mean = bins.iter().map(diff).sum::<f64>() / n;
    let chi2 = bins
        .iter()
        .map(|b| b.se_cm_s.map(|se| (diff(b) / se).powi(2)))
        .sum::<Option<f64>>()
        .map(|c| c / n);
    let max = |f: fn(&VthetaBin) -> f64| bins.iter().map(f).fold(0.0, f64::max);
    Some(VthetaComparison {
        n_bins: bins.len(),
        rmse_cm_s: rmse,
        mean_diff_cm_s: mean,
        max_predicted_cm_s: max(|b| b.predicted_cm_s),
        max_measured_cm_s: max(|b| b.measured_cm_s),
        chi2_per_bin: chi2,
        bins,
    })
}
