//! The binned velocity field: [`Bin`], [`Profile`] and the checks every profile passes, whether
//! read from CSV or built by the DEM.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::error::ProfileError;

/// One (r, θ) bin of a velocity field, in the paper's units.
///
/// Speeds are absolute values, as the paper reports them: `vr_cm_s` is the speed towards the
/// apex, `vtheta_cm_s` the tangential speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bin {
    /// Bin centre: distance from the wedge's virtual apex, cm (> 0).
    pub r_cm: f64,
    /// Bin centre: angle from the centreline, degrees, in [0, θw].
    pub theta_deg: f64,
    /// Mean radial speed towards the apex, cm/s.
    pub vr_cm_s: f64,
    /// Standard error of `vr_cm_s`, cm/s (> 0); weights the fits when given.
    pub vr_se_cm_s: Option<f64>,
    /// Mean tangential speed, cm/s.
    pub vtheta_cm_s: Option<f64>,
    /// Standard error of `vtheta_cm_s`, cm/s (> 0).
    pub vtheta_se_cm_s: Option<f64>,
    /// Solid (area) fraction in the bin, in [0, 1], where a DEM profile carries it.
    pub phi: Option<f64>,
    /// Number of samples averaged into the bin, where a DEM profile carries it.
    pub count: Option<u64>,
    /// Radial width of the bin, cm, where the source states it; otherwise the comparison
    /// infers it from the spacing of the radii ([`crate::regrid::extents`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dr_cm: Option<f64>,
    /// Angular width of the bin, degrees, where the source states it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dtheta_deg: Option<f64>,
}

impl Bin {
    /// A bin with only the required values.
    pub fn new(r_cm: f64, theta_deg: f64, vr_cm_s: f64) -> Self {
        Bin {
            r_cm,
            theta_deg,
            vr_cm_s,
            vr_se_cm_s: None,
            vtheta_cm_s: None,
            vtheta_se_cm_s: None,
            phi: None,
            count: None,
            dr_cm: None,
            dtheta_deg: None,
        }
    }

    /// The same bin with stated widths (cm, degrees).
    pub fn with_widths(mut self, dr_cm: f64, dtheta_deg: f64) -> Self {
        self.dr_cm = Some(dr_cm);
        self.dtheta_deg = Some(dtheta_deg);
        self
    }

    /// The same bin with a standard error on `vr_cm_s`.
    pub fn with_vr_se(mut self, se_cm_s: f64) -> Self {
        self.vr_se_cm_s = Some(se_cm_s);
        self
    }

    /// The same bin with a tangential speed and (optionally) its standard error.
    pub fn with_vtheta(mut self, vtheta_cm_s: f64, se_cm_s: Option<f64>) -> Self {
        self.vtheta_cm_s = Some(vtheta_cm_s);
        self.vtheta_se_cm_s = se_cm_s;
        self
    }

    /// The scaled angle squared, (θ/θw)², the abscissa of eq 4.1.
    pub fn x2(&self, theta_w_deg: f64) -> f64 {
        let s = self.theta_deg / theta_w_deg;
        s * s
    }
}

/// Bins at one radius, as [`Profile::radii`] groups them.
#[derive(Debug, Clone)]
pub struct RadiusBins<'a> {
    /// The radius, cm.
    pub r_cm: f64,
    /// Its bins, sorted by θ.
    pub bins: Vec<&'a Bin>,
}

/// A binned (r, θ) velocity field on a wedge of half-angle θw.
///
/// Invariants (checked by [`Profile::new`] and the CSV reader): at least one bin; every value
/// finite; r > 0; θ in [0, θw]; standard errors and widths > 0; no two bins share (r, θ).
///
/// A radius may have any number of angles: the free surface, a PIV mask or the orifice cut
/// real fields, and such a radius still takes part bin by bin in a comparison; only the
/// stage-1 fit of eq 4.1, which has two parameters per radius, leaves radii with fewer than
/// three angles out (and says so in [`crate::FieldFit::radii_left_out`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawProfile")]
pub struct Profile {
    /// The hopper half-angle θw, degrees.
    pub theta_w_deg: f64,
    bins: Vec<Bin>,
    /// What the reader did to the data on the way in (a Cartesian field converted about the
    /// apex, masked cells left out, …), for the fit and compare output to repeat.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    notes: Vec<String>,
}

/// What a serialized profile holds, checked by [`Profile::new`] on deserialization so the
/// invariants hold whatever the source.
#[derive(Deserialize)]
struct RawProfile {
    theta_w_deg: f64,
    bins: Vec<Bin>,
    #[serde(default)]
    notes: Vec<String>,
}

