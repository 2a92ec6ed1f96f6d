//! Two velocity fields (measured and model, or any two) on the measured bins: weighted RMSE
//! of v_r, χ² per degree of freedom from both standard errors, relative error per bin, and the
//! differences of the fitted constants a0…b1. The ranking of DEM candidates uses this.
//!
//! The model is evaluated on the measured grid, whatever its centres and sizes, by
//! [`crate::regrid`]: as it is where the bins coincide, re-binned where the measured edges
//! are model edges, interpolated (its error added to σ) otherwise. [`Overlap`] says how
//! many measured bins took part and why the others did not.

use serde::{Deserialize, Serialize};

use crate::fit::{fit_two_stage, FieldFit, FitOptions};
use crate::regrid::{self, Method};
use crate::{Bin, Profile};

/// A field comparison needs at least this many measured bins that the model reaches inside
/// the r range: fewer say little about a field (and a fit of eqs 4.1–4.3 needs three radii
/// of three angles, nine bins, anyway).
pub const MIN_COMPARED_BINS: usize = 10;

/// Options of [`compare`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct CompareOptions {
    /// Use only bins with r ≥ this, cm (e.g. the range a simulation preset resolves
    /// faithfully).
    pub r_min_cm: Option<f64>,
    /// Use only bins with r ≤ this, cm.
    pub r_max_cm: Option<f64>,
    /// Options of the two fits whose constants are compared.
    pub fit: FitOptions,
    /// Skip the fits (only the bin-by-bin numbers).
    pub skip_fits: bool,
}

/// Why a comparison failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompareError {
    /// The two fields are on wedges of different half-angles.
    #[error("the fields have different θw ({measured}° and {model}°)")]
    ThetaWMismatch {
        /// θw of the measured field.
        measured: f64,
        /// θw of the model field.
        model: f64,
    },
    /// The r range is empty or inverted.
    #[error("invalid r range {}", range_text(*r_min_cm, *r_max_cm))]
    InvalidRange {
        /// Lower bound.
        r_min_cm: Option<f64>,
        /// Upper bound.
        r_max_cm: Option<f64>,
    },
    /// Too few measured bins are inside the r range and reached by the model.
    #[error("only {used} of the {measured} measured bins can be compared (at least {min} are needed): {outside_range} lie outside r ∈ {range} and {outside_model} outside the model's field")]
    TooFewBins {
        /// Bins that could be compared.
        used: usize,
        /// The minimum, [`MIN_COMPARED_BINS`].
        min: usize,
        /// Bins of the measured field.
        measured: usize,
        /// Measured bins outside the r range.
        outside_range: usize,
        /// Measured bins in range that the model does not reach.
        outside_model: usize,
        /// The r range, as text.
        range: String,
    },
}

/// How many measured bins took part in a comparison, and why the others did not.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Overlap {
    /// Bins of the measured field.
    pub measured: usize,
    /// Bins compared.
    pub used: usize,
    /// Measured bins outside the r range (the preset's resolved range, say).
    pub outside_range: usize,
    /// Measured bins in range that the model's field does not reach.
    pub outside_model: usize,
    /// Compared bins where a model bin has the same centre and extent.
    pub same: usize,
    /// Compared bins made of whole model bins.
    pub rebinned: usize,
    /// Compared bins interpolated from the model's bins.
    pub interpolated: usize,
    /// The fewest bins a comparison accepts.
    pub min_bins: usize,
}

/// `[3.9, 5.6] cm`, with an open end written as −∞ or ∞.
fn range_text(lo: Option<f64>, hi: Option<f64>) -> String {
    let lo = lo.map_or("−∞".to_string(), |v| v.to_string());
    let hi = hi.map_or("∞".to_string(), |v| v.to_string());
    format!("[{lo}, {hi}] cm")
}

/// Which standard errors weighted the comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CompareWeighting {
    /// 1/(se_measured² + se_model²).
    BothSe,
    /// 1/se_measured² (the model has none).
    MeasuredSe,
    /// 1/se_model² (the measurement has none).
    ModelSe,
    /// Equal weights.
    Unweighted,
}

/// One common bin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BinComparison {
    /// Radius, cm.
    pub r_cm: f64,
    /// Angle, degrees.
    pub theta_deg: f64,
    /// Measured v_r, cm/s.
    pub vr_measured_cm_s: f64,
    /// Model v_r, cm/s.
    pub vr_model_cm_s: f64,
    /// Model − measured, cm/s.
    pub diff_cm_s: f64,
    /// (model − measured)/measured; `None` where the measured v_r is 0.
    pub rel_err: Option<f64>,
    /// (model − measured)/√(se_measured² + se_model²), where both are known.
    pub pull: Option<f64>,
    /// How the model's value on this measured bin was obtained.
    pub method: Method,
    /// The interpolation error included in the model's standard error, cm/s.
    pub interp_err_cm_s: f64,
}

