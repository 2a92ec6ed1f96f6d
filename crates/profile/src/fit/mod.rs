//! The two-stage fit of section 4.2: eq 4.1 at each radius, then eqs 4.2 and 4.3 across radii,
//! then eq 4.1 again with F(r) fixed by eq 4.3 and eq 4.2 refitted, as the paper does to damp
//! the scatter of F that comes from fitting a slope at each radius.
//!
//! Every fit is a linear (weighted) least-squares fit by one solver (nalgebra's SVD):
//! eq 4.1 is linear in (v_r0, −v_r0 F) against x = (θ/θw)², eq 4.2 in (a0, a1) against 1/r,
//! eq 4.3 in (b0, b1) against r, and the stage-2 refit in v_r0 against 1 − F(r) x.
//!
//! # Weights and standard errors
//!
//! Stage 1 and stage 2 at each radius weight bins by 1/se² when every bin has `vr_se_cm_s`
//! ([`Weighting::Auto`]), else equally. Eqs 4.2 and 4.3 weight each radius by 1/var of its
//! fitted v_r0 or F — from the input standard errors when there are any, else from the scatter
//! — so noisy radii count less; a radius with zero variance (noise-free data) makes that fit
//! unweighted. The standard errors reported come from the fit covariance scaled by the reduced
//! χ² ([`SeScaling::ReducedChi2`], the default; [`SeScaling::Absolute`] keeps it unscaled).
//! The standard error of F at a radius is propagated from the covariance of (v_r0, −v_r0 F).
//! `a0`, `a1` are those of stage 2, and their standard errors add to the stage-2 eq 4.2
//! covariance the part that comes from the uncertainty of (b0, b1), which stage 2 takes as
//! exact: J cov(b) Jᵀ with J = ∂(a0, a1)/∂(b0, b1). Without it they are about 25 % too small
//! (checked against the scatter over synthetic replicas in the tests); the conditional values
//! are reported as `a0_se_fixed_f`, `a1_se_fixed_f`. `b0`, `b1` are those of eq 4.3 in stage 1
//! (stage 2 keeps them); stage-1 `a0`, `a1` are reported too. R² values are weighted the same
//! way as their fit.
//!
//! # Rough walls
//!
//! Where F > 1 the quadratic law would give negative v_r near the wall, while the measured v_r
//! plateaus at about zero there (figure 17); the paper fits only (θ/θw)² < 0.6. Here the cut
//! is chosen from the data ([`RoughWall::Auto`]): every threshold between two adjacent values
//! of (θ/θw)² in the profile is a candidate, excluding the bins at and beyond it at every
//! radius. A candidate is admissible when every radius keeps at least 3 bins and, at more than
//! half of the radii that lose bins, the quadratic fitted to the kept bins predicts v_r ≤ 0 at
//! the outermost bin — the physically impossible region where the law must not be fitted.
//! Each admissible candidate is scored as a two-part model (eq 4.1 on the kept bins, a constant
//! plateau per radius on the excluded ones) by the Bayesian information criterion; the best one
//! is applied only if it beats eq 4.1 on all bins. Smooth walls (F < 1 everywhere) therefore
//! never lose a bin. [`RoughWall::Off`] fits all bins (the naive fit); [`RoughWall::Threshold`]
//! imposes a cut.

mod cut;
mod stages;
mod summary;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

pub use crate::linfit::SeScaling;
use crate::linfit::{r_squared, wls, LinFit, LinFitError};
use crate::Profile;
use cut::*;
use stages::*;
use summary::*;

/// The four constants of eqs 4.2 and 4.3, which with eq 4.1 give the whole field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitConstants {
    /// Eq 4.2, cm²/s.
    pub a0: f64,
    /// Eq 4.2, cm/s.
    pub a1: f64,
    /// Eq 4.3, dimensionless.
    pub b0: f64,
    /// Eq 4.3, 1/cm.
    pub b1: f64,
}
impl FitConstants {
    /// Eq 4.2: centreline speed v_r0(r) = a0/r + a1, cm/s.
    pub fn vr0_cm_s(&self, r_cm: f64) -> f64 {
        self.a0 / r_cm + self.a1
    }

    /// Eq 4.3: effective wall friction F(r) = b0 + b1 r.
    pub fn f(&self, r_cm: f64) -> f64 {
        self.b0 + self.b1 * r_cm
    }