impl TryFrom<RawProfile> for Profile {
    type Error = ProfileError;
    fn try_from(raw: RawProfile) -> Result<Self, Self::Error> {
        Ok(Profile::new(raw.bins, raw.theta_w_deg)?.with_notes(raw.notes))
    }
}

/// Two bins are the same bin when their centres agree to 1e-6 cm and 1e-6°, far below any
/// bin width, so values written and read back as decimals still match.
pub(crate) fn bin_key(r_cm: f64, theta_deg: f64) -> (i64, i64) {
    (
        (r_cm * 1e6).round() as i64,
        (theta_deg * 1e6).round() as i64,
    )
}

pub(crate) fn radius_key(r_cm: f64) -> i64 {
    (r_cm * 1e6).round() as i64
}

/// Column names of the reference format.
pub(crate) mod col {
    pub const R: &str = "r_cm";
    pub const THETA: &str = "theta_deg";
    pub const VR: &str = "vr_cm_s";
    pub const VR_SE: &str = "vr_se_cm_s";
    pub const VTHETA: &str = "vtheta_cm_s";
    pub const VTHETA_SE: &str = "vtheta_se_cm_s";
    pub const PHI: &str = "phi";
    pub const COUNT: &str = "count";
    pub const DR: &str = "dr_cm";
    pub const DTHETA: &str = "dtheta_deg";
}

impl Profile {
    /// Builds a profile from bins, checking the invariants. Errors name the line bin `i` would
    /// have in [`Profile::to_csv_string`] (`i + 2`).
    pub fn new(bins: Vec<Bin>, theta_w_deg: f64) -> Result<Self, ProfileError> {
        let lines: Vec<usize> = (0..bins.len()).map(|i| i + 2).collect();
        check_theta_w(theta_w_deg)?;
        for (bin, &line) in bins.iter().zip(&lines) {
            check_bin(bin, line, theta_w_deg)?;
        }
        Self::from_checked_bins(bins, &lines, theta_w_deg, 1)
    }

    /// Structure checks (duplicates, angles per radius) on bins whose values are already
    /// checked; `lines[i]` is the line of `bins[i]`.
    pub(crate) fn from_checked_bins(
        bins: Vec<Bin>,
        lines: &[usize],
        theta_w_deg: f64,
        header_line: usize,
    ) -> Result<Self, ProfileError> {
        if bins.is_empty() {
            return Err(ProfileError::NoBins { line: header_line });
        }
        let mut seen: HashMap<(i64, i64), usize> = HashMap::new();
        for (bin, &line) in bins.iter().zip(lines) {
            let key = bin_key(bin.r_cm, bin.theta_deg);
            if let Some(&first_line) = seen.get(&key) {
                return Err(ProfileError::DuplicateBin {
                    line,
                    r_cm: bin.r_cm,
                    theta_deg: bin.theta_deg,
                    first_line,
                });
            }
            seen.insert(key, line);
        }
        Ok(Profile {
            theta_w_deg,
            bins,
            notes: Vec::new(),
        })
    }

    /// The same profile with notes appended (what a reader did to the data).
    pub fn with_notes(mut self, notes: impl IntoIterator<Item = String>) -> Self {
        self.notes.extend(notes);
        self
    }

    /// What the reader did to the data on the way in; empty for a plain polar field.
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// The bins, in the order given.
    pub fn bins(&self) -> &[Bin] {
        &self.bins
    }

    /// Consumes the profile, returning its bins.
    pub fn into_bins(self) -> Vec<Bin> {
        self.bins
    }

    /// Number of bins.
    pub fn len(&self) -> usize {
        self.bins.len()
    }

    /// Always false: a profile has at least one bin.
    pub fn is_empty(&self) -> bool {
        self.bins.is_empty()
    }

    /// True when every bin has a standard error on v_r, so fits can weight by 1/se².
    pub fn has_vr_se(&self) -> bool {
        self.bins.iter().all(|b| b.vr_se_cm_s.is_some())
    }

    /// True when every bin has a measured v_θ.
    pub fn has_vtheta(&self) -> bool {
        self.bins.iter().all(|b| b.vtheta_cm_s.is_some())
    }