/// Difference of one fitted constant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConstantDiff {
    /// Measured field's value.
    pub measured: f64,
    /// Model field's value.
    pub model: f64,
    /// Model − measured.
    pub diff: f64,
    /// (model − measured)/measured; `None` where the measured value is 0.
    pub rel_diff: Option<f64>,
    /// √(se_measured² + se_model²).
    pub se: f64,
}

impl ConstantDiff {
    fn new(measured: f64, measured_se: f64, model: f64, model_se: f64) -> Self {
        ConstantDiff {
            measured,
            model,
            diff: model - measured,
            rel_diff: (measured != 0.0).then(|| (model - measured) / measured),
            se: measured_se.hypot(model_se),
        }
    }
}

/// Differences of a0…b1 between the two fits (on the common bins).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConstantsDiff {
    /// Eq 4.2, cm²/s.
    pub a0: ConstantDiff,
    /// Eq 4.2, cm/s.
    pub a1: ConstantDiff,
    /// Eq 4.3.
    pub b0: ConstantDiff,
    /// Eq 4.3, 1/cm.
    pub b1: ConstantDiff,
}

/// Result of [`compare`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The r range asked for, cm.
    pub r_min_requested_cm: Option<f64>,
    /// The r range asked for, cm.
    pub r_max_requested_cm: Option<f64>,
    /// Smallest radius of the bins used, cm.
    pub r_min_cm: f64,
    /// Largest radius of the bins used, cm.
    pub r_max_cm: f64,
    /// Bins used: in both fields and in the r range.
    pub n_bins: usize,
    /// Radii used.
    pub n_radii: usize,
    /// Bins of the measured field.
    pub n_measured_bins: usize,
    /// Bins of the model field.
    pub n_model_bins: usize,
    /// Which measured bins took part, and how the model was evaluated on them.
    pub overlap: Overlap,
    /// Which standard errors weighted the RMSE.
    pub weighting: CompareWeighting,
    /// Weighted RMSE of v_r, √(Σ w d² / Σ w), cm/s.
    pub vr_rmse_cm_s: f64,
    /// Unweighted RMSE of v_r, cm/s.
    pub vr_rmse_unweighted_cm_s: f64,
    /// Σ d²/(se_measured² + se_model²) over bins where both are known.
    pub chi2: Option<f64>,
    /// Degrees of freedom of `chi2` (the bins in it: no parameter is fitted).
    pub dof: Option<usize>,
    /// `chi2 / dof`.
    pub chi2_per_dof: Option<f64>,
    /// The standard error of `chi2_per_dof` from the model's own noise: a bin's d = δ + ε
    /// with ε ~ N(0, se_model²) has Var(d²) = 4δ²se_model² + 2se_model⁴, δ taken as d.
    /// What weighs a case's field misfit in a surrogate of it (issue 19).
    #[serde(default)]
    pub chi2_per_dof_se: Option<f64>,
    /// Mean |relative error| of v_r.
    pub mean_abs_rel_err: Option<f64>,
    /// Largest |relative error| of v_r.
    pub max_abs_rel_err: Option<f64>,
    /// RMSE of v_θ over common bins where both have one, cm/s.
    pub vtheta_rmse_cm_s: Option<f64>,
    /// Fit of the measured field on the bins used.
    pub measured_fit: Option<FieldFit>,
    /// Fit of the model field on the bins used.
    pub model_fit: Option<FieldFit>,
    /// Model − measured a0…b1.
    pub constants: Option<ConstantsDiff>,
    /// Why the fits or their difference are missing, if they are.
    pub fit_error: Option<String>,
    /// Per-bin values, sorted by r then θ.
    pub bins: Vec<BinComparison>,
}

