//! One case's objectives against a job's measured data: ṁ against its tolerance, and the
//! velocity field compared on the measured bins over the range the preset resolves.

use hopper::{CaseSpec, Preset, RunResult};
use profile::compare::{compare, CompareOptions};
use profile::{FieldFit, Profile};
use serde::{Deserialize, Serialize};

use crate::RankingOptions;

/// A case's objectives against one job's measured data, each kept on its own so that other
/// rankings need no rerun.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Objectives {
    pub mass_flow_g_s: f64,
    pub measured_mass_flow_g_s: f64,
    /// (ṁ − ṁ_measured) / ṁ_measured.
    pub mass_flow_rel_err: f64,
    pub within_tolerance: bool,
    /// The r range (cm) whose bins took part: the preset's resolved range, cut by the job's.
    pub r_range_cm: (f64, f64),
    /// Measured bins compared.
    pub n_bins: Option<usize>,
    /// Measured bins outside the compared r range.
    #[serde(default)]
    pub n_bins_outside_range: Option<usize>,
    /// Measured bins in range that the model's field does not reach.
    #[serde(default)]
    pub n_bins_outside_model: Option<usize>,
    /// Compared bins whose model value was interpolated (the rest coincide with or are
    /// merged from the model's bins).
    #[serde(default)]
    pub n_bins_interpolated: Option<usize>,
    pub vr_rmse_cm_s: Option<f64>,
    /// RMSE over the mean measured v_r of the compared bins.
    pub vr_rel_rmse: Option<f64>,
    pub chi2_per_dof: Option<f64>,
    /// The standard error of `chi2_per_dof` from the model's own noise
    /// (`profile::compare::Comparison::chi2_per_dof_se`); absent in objectives stored before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chi2_per_dof_se: Option<f64>,
    /// |Δṁ/ṁ| / tolerance + relative RMSE / field tolerance.
    pub score: Option<f64>,
    /// Why the field was not compared (no common bins, …).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field_error: Option<String>,
    /// The run's ṁ(t) passed the steadiness tests (no trend, halves agree).
    #[serde(default)]
    pub steady: Option<bool>,
    /// The heap reached the top or ṁ oscillated: re-entering beads disturbed the flow.
    #[serde(default)]
    pub reentry_blocked: Option<bool>,
}

/// Reads a job's measured field, polar or Cartesian: a Cartesian PIV field is placed about
/// the apex of the job's hopper (its θw and orifice width D0).
pub fn measured_profile(csv: &str, spec: &CaseSpec) -> Result<Profile, profile::ProfileError> {
    Profile::read_csv(
        csv,
        profile::Wedge {
            theta_w_deg: spec.theta_w_deg,
            orifice_cm: Some(spec.d0_cm),
        },
    )
}

/// Reads a DEM run's profile CSV as a [`Profile`], keeping only the columns of the measured
/// format (r, θ, v_r, v_θ and their standard errors) and the sample counts (as `count`, which
/// weight the model's bins when they are merged at a measured grid's edges): the other extra
/// columns (solid fraction, fluctuations) take no part in the fit or the comparison.
pub fn model_profile(csv: &str, theta_w_deg: f64) -> Result<Profile, profile::ProfileError> {
    const KEEP: [&str; 7] = [
        "r_cm",
        "theta_deg",
        "vr_cm_s",
        "vr_se_cm_s",
        "vtheta_cm_s",
        "vtheta_se_cm_s",
        "samples",
    ];
    let mut lines = csv.lines();
    let header: Vec<&str> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|i| KEEP.contains(&header[*i]))
        .collect();
    let mut out = String::with_capacity(csv.len());
    let pick = |fields: &[&str]| {
        keep.iter()
            .map(|i| fields.get(*i).copied().unwrap_or(""))
            .collect::<Vec<_>>()
            .join(",")
    };
    out.push_str(&pick(&header).replace("samples", "count"));
    out.push('\n');
    for l in lines.filter(|l| !l.trim().is_empty()) {
        let f: Vec<&str> = l.split(',').collect();
        out.push_str(&pick(&f));
        out.push('\n');
    }
    Profile::from_csv_str(&out, theta_w_deg)
}

/// A DEM run's profile evaluated on the measured bins ([`profile::regrid`]): as it is where the
/// grids coincide, re-binned or interpolated where they do not, so that one run serves every
/// measured grid. The profile holds the measured bins the model reaches.
pub fn model_profile_on(csv: &str, measured: &Profile) -> Result<Profile, String> {
    let model =
        model_profile(csv, measured.theta_w_deg).map_err(|e| format!("model profile: {e}"))?;
    match profile::regrid::model_on(&model, measured) {
        (Some(p), _) => Ok(p),
        (None, _) => Err("the model's field reaches none of the measured bins".into()),
    }
}

