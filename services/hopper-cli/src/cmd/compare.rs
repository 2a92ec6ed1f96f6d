//! `hopper compare`: two profile CSVs on the measured bins (the model re-binned or interpolated
//! onto them) (RMSE, χ², per-bin error, the
//! differences of a0…b1), as a table or one JSON object.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use profile::compare::{compare, CompareOptions, Comparison};
use profile::fit::RoughWall;

use super::fit::{emit, fit_options, parse_rough_wall, read_profile};

/// Arguments of `hopper compare`.
#[derive(clap::Args)]
pub struct CompareArgs {
    /// The measured (reference) profile CSV; relative errors are relative to it.
    pub measured: PathBuf,
    /// The model profile CSV (e.g. from a DEM run).
    pub model: PathBuf,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Include every common bin (table rows, or a `bins` array in the JSON).
    #[arg(long)]
    pub bins: bool,
    /// Hopper half-angle θw, degrees, for both files.
    #[arg(long, default_value_t = profile::DEFAULT_THETA_W_DEG)]
    pub theta_w_deg: f64,
    /// Orifice width D0, cm: places the virtual apex for a Cartesian (x_cm, y_cm, vx_cm_s,
    /// vy_cm_s) field.
    #[arg(long)]
    pub orifice_cm: Option<f64>,
    /// Use only bins with r ≥ this, cm.
    #[arg(long)]
    pub r_min_cm: Option<f64>,
    /// Use only bins with r ≤ this, cm.
    #[arg(long)]
    pub r_max_cm: Option<f64>,
    /// Rough-wall plateau handling of both fits: `auto`, `off` or a (θ/θw)² threshold.
    #[arg(long, default_value = "auto", value_parser = parse_rough_wall)]
    pub rough_wall: RoughWall,
    /// Ignore the standard errors in the fits.
    #[arg(long)]
    pub unweighted: bool,
}

/// Runs `hopper compare`.
pub fn run(args: CompareArgs) -> anyhow::Result<ExitCode> {
    let measured = read_profile(&args.measured, args.theta_w_deg, args.orifice_cm)?;
    let model = read_profile(&args.model, args.theta_w_deg, args.orifice_cm)?;
    let opts = CompareOptions {
        r_min_cm: args.r_min_cm,
        r_max_cm: args.r_max_cm,
        fit: fit_options(args.rough_wall, args.unweighted),
        skip_fits: false,
    };
    let c = compare(&measured, &model, &opts).with_context(|| {
        format!(
            "comparing {} with {}",
            args.model.display(),
            args.measured.display()
        )
    })?;
    if args.json {
        let mut v = serde_json::to_value(&c)?;
        v["measured_file"] = serde_json::json!(args.measured.display().to_string());
        v["model_file"] = serde_json::json!(args.model.display().to_string());
        if !args.bins {
            if let Some(obj) = v.as_object_mut() {
                obj.remove("bins");
            }
        }
        emit(&format!("{}\n", serde_json::to_string_pretty(&v)?))?;
    } else {
        emit(&table(&args, &c))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".to_string(), |x| format!("{x:.digits$}"))
}

fn table(args: &CompareArgs, c: &Comparison) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "measured: {} ({} bins)",
        args.measured.display(),
        c.n_measured_bins
    );
    let _ = writeln!(
        s,
        "model:    {} ({} bins)",
        args.model.display(),
        c.n_model_bins
    );
    let _ = writeln!(
        s,
        "compared bins: {} at {} radii, r = {}–{} cm{}",
        c.n_bins,
        c.n_radii,
        c.r_min_cm,
        c.r_max_cm,
        match (c.r_min_requested_cm, c.r_max_requested_cm) {
            (None, None) => String::new(),
            (lo, hi) => format!(" (asked for [{}, {}] cm)", opt(lo, 2), opt(hi, 2)),
        }
    );
    let o = &c.overlap;
    let _ = writeln!(
        s,
        "measured bins: {} used ({} same as the model's, {} re-binned from it, {} interpolated), {} outside the r range, {} outside the model's field (at least {} needed)",
        o.used, o.same, o.rebinned, o.interpolated, o.outside_range, o.outside_model, o.min_bins
    );
    let _ = writeln!(
        s,
        "v_r RMSE: {:.4} cm/s weighted ({:?}), {:.4} cm/s unweighted",
        c.vr_rmse_cm_s, c.weighting, c.vr_rmse_unweighted_cm_s
    );
    let _ = writeln!(
        s,
        "χ²/dof (both standard errors): {} over {} bins",
        opt(c.chi2_per_dof, 3),
        c.dof.map_or_else(|| "–".to_string(), |d| d.to_string())
    );
    let _ = writeln!(
        s,
        "relative error of v_r: mean |.| = {} %, max |.| = {} %",
        opt(c.mean_abs_rel_err.map(|x| 100.0 * x), 2),
        opt(c.max_abs_rel_err.map(|x| 100.0 * x), 2)
    );
    if let Some(v) = c.vtheta_rmse_cm_s {
        let _ = writeln!(s, "v_θ RMSE: {v:.4} cm/s");
    }
    let _ = writeln!(s);
    match &c.constants {
        Some(k) => {
            let _ = writeln!(
                s,
                "{:>4} {:>12} {:>12} {:>12} {:>10} {:>9}",
                "", "measured", "model", "model − meas", "± (both)", "rel"
            );
            for (name, d) in [("a0", &k.a0), ("a1", &k.a1), ("b0", &k.b0), ("b1", &k.b1)] {
                let _ = writeln!(
                    s,
                    "{name:>4} {:>12.4} {:>12.4} {:>12.4} {:>10.4} {:>8}%",
                    d.measured,
                    d.model,
                    d.diff,
                    d.se,
                    opt(d.rel_diff.map(|x| 100.0 * x), 2)
                );
            }
        }
        None => {
            let _ = writeln!(
                s,
                "fits: {}",
                c.fit_error.as_deref().unwrap_or("not computed")
            );
        }
    }
    if args.bins {
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "{:>7} {:>6} {:>10} {:>10} {:>9} {:>8} {:>7}",
            "r_cm", "θ_deg", "measured", "model", "diff", "rel %", "pull"
        );
        for b in &c.bins {
            let _ = writeln!(
                s,
                "{:>7.3} {:>6.2} {:>10.4} {:>10.4} {:>9.4} {:>8} {:>7}",
                b.r_cm,
                b.theta_deg,
                b.vr_measured_cm_s,
                b.vr_model_cm_s,
                b.diff_cm_s,
                opt(b.rel_err.map(|x| 100.0 * x), 2),
                opt(b.pull, 2)
            );
        }
    }
    s
}