/// Compares `model` with `measured` on the measured bins within the r range of `opts`, the
/// model evaluated on each ([`crate::regrid::onto`]).
pub fn compare(
    measured: &Profile,
    model: &Profile,
    opts: &CompareOptions,
) -> Result<Comparison, CompareError> {
    if (measured.theta_w_deg - model.theta_w_deg).abs() > 1e-9 {
        return Err(CompareError::ThetaWMismatch {
            measured: measured.theta_w_deg,
            model: model.theta_w_deg,
        });
    }
    let bad_bound = |b: Option<f64>| b.is_some_and(|v| !v.is_finite());
    if bad_bound(opts.r_min_cm)
        || bad_bound(opts.r_max_cm)
        || matches!((opts.r_min_cm, opts.r_max_cm), (Some(lo), Some(hi)) if lo > hi)
    {
        return Err(CompareError::InvalidRange {
            r_min_cm: opts.r_min_cm,
            r_max_cm: opts.r_max_cm,
        });
    }
    let in_range = |b: &Bin| {
        opts.r_min_cm.is_none_or(|lo| b.r_cm >= lo - 1e-9)
            && opts.r_max_cm.is_none_or(|hi| b.r_cm <= hi + 1e-9)
    };
    let evaluated = regrid::onto(model, measured);
    let mut overlap = Overlap {
        measured: measured.len(),
        used: 0,
        outside_range: 0,
        outside_model: 0,
        same: 0,
        rebinned: 0,
        interpolated: 0,
        min_bins: MIN_COMPARED_BINS,
    };
    let mut pairs: Vec<(&Bin, Bin, Method, f64)> = Vec::new();
    for (a, e) in measured.bins().iter().zip(evaluated) {
        if !in_range(a) {
            overlap.outside_range += 1;
            continue;
        }
        let Some(e) = e else {
            overlap.outside_model += 1;
            continue;
        };
        match e.method {
            Method::Same => overlap.same += 1,
            Method::Rebinned => overlap.rebinned += 1,
            Method::Interpolated => overlap.interpolated += 1,
        }
        pairs.push((a, e.bin, e.method, e.interp_err_cm_s));
    }
    overlap.used = pairs.len();
    if pairs.len() < MIN_COMPARED_BINS {
        return Err(CompareError::TooFewBins {
            used: pairs.len(),
            min: MIN_COMPARED_BINS,
            measured: overlap.measured,
            outside_range: overlap.outside_range,
            outside_model: overlap.outside_model,
            range: range_text(opts.r_min_cm, opts.r_max_cm),
        });
    }
    pairs.sort_by(|(a, ..), (b, ..)| {
        a.r_cm
            .total_cmp(&b.r_cm)
            .then(a.theta_deg.total_cmp(&b.theta_deg))
    });

    let all = |f: fn(&Bin) -> bool, side: usize| {
        pairs.iter().all(|p| f(if side == 0 { p.0 } else { &p.1 }))
    };
    let has_se = |b: &Bin| b.vr_se_cm_s.is_some();
    let weighting = match (all(has_se, 0), all(has_se, 1)) {
        (true, true) => CompareWeighting::BothSe,
        (true, false) => CompareWeighting::MeasuredSe,
        (false, true) => CompareWeighting::ModelSe,
        (false, false) => CompareWeighting::Unweighted,
    };
    let var = |a: &Bin, b: &Bin| -> f64 {
        let sq = |s: Option<f64>| s.map_or(0.0, |s| s * s);
        match weighting {
            CompareWeighting::BothSe => sq(a.vr_se_cm_s) + sq(b.vr_se_cm_s),
            CompareWeighting::MeasuredSe => sq(a.vr_se_cm_s),
            CompareWeighting::ModelSe => sq(b.vr_se_cm_s),
            CompareWeighting::Unweighted => 1.0,
        }
    };

    let bins: Vec<BinComparison> = pairs
        .iter()
        .map(|(a, b, method, interp)| {
            let d = b.vr_cm_s - a.vr_cm_s;
            let pull = match (a.vr_se_cm_s, b.vr_se_cm_s) {
                (Some(sa), Some(sb)) => Some(d / sa.hypot(sb)),
                _ => None,
            };
            BinComparison {
                r_cm: a.r_cm,
                theta_deg: a.theta_deg,
                vr_measured_cm_s: a.vr_cm_s,
                vr_model_cm_s: b.vr_cm_s,
                diff_cm_s: d,
                rel_err: (a.vr_cm_s != 0.0).then(|| d / a.vr_cm_s),
                pull,
                method: *method,
                interp_err_cm_s: *interp,
            }
        })
        .collect();
    let n = bins.len();
    let (mut swd2, mut sw) = (0.0, 0.0);
    for (a, b, ..) in &pairs {
        let w = 1.0 / var(a, b);
        swd2 += w * (b.vr_cm_s - a.vr_cm_s).powi(2);
        sw += w;
    }
    let rmse_unweighted = (bins.iter().map(|b| b.diff_cm_s.powi(2)).sum::<f64>() / n as f64).sqrt();
    let pulls: Vec<f64> = bins.iter().filter_map(|b| b.pull).collect();
    let chi2 = (!pulls.is_empty()).then(|| pulls.iter().map(|p| p * p).sum::<f64>());
    let dof = chi2.map(|_| pulls.len());
    let chi2_var: f64 = pairs
        .iter()
        .filter_map(|(a, b, ..)| {
            let (sa, sb) = (a.vr_se_cm_s?, b.vr_se_cm_s?);
            let (d, s2, m2) = (b.vr_cm_s - a.vr_cm_s, sa * sa + sb * sb, sb * sb);
            Some((4.0 * d * d * m2 + 2.0 * m2 * m2) / (s2 * s2))
        })
        .sum();
    let rels: Vec<f64> = bins
        .iter()
        .filter_map(|b| b.rel_err.map(f64::abs))
        .collect();
    let vtheta: Vec<f64> = pairs
        .iter()
        .filter_map(|(a, b, ..)| Some(b.vtheta_cm_s? - a.vtheta_cm_s?))
        .collect();
    let mut radii: Vec<i64> = bins
        .iter()
        .map(|b| crate::field::radius_key(b.r_cm))
        .collect();
    radii.dedup();

    let mut out = Comparison {
        r_min_requested_cm: opts.r_min_cm,
        r_max_requested_cm: opts.r_max_cm,
        r_min_cm: bins.iter().map(|b| b.r_cm).fold(f64::INFINITY, f64::min),
        r_max_cm: bins
            .iter()
            .map(|b| b.r_cm)
            .fold(f64::NEG_INFINITY, f64::max),
        n_bins: n,
        n_radii: radii.len(),
        n_measured_bins: measured.len(),
        n_model_bins: model.len(),
        overlap,
        weighting,
        vr_rmse_cm_s: (swd2 / sw).sqrt(),
        vr_rmse_unweighted_cm_s: rmse_unweighted,
        chi2,
        dof,
        chi2_per_dof: chi2.zip(dof).map(|(c, d)| c / d as f64),
        chi2_per_dof_se: dof.map(|d| chi2_var.sqrt() / d as f64),
        mean_abs_rel_err: (!rels.is_empty()).then(|| rels.iter().sum::<f64>() / rels.len() as f64),
        max_abs_rel_err: rels.iter().copied().reduce(f64::max),
        vtheta_rmse_cm_s: (!vtheta.is_empty())
            .then(|| (vtheta.iter().map(|d| d * d).sum::<f64>() / vtheta.len() as f64).sqrt()),
        measured_fit: None,
        model_fit: None,
        constants: None,
        fit_error: None,
        bins,
    };
    if !opts.skip_fits {
        fit_both(&pairs, measured.theta_w_deg, &opts.fit, &mut out);
    }
    Ok(out)
}