/// The fit of a stored DEM run's profile CSV, as the worker stored it ([`fit_model_profile`]
/// of [`model_profile`]). The figures refit with this, so the constants they draw are the
/// stored ones. The error says which step failed.
pub fn fit_model(csv: &str, theta_w_deg: f64, preset: Preset) -> Result<FieldFit, String> {
    let p = model_profile(csv, theta_w_deg).map_err(|e| format!("profile: {e}"))?;
    fit_model_profile(&p, preset)
}

/// The fit the worker stores for a run, from its profile in memory
/// ([`RunResult::model_profile`], which holds the values its CSV reads back as): bit for bit
/// [`fit_model`] of the run's profile CSV, error text included.
pub fn fit_run(run: &RunResult) -> Result<FieldFit, String> {
    let p = run.model_profile().map_err(|e| format!("profile: {e}"))?;
    fit_model_profile(&p, run.spec.preset)
}

/// The fit of a DEM run's profile: the two-stage fit of eqs 4.1–4.3 over the r range the
/// preset resolves faithfully (beyond it the free surface and the landing recycled beads bend
/// v_r0 and F), as the ranking compares only there.
pub fn fit_model_profile(model: &Profile, preset: Preset) -> Result<FieldFit, String> {
    let (r_lo, r_hi) = preset.resolved_r_cm();
    let p = model
        .restrict_r(Some(r_lo), Some(r_hi))
        .ok_or_else(|| format!("profile: no bins in r ∈ [{r_lo}, {r_hi}] cm"))?;
    profile::fit::fit_two_stage(&p, &profile::FitOptions::default())
        .map_err(|e| format!("fit: {e}"))
}

/// The r range that takes part in a comparison.
pub fn r_range(preset: Preset, opts: &RankingOptions) -> (f64, f64) {
    let (lo, hi) = preset.resolved_r_cm();
    (
        opts.r_min_cm.map_or(lo, |v| v.max(lo)),
        opts.r_max_cm.map_or(hi, |v| v.min(hi)),
    )
}