    /// Eq 4.1 with eqs 4.2 and 4.3: v_r = v_r0(r) [1 − F(r) (θ/θw)²], cm/s.
    pub fn vr_cm_s(&self, r_cm: f64, theta_deg: f64, theta_w_deg: f64) -> f64 {
        let s = theta_deg / theta_w_deg;
        self.vr0_cm_s(r_cm) * (1.0 - self.f(r_cm) * s * s)
    }
}
/// Which bins carry weight in the fits of eq 4.1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Weighting {
    /// 1/se² when every bin has `vr_se_cm_s`, equal weights otherwise.
    #[default]
    Auto,
    /// Equal weights whatever the profile carries.
    Unweighted,
}
/// How the near-wall plateau of rough walls is handled.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoughWall {
    /// Detect the plateau from the data (see the module docs).
    #[default]
    Auto,
    /// Fit every bin.
    Off,
    /// Exclude bins with (θ/θw)² ≥ `x2` (the paper's rough-wall fits use 0.6).
    Threshold {
        /// The (θ/θw)² threshold.
        x2: f64,
    },
}
/// Options of [`fit_two_stage`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FitOptions {
    /// Weight radii in eqs 4.2 and 4.3 by 1/var of their v_r0 or F (default true); false
    /// fits the per-radius values with equal weights.
    pub weight_radii: bool,
    /// Bin weights in eq 4.1.
    pub weighting: Weighting,
    /// How parameter standard errors are derived.
    pub se_scaling: SeScaling,
    /// Rough-wall plateau handling.
    pub rough_wall: RoughWall,
}
impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            weight_radii: true,
            weighting: Weighting::Auto,
            se_scaling: SeScaling::ReducedChi2,
            rough_wall: RoughWall::Auto,
        }
    }
}
/// The fits at one radius.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RadiusFit {
    /// The radius, cm.
    pub r_cm: f64,
    /// Bins at this radius.
    pub n_bins: usize,
    /// Bins fitted (the rest lie beyond the rough-wall cut).
    pub n_used: usize,
    /// Stage 1, eq 4.1: centreline speed, cm/s.
    pub vr0_stage1_cm_s: f64,
    /// Its standard error, cm/s.
    pub vr0_stage1_se_cm_s: f64,
    /// Stage 1, eq 4.1: effective wall friction F.
    pub f_stage1: f64,
    /// Its standard error.
    pub f_stage1_se: f64,
    /// R² of eq 4.1 in stage 1.
    pub r2_stage1: f64,
    /// F(r) from eq 4.3, fixed in stage 2.
    pub f_eq43: f64,
    /// Stage 2, eq 4.1 with F fixed: centreline speed, cm/s.
    pub vr0_cm_s: f64,
    /// Its standard error, cm/s.
    pub vr0_se_cm_s: f64,
    /// R² of eq 4.1 in stage 2.
    pub r2_stage2: f64,
}
/// The rough-wall cut that was applied (or not), and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoughWallCut {
    /// `auto`, `off` or `threshold`.
    pub mode: String,
    /// True when bins were excluded.
    pub applied: bool,
    /// Bins with (θ/θw)² ≥ this were excluded; `None` when nothing was.
    pub x2_threshold: Option<f64>,
    /// The same threshold as an angle, degrees.
    pub theta_threshold_deg: Option<f64>,
    /// θw minus that angle: the width of the excluded near-wall band, degrees (the paper's
    /// 0.6 is 4.5° from the wall).
    pub wall_band_deg: Option<f64>,
    /// Bins excluded from all fits.
    pub excluded_bins: usize,
    /// Radii that lost at least one bin.
    pub radii_with_exclusions: usize,
    /// Mean v_r of the excluded bins, cm/s: the plateau level.
    pub plateau_mean_vr_cm_s: Option<f64>,
    /// Mean over radii of (plateau v_r)/(fitted v_r0): how close to zero the plateau is.
    pub plateau_relative_to_vr0: Option<f64>,
    /// Admissible thresholds scored (auto mode).
    pub candidates_admissible: usize,
    /// Bayesian information criterion of eq 4.1 on all bins (auto mode).
    pub bic_no_cut: Option<f64>,
    /// Best BIC among admissible cuts (auto mode), whether or not it was applied.
    pub bic_best_cut: Option<f64>,
}
/// Result of [`fit_two_stage`]: the paper's constants with standard errors, R² of every stage,
/// the per-radius values and the rough-wall cut.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FieldFit {
    /// Eq 4.2 after stage 2, cm²/s.
    pub a0: f64,
    /// Standard error of `a0`, including the uncertainty of F(r) fixed in stage 2.
    pub a0_se: f64,
    /// Standard error of `a0` with F(r) taken as exact (the stage-2 eq 4.2 fit alone).
    pub a0_se_fixed_f: f64,
    /// Eq 4.2 after stage 2, cm/s.
    pub a1: f64,
    /// Standard error of `a1`, including the uncertainty of F(r) fixed in stage 2.
    pub a1_se: f64,
    /// Standard error of `a1` with F(r) taken as exact.
    pub a1_se_fixed_f: f64,
    /// Eq 4.3 (stage 1), dimensionless.
    pub b0: f64,
    /// Standard error of `b0`.
    pub b0_se: f64,
    /// Eq 4.3 (stage 1), 1/cm.
    pub b1: f64,
    /// Standard error of `b1`.
    pub b1_se: f64,
    /// R² of eq 4.2 in stage 2 (the fit giving `a0`, `a1`).
    pub r2_eq42: f64,
    /// R² of eq 4.3 (the fit giving `b0`, `b1`).
    pub r2_eq43: f64,
    /// Eq 4.2 in stage 1, cm²/s.
    pub a0_stage1: f64,
    /// Its standard error.
    pub a0_stage1_se: f64,
    /// Eq 4.2 in stage 1, cm/s.
    pub a1_stage1: f64,
    /// Its standard error.
    pub a1_stage1_se: f64,
    /// R² of eq 4.2 in stage 1.
    pub r2_eq42_stage1: f64,
    /// Smallest R² of eq 4.1 over the radii, stage 1.
    pub r2_eq41_min_stage1: f64,
    /// Smallest R² of eq 4.1 over the radii, stage 2.
    pub r2_eq41_min_stage2: f64,
    /// R² of the final field (eqs 4.1–4.3 with the constants above) over all fitted bins.
    pub r2_field: f64,
    /// χ² per degree of freedom of the final field over the fitted bins (weighted fits only).
    pub chi2_per_dof_field: Option<f64>,
    /// θw, degrees.
    pub theta_w_deg: f64,
    /// True when bins were weighted by 1/se².
    pub weighted: bool,
    /// How standard errors were derived.
    pub se_scaling: SeScaling,
    /// Bins in the profile.
    pub n_bins: usize,
    /// Bins fitted.
    pub n_bins_used: usize,
    /// Per-radius fits, radii ascending.
    pub radii: Vec<RadiusFit>,
    /// The rough-wall cut.
    pub rough_wall_cut: RoughWallCut,
    /// Radii left out of the fit because they have fewer than three angles (the free
    /// surface, a PIV mask or the orifice cut them): eq 4.1 has two parameters per radius.
    #[serde(default)]
    pub radii_left_out: Vec<LeftOutRadius>,
}
/// A radius the stage-1 fit left out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeftOutRadius {
    /// The radius, cm.
    pub r_cm: f64,
    /// Angles it has.
    pub n_angles: usize,
}
impl LeftOutRadius {
    /// One line for a fit's notes.
    pub fn note(&self) -> String {
        format!(
            "radius r = {} cm left out of the fit: {} angle(s), eq 4.1 needs at least 3",
            self.r_cm, self.n_angles
        )
    }
}
impl FieldFit {
    /// The four constants a0, a1, b0, b1.
    pub fn constants(&self) -> FitConstants {
        FitConstants {
            a0: self.a0,
            a1: self.a1,
            b0: self.b0,
            b1: self.b1,
        }
    }