    /// The bins grouped by radius, radii ascending, each group sorted by θ.
    pub fn radii(&self) -> Vec<RadiusBins<'_>> {
        let mut groups: HashMap<i64, RadiusBins<'_>> = HashMap::new();
        for bin in &self.bins {
            groups
                .entry(radius_key(bin.r_cm))
                .or_insert_with(|| RadiusBins {
                    r_cm: bin.r_cm,
                    bins: Vec::new(),
                })
                .bins
                .push(bin);
        }
        let mut out: Vec<RadiusBins<'_>> = groups.into_values().collect();
        out.sort_by(|a, b| a.r_cm.total_cmp(&b.r_cm));
        for g in &mut out {
            g.bins.sort_by(|a, b| a.theta_deg.total_cmp(&b.theta_deg));
        }
        out
    }

    /// The smallest and largest bin radius, cm.
    pub fn r_range_cm(&self) -> (f64, f64) {
        self.bins
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), b| {
                (lo.min(b.r_cm), hi.max(b.r_cm))
            })
    }

    /// The bins with r in [r_min_cm, r_max_cm] (either bound optional), as a profile; `None`
    /// when no bin is left. Whole radii are kept or dropped, so the invariants still hold.
    pub fn restrict_r(&self, r_min_cm: Option<f64>, r_max_cm: Option<f64>) -> Option<Profile> {
        let bins: Vec<Bin> = self
            .bins
            .iter()
            .filter(|b| r_min_cm.is_none_or(|lo| b.r_cm >= lo - 1e-9))
            .filter(|b| r_max_cm.is_none_or(|hi| b.r_cm <= hi + 1e-9))
            .copied()
            .collect();
        if bins.is_empty() {
            None
        } else {
            Some(Profile {
                theta_w_deg: self.theta_w_deg,
                bins,
                notes: self.notes.clone(),
            })
        }
    }
}

pub(crate) fn check_theta_w(theta_w_deg: f64) -> Result<(), ProfileError> {
    if theta_w_deg.is_finite() && theta_w_deg > 0.0 && theta_w_deg < 90.0 {
        Ok(())
    } else {
        Err(ProfileError::InvalidThetaW(theta_w_deg))
    }
}

pub(crate) fn finite(line: usize, column: &str, value: f64) -> Result<f64, ProfileError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ProfileError::NotFinite {
            line,
            column: column.to_string(),
            value,
        })
    }
}

pub(crate) fn standard_error(line: usize, column: &str, value: f64) -> Result<(), ProfileError> {
    finite(line, column, value)?;
    if value < 0.0 {
        Err(ProfileError::NegativeStandardError {
            line,
            column: column.to_string(),
            value,
        })
    } else if value == 0.0 {
        Err(ProfileError::ZeroStandardError {
            line,
            column: column.to_string(),
        })
    } else {
        Ok(())
    }
}

/// The per-bin checks: finiteness and physical ranges, in column order so the first bad cell
/// of a row is the one reported.
pub(crate) fn check_bin(bin: &Bin, line: usize, theta_w_deg: f64) -> Result<(), ProfileError> {
    let r = finite(line, col::R, bin.r_cm)?;
    if r <= 0.0 {
        return Err(ProfileError::NonPositiveRadius {
            line,
            column: col::R.to_string(),
            value: r,
        });
    }
    let theta = finite(line, col::THETA, bin.theta_deg)?;
    // A sliver of tolerance so that θw written as a decimal still counts as inside.
    if !(0.0..=theta_w_deg * (1.0 + 1e-12)).contains(&theta) {
        return Err(ProfileError::ThetaOutOfRange {
            line,
            column: col::THETA.to_string(),
            value: theta,
            theta_w_deg,
        });
    }
    finite(line, col::VR, bin.vr_cm_s)?;
    if let Some(se) = bin.vr_se_cm_s {
        standard_error(line, col::VR_SE, se)?;
    }
    if let Some(v) = bin.vtheta_cm_s {
        finite(line, col::VTHETA, v)?;
    }
    if let Some(se) = bin.vtheta_se_cm_s {
        standard_error(line, col::VTHETA_SE, se)?;
    }
    for (column, width) in [(col::DR, bin.dr_cm), (col::DTHETA, bin.dtheta_deg)] {
        if let Some(w) = width {
            finite(line, column, w)?;
            if w <= 0.0 {
                return Err(ProfileError::OutOfRange {
                    line,
                    column: column.to_string(),
                    problem: format!("bin width {w} is not positive"),
                });
            }
        }
    }
    if let Some(phi) = bin.phi {
        finite(line, col::PHI, phi)?;
        if !(0.0..=1.0).contains(&phi) {
            return Err(ProfileError::OutOfRange {
                line,
                column: col::PHI.to_string(),
                problem: format!("solid fraction {phi} is outside [0, 1]"),
            });
        }
    }
    Ok(())
}