/// Compares one case's result with the measured data.
pub fn evaluate(
    measured: &Profile,
    measured_mass_flow_g_s: f64,
    model_profile_csv: &str,
    mass_flow_g_s: f64,
    preset: Preset,
    opts: &RankingOptions,
) -> Objectives {
    let rel = (mass_flow_g_s - measured_mass_flow_g_s) / measured_mass_flow_g_s;
    let range = r_range(preset, opts);
    let mut o = Objectives {
        mass_flow_g_s,
        measured_mass_flow_g_s,
        mass_flow_rel_err: rel,
        within_tolerance: rel.abs() <= opts.mass_flow_tolerance,
        r_range_cm: range,
        ..Default::default()
    };
    let model = match model_profile(model_profile_csv, measured.theta_w_deg) {
        Ok(p) => p,
        Err(e) => {
            o.field_error = Some(format!("model profile: {e}"));
            return o;
        }
    };
    let copts = CompareOptions {
        r_min_cm: Some(range.0),
        r_max_cm: Some(range.1),
        skip_fits: true,
        ..Default::default()
    };
    match compare(measured, &model, &copts) {
        Ok(c) => {
            let mean_vr: f64 = c.bins.iter().map(|b| b.vr_measured_cm_s.abs()).sum::<f64>()
                / c.bins.len().max(1) as f64;
            let rel_rmse = (mean_vr > 0.0).then(|| c.vr_rmse_cm_s / mean_vr);
            o.n_bins = Some(c.n_bins);
            o.n_bins_outside_range = Some(c.overlap.outside_range);
            o.n_bins_outside_model = Some(c.overlap.outside_model);
            o.n_bins_interpolated = Some(c.overlap.interpolated);
            o.vr_rmse_cm_s = Some(c.vr_rmse_cm_s);
            o.vr_rel_rmse = rel_rmse;
            o.chi2_per_dof = c.chi2_per_dof;
            o.chi2_per_dof_se = c.chi2_per_dof_se;
            o.score =
                rel_rmse.map(|f| rel.abs() / opts.mass_flow_tolerance + f / opts.field_tolerance);
        }
        Err(e) => {
            if let profile::compare::CompareError::TooFewBins {
                used,
                outside_range,
                outside_model,
                ..
            } = &e
            {
                o.n_bins = Some(*used);
                o.n_bins_outside_range = Some(*outside_range);
                o.n_bins_outside_model = Some(*outside_model);
            }
            o.field_error = Some(e.to_string());
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use hopper::measure::{model_profile as in_memory, profile_csv, ProfileBin};
    use hopper::Preset;

    use super::{fit_model, fit_model_profile, model_profile};

    const THETA_W: f64 = 20.0;

    fn bin(r_cm: f64, theta_deg: f64, vr_cm_s: f64, se: f64) -> ProfileBin {
        ProfileBin {
            r_cm,
            theta_deg,
            vr_cm_s,
            vr_se_cm_s: se,
            vtheta_cm_s: 0.1 * theta_deg / r_cm,
            vtheta_se_cm_s: se * 0.7,
            vtheta_signed_cm_s: -0.1 * theta_deg / r_cm,
            ur_cm_s: 5.0,
            utheta_cm_s: 6.0,
            phi: 0.5,
            samples: 200 + (theta_deg as u64),
        }
    }

    /// A smoke-like wall layer (r and θ rounded to 1e-6 as the sampler rounds them) whose
    /// speeds and errors have digits past the fourth decimal, some on exact half-way cases.
    fn field() -> Vec<ProfileBin> {
        let round6 = |v: f64| (v * 1e6).round() / 1e6;
        let mut out = Vec::new();
        for ir in 0..18 {
            let r = round6((0.02 + (ir as f64 + 0.5) * 0.001) * 100.0);
            for it in 0..10 {
                let theta = round6(((it as f64 + 0.5) * 2f64.to_radians()).to_degrees());
                let x2 = (theta / THETA_W).powi(2);
                let vr = (60.0 / r + 20.0) * (1.0 - (0.3 + 0.05 * r) * x2)
                    + 1e-5 * ((ir * 7 + it * 3) % 11) as f64;
                let se = 0.3 + 0.013_57 * it as f64;
                out.push(bin(r, theta, vr, se));
            }
        }
        // Half-way at the fifth decimal, exactly in binary: `{:.4}` rounds the exact value
        // (to even), `(v * 1e4).round()` away from zero.
        out[3].vr_cm_s = 47.03125;
        out[4].vr_cm_s = 47.09375;
        out[5].vr_se_cm_s = 0.40625;
        // Seen in fewer than three batches: no standard errors.
        out[7].vr_se_cm_s = f64::NAN;
        out[7].vtheta_se_cm_s = f64::NAN;
        out
    }

    #[test]
    fn ties_are_rounded_as_the_writer_rounds_them() {
        let p = in_memory(&field(), THETA_W).expect("in-memory profile");
        assert_eq!(p.bins()[3].vr_cm_s.to_bits(), 47.0312f64.to_bits());
        assert_eq!(p.bins()[4].vr_cm_s.to_bits(), 47.0938f64.to_bits());
        assert_eq!(p.bins()[5].vr_se_cm_s, Some(0.4062));
        assert_eq!(p.bins()[7].vr_se_cm_s, None);
    }

    /// The in-memory profile holds the bits the CSV reads back as (Debug prints every f64 in
    /// its shortest round-trip form), and its fit is the CSV's fit bit for bit.
    #[test]
    fn the_profile_in_memory_fits_as_its_csv_does() {
        let bins = field();
        let csv = profile_csv(&bins);
        let mem = in_memory(&bins, THETA_W).expect("in-memory profile");
        let read = model_profile(&csv, THETA_W).expect("CSV profile");
        assert_eq!(format!("{mem:?}"), format!("{read:?}"));
        let a = fit_model_profile(&mem, Preset::Smoke).expect("in-memory fit");
        let b = fit_model(&csv, THETA_W, Preset::Smoke).expect("CSV fit");
        for (x, y) in [(a.a0, b.a0), (a.a1, b.a1), (a.b0, b.b0), (a.b1, b.b1)] {
            assert_eq!(x.to_bits(), y.to_bits());
        }
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }

    /// A bin the CSV cannot hold (a standard error that rounds to 0, a non-finite speed)
    /// fails in memory with the reader's error, line included.
    #[test]
    fn bins_the_csv_refuses_are_refused_the_same_way() {
        let err = |bins: &[ProfileBin]| {
            let mem = in_memory(bins, THETA_W).expect_err("in memory");
            let read = model_profile(&profile_csv(bins), THETA_W).expect_err("CSV");
            assert_eq!(mem.to_string(), read.to_string());
            mem.to_string()
        };
        let mut bins = field();
        bins[12].vr_se_cm_s = 4e-5;
        assert!(err(&bins).contains("line 14"), "{}", err(&bins));
        let mut bins = field();
        bins[20].vr_cm_s = f64::NAN;
        err(&bins);
        bins[20].vr_cm_s = f64::INFINITY;
        err(&bins);
        err(&[]);
    }
}