    /// The fitted radii, cm.
    pub fn radii_cm(&self) -> Vec<f64> {
        self.radii.iter().map(|r| r.r_cm).collect()
    }
}
/// Why a fit failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Eqs 4.2 and 4.3 have two parameters each and need at least three radii.
    #[error("{found} radius/radii with at least 3 angles in the profile; eqs 4.2 and 4.3 need at least 3")]
    TooFewRadii {
        /// Radii found.
        found: usize,
    },
    /// A radius keeps fewer than 3 bins after the rough-wall cut.
    #[error("radius r = {r_cm} cm keeps {kept} bin(s) after the rough-wall cut; eq 4.1 needs at least 3")]
    TooFewAngles {
        /// The radius, cm.
        r_cm: f64,
        /// Bins kept.
        kept: usize,
    },
    /// The fitted centreline speed is zero, so F = −slope/v_r0 is undefined.
    #[error("fitted centreline speed v_r0 is zero at r = {r_cm} cm, F is undefined")]
    ZeroCentrelineVelocity {
        /// The radius, cm.
        r_cm: f64,
    },
    /// A design matrix is singular (all angles equal, all radii equal, …).
    #[error("{what}: the data do not determine the parameters (singular design)")]
    Singular {
        /// Which fit.
        what: String,
    },
    /// An option is out of range.
    #[error("invalid fit option: {0}")]
    InvalidOption(String),
}
fn lin_err(what: impl Into<String>, e: LinFitError) -> FitError {
    let what = what.into();
    match e {
        LinFitError::TooFewPoints { n, .. } => FitError::Singular {
            what: format!("{what} ({n} points)"),
        },
        LinFitError::Singular | LinFitError::BadInput => FitError::Singular { what },
    }
}
/// The two-stage fit of section 4.2 (eqs 4.1–4.3); see the module docs for weights, standard
/// errors and the rough-wall cut. Its steps, in the paper's order: the radii as fit inputs
/// (`radius_data`), the rough-wall cut (`choose_cut`, `apply_cut`), stage 1 (eq 4.1 at each
/// radius, then eqs 4.2 and 4.3 across radii: `stage_one`), stage 2 (eq 4.1 with F(r) of
/// eq 4.3, then eq 4.2 again: `stage_two`), the covariance of (a0, a1) with the uncertainty of
/// (b0, b1) (`a_covariance`) and the final field over the fitted bins (`field_residuals`,
/// `radius_fits`).
pub fn fit_two_stage(profile: &Profile, opts: &FitOptions) -> Result<FieldFit, FitError> {
    let theta_w = profile.theta_w_deg;
    let weighted = opts.weighting == Weighting::Auto && profile.has_vr_se();
    let (data, radii_left_out) = radius_data(profile, weighted)?;
    let cut = choose_cut(&data, opts.rough_wall, theta_w, weighted, opts.se_scaling)?;
    let kept = apply_cut(&data, cut.threshold)?;

    let stage1 = stage_one(&kept, weighted, opts)?;
    let (b0, b1) = (stage1.eq43.params[0], stage1.eq43.params[1]);
    let (stage2, eq42) = stage_two(&kept, b0, b1, weighted, opts)?;
    let cov_a = a_covariance(&kept, &eq42, &stage1.eq43, weighted, opts)?;
    let se_a = |i: usize| cov_a[(i, i)].max(0.0).sqrt();
    let consts = FitConstants {
        a0: eq42.params[0],
        a1: eq42.params[1],
        b0,
        b1,
    };

    let field = field_residuals(&kept, &consts);
    let radii = radius_fits(&data, &kept, &stage1.radii, &stage2);
    let min = |f: fn(&RadiusFit) -> f64| radii.iter().map(f).fold(f64::INFINITY, f64::min);
    let (eq42_1, eq43) = (&stage1.eq42, &stage1.eq43);
    Ok(FieldFit {
        a0: consts.a0,
        a0_se: se_a(0),
        a0_se_fixed_f: eq42.se(0),
        a1: consts.a1,
        a1_se: se_a(1),
        a1_se_fixed_f: eq42.se(1),
        b0,
        b0_se: eq43.se(0),
        b1,
        b1_se: eq43.se(1),
        r2_eq42: eq42.r2,
        r2_eq43: eq43.r2,
        a0_stage1: eq42_1.params[0],
        a0_stage1_se: eq42_1.se(0),
        a1_stage1: eq42_1.params[1],
        a1_stage1_se: eq42_1.se(1),
        r2_eq42_stage1: eq42_1.r2,
        r2_eq41_min_stage1: min(|r| r.r2_stage1),
        r2_eq41_min_stage2: min(|r| r.r2_stage2),
        r2_field: r_squared(field.ss_res, field.ss_tot),
        chi2_per_dof_field: (weighted && field.n_used > 4)
            .then(|| field.ss_res / (field.n_used - 4) as f64),
        theta_w_deg: theta_w,
        weighted,
        se_scaling: opts.se_scaling,
        n_bins: profile.len(),
        n_bins_used: field.n_used,
        radii,
        rough_wall_cut: cut.report,
        radii_left_out,
    })
}