/// Fits both fields on the compared bins, so the constants are compared on equal footing.
fn fit_both(
    pairs: &[(&Bin, Bin, Method, f64)],
    theta_w: f64,
    opts: &FitOptions,
    out: &mut Comparison,
) {
    let side = |i: usize| -> Result<FieldFit, String> {
        let bins = pairs
            .iter()
            .map(|p| if i == 0 { *p.0 } else { p.1 })
            .collect();
        let profile = Profile::new(bins, theta_w).map_err(|e| e.to_string())?;
        fit_two_stage(&profile, opts).map_err(|e| e.to_string())
    };
    let (a, b) = (side(0), side(1));
    match (&a, &b) {
        (Ok(fa), Ok(fb)) => {
            out.constants = Some(ConstantsDiff {
                a0: ConstantDiff::new(fa.a0, fa.a0_se, fb.a0, fb.a0_se),
                a1: ConstantDiff::new(fa.a1, fa.a1_se, fb.a1, fb.a1_se),
                b0: ConstantDiff::new(fa.b0, fa.b0_se, fb.b0, fb.b0_se),
                b1: ConstantDiff::new(fa.b1, fa.b1_se, fb.b1, fb.b1_se),
            });
        }
        _ => {
            let msgs: Vec<String> = [("measured", &a), ("model", &b)]
                .iter()
                .filter_map(|(name, r)| r.as_ref().err().map(|e| format!("{name} fit: {e}")))
                .collect();
            out.fit_error = Some(msgs.join("; "));
        }
    }
    out.measured_fit = a.ok();
    out.model_fit = b.ok();
}
