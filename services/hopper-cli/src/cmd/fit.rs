//! `hopper fit`: the paper's two-stage fit (eqs 4.1–4.3) of a profile CSV, with the mass flow
//! of eq 4.6 and the continuity check of eq 4.4, as a table or one JSON object.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use profile::continuity::compare_vtheta;
use profile::fit::{fit_two_stage, FitOptions, RoughWall, Weighting};
use profile::massflow::{self, MassFlowInputs, MassFlowReport};
use profile::{FieldFit, Profile};

/// Arguments of `hopper fit`.
#[derive(clap::Args)]
pub struct FitArgs {
    /// Profile CSV in the reference format (r_cm, theta_deg, vr_cm_s, optional vr_se_cm_s,
    /// vtheta_cm_s, vtheta_se_cm_s; extra columns ignored).
    pub profile: PathBuf,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Hopper half-angle θw, degrees (θ must lie in [0, θw]).
    #[arg(long, default_value_t = profile::DEFAULT_THETA_W_DEG)]
    pub theta_w_deg: f64,
    /// Orifice width D0, cm: places the virtual apex for a Cartesian (x_cm, y_cm, vx_cm_s,
    /// vy_cm_s) field.
    #[arg(long)]
    pub orifice_cm: Option<f64>,
    /// Particle density ρp for eq 4.6, g/cm³.
    #[arg(long, default_value_t = 2.47)]
    pub rho_g_cm3: f64,
    /// Bulk solid fraction φb for eq 4.6.
    #[arg(long, default_value_t = 0.62)]
    pub phi_b: f64,
    /// Hopper thickness B for eq 4.6, cm.
    #[arg(long, default_value_t = 1.2)]
    pub b_cm: f64,
    /// Radius at which eq 4.6 is evaluated, cm.
    #[arg(long, default_value_t = massflow::DEFAULT_R_CM)]
    pub r_cm: f64,
    /// Measured mass flow rate, g/s: adds ṁc/ṁ and the bulk solid fraction it implies.
    #[arg(long)]
    pub measured_mass_flow_g_s: Option<f64>,
    /// Rough-wall plateau: `auto` (cut chosen from the data), `off` (fit every bin) or a
    /// (θ/θw)² threshold such as 0.6.
    #[arg(long, default_value = "auto", value_parser = parse_rough_wall)]
    pub rough_wall: RoughWall,
    /// Ignore the standard errors: weight every bin equally.
    #[arg(long)]
    pub unweighted: bool,
}

/// Parses `auto`, `off` or a (θ/θw)² threshold.
pub fn parse_rough_wall(s: &str) -> Result<RoughWall, String> {
    match s {
        "auto" => Ok(RoughWall::Auto),
        "off" | "none" => Ok(RoughWall::Off),
        _ => match s.parse::<f64>() {
            Ok(x2) if x2.is_finite() && x2 > 0.0 => Ok(RoughWall::Threshold { x2 }),
            _ => Err(format!(
                "expected `auto`, `off` or a (θ/θw)² threshold > 0, got {s:?}"
            )),
        },
    }
}

/// Fit options from the command-line flags.
pub fn fit_options(rough_wall: RoughWall, unweighted: bool) -> FitOptions {
    FitOptions {
        rough_wall,
        weighting: if unweighted {
            Weighting::Unweighted
        } else {
            Weighting::Auto
        },
        ..FitOptions::default()
    }
}

/// Reads a profile CSV, naming the file in the error (whose message names line and column).
/// Reads a polar or Cartesian field; a Cartesian one needs the orifice width to place the
/// apex. What the reader did (a conversion, masked cells) goes to stderr.
pub fn read_profile(
    path: &std::path::Path,
    theta_w_deg: f64,
    orifice_cm: Option<f64>,
) -> anyhow::Result<Profile> {
    let p = Profile::read_csv_path(
        path,
        profile::Wedge {
            theta_w_deg,
            orifice_cm,
        },
    )
    .with_context(|| {
        format!(
            "reading profile {}{}",
            path.display(),
            if orifice_cm.is_none() {
                " (a Cartesian field needs --orifice-cm)"
            } else {
                ""
            }
        )
    })?;
    for n in p.notes() {
        eprintln!("{}: {n}", path.display());
    }
    Ok(p)
}

/// Runs `hopper fit`.
pub fn run(args: FitArgs) -> anyhow::Result<ExitCode> {
    let profile = read_profile(&args.profile, args.theta_w_deg, args.orifice_cm)?;
    let fit = fit_two_stage(&profile, &fit_options(args.rough_wall, args.unweighted))
        .with_context(|| format!("fitting {}", args.profile.display()))?;
    for r in &fit.radii_left_out {
        eprintln!("{}: {}", args.profile.display(), r.note());
    }
    let inputs = MassFlowInputs {
        rho_p_g_cm3: args.rho_g_cm3,
        phi_b: args.phi_b,
        b_cm: args.b_cm,
        theta_w_deg: args.theta_w_deg,
    };
    let mass_flow = massflow::report(&fit, args.r_cm, &inputs, args.measured_mass_flow_g_s);
    let vtheta = compare_vtheta(&profile, &fit.constants());
    if args.json {
        let mut v = serde_json::to_value(&fit)?;
        v["file"] = serde_json::json!(args.profile.display().to_string());
        v["mass_flow"] = serde_json::to_value(&mass_flow)?;
        v["vtheta_eq44"] = match &vtheta {
            Some(c) => {
                let mut c = serde_json::to_value(c)?;
                if let Some(obj) = c.as_object_mut() {
                    obj.remove("bins");
                }
                c
            }
            None => serde_json::Value::Null,
        };
        emit(&format!("{}\n", serde_json::to_string_pretty(&v)?))?;
    } else {
        emit(&table(&args, &profile, &fit, &mass_flow, vtheta.as_ref()))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Writes to stdout; a closed pipe (`hopper fit … | head`) is not an error.
pub fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("writing to stdout"),
        _ => Ok(()),
    }
}

/// The readable report: per-radius fits, the constants, eq 4.6, eq 4.4.
fn table(
    args: &FitArgs,
    profile: &Profile,
    fit: &FieldFit,
    mass_flow: &MassFlowReport,
    vtheta: Option<&profile::continuity::VthetaComparison>,
) -> String {
    let mut s = String::new();
    let weights = if fit.weighted {
        "weighted by 1/se²"
    } else {
        "equal weights"
    };
    let _ = writeln!(
        s,
        "{}: {} bins at {} radii, θw = {}°, {weights}",
        args.profile.display(),
        profile.len(),
        fit.radii.len(),
        fit.theta_w_deg
    );
    let _ = writeln!(
        s,
        "rough-wall cut ({}): {}",
        fit.rough_wall_cut.mode,
        describe_cut(fit)
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:>7} {:>3} {:>4} | {:>9} {:>7} {:>8} {:>7} {:>7} | {:>8} {:>9} {:>7} {:>7}",
        "r_cm",
        "n",
        "used",
        "v_r0 (1)",
        "±",
        "F (1)",
        "±",
        "R² (1)",
        "F (4.3)",
        "v_r0 (2)",
        "±",
        "R² (2)"
    );
    for r in &fit.radii {
        let _ = writeln!(
            s,
            "{:>7.3} {:>3} {:>4} | {:>9.3} {:>7.3} {:>8.4} {:>7.4} {:>7.4} | {:>8.4} {:>9.3} {:>7.3} {:>7.4}",
            r.r_cm,
            r.n_bins,
            r.n_used,
            r.vr0_stage1_cm_s,
            r.vr0_stage1_se_cm_s,
            r.f_stage1,
            r.f_stage1_se,
            r.r2_stage1,
            r.f_eq43,
            r.vr0_cm_s,
            r.vr0_se_cm_s,
            r.r2_stage2
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "eq 4.2  v_r0 = a0/r + a1 (stage 2): a0 = {:.2} ± {:.2} cm²/s, a1 = {:.3} ± {:.3} cm/s, R² = {:.5}",
        fit.a0, fit.a0_se, fit.a1, fit.a1_se, fit.r2_eq42
    );
    let _ = writeln!(
        s,
        "eq 4.2  (stage 1):                 a0 = {:.2} ± {:.2} cm²/s, a1 = {:.3} ± {:.3} cm/s, R² = {:.5}",
        fit.a0_stage1, fit.a0_stage1_se, fit.a1_stage1, fit.a1_stage1_se, fit.r2_eq42_stage1
    );
    let _ = writeln!(
        s,
        "eq 4.3  F = b0 + b1 r:             b0 = {:.4} ± {:.4}, b1 = {:.5} ± {:.5} 1/cm, R² = {:.5}",
        fit.b0, fit.b0_se, fit.b1, fit.b1_se, fit.r2_eq43
    );
    let chi2 = fit
        .chi2_per_dof_field
        .map(|c| format!(", χ²/dof = {c:.3}"))
        .unwrap_or_default();
    let _ = writeln!(
        s,
        "eq 4.1  R² min over radii: {:.4} (stage 1), {:.4} (stage 2); whole field R² = {:.5}{chi2}",
        fit.r2_eq41_min_stage1, fit.r2_eq41_min_stage2, fit.r2_field
    );
    let i = &mass_flow.inputs;
    let _ = writeln!(
        s,
        "eq 4.6  at r = {} cm (ρp = {} g/cm³, φb = {}, B = {} cm, θw = {}°): ṁc = {:.1} g/s",
        mass_flow.r_cm, i.rho_p_g_cm3, i.phi_b, i.b_cm, i.theta_w_deg, mass_flow.mass_flow_g_s
    );
    if let Some(sp) = &mass_flow.spread {
        let _ = writeln!(
            s,
            "        over r = {}–{} cm: {:.1}–{:.1} g/s (spread {:.1} %)",
            sp.r_min_cm,
            sp.r_max_cm,
            sp.min_g_s,
            sp.max_g_s,
            100.0 * sp.relative_spread
        );
    }
    if let (Some(m), Some(ratio), Some(phi)) = (
        mass_flow.measured_mass_flow_g_s,
        mass_flow.ratio_to_measured,
        mass_flow.implied_phi_b,
    ) {
        let _ = writeln!(
            s,
            "        measured ṁ = {m} g/s: ṁc/ṁ = {ratio:.3}, implied bulk solid fraction φb = {phi:.3}"
        );
    }
    match vtheta {
        Some(v) => {
            let chi2 = v
                .chi2_per_bin
                .map(|c| format!(", χ²/bin = {c:.2}"))
                .unwrap_or_default();
            let _ = writeln!(
                s,
                "eq 4.4  v_θ vs measured ({} bins): RMSE = {:.3} cm/s{chi2}; max |v_θ| predicted {:.2}, measured {:.2} cm/s",
                v.n_bins, v.rmse_cm_s, v.max_predicted_cm_s, v.max_measured_cm_s
            );
        }
        None => {
            let _ = writeln!(s, "eq 4.4  no measured v_θ in the profile");
        }
    }
    s
}

fn describe_cut(fit: &FieldFit) -> String {
    let c = &fit.rough_wall_cut;
    match (c.applied, c.x2_threshold) {
        (true, Some(t)) => {
            let mut d = format!(
                "excluded (θ/θw)² ≥ {t:.3} (θ ≥ {:.1}°, {:.1}° from the wall): {} bins at {} radii",
                c.theta_threshold_deg.unwrap_or(f64::NAN),
                c.wall_band_deg.unwrap_or(f64::NAN),
                c.excluded_bins,
                c.radii_with_exclusions
            );
            if let (Some(p), Some(rel)) = (c.plateau_mean_vr_cm_s, c.plateau_relative_to_vr0) {
                let _ = write!(
                    d,
                    ", plateau v_r ≈ {p:.2} cm/s ({:.1} % of v_r0)",
                    100.0 * rel
                );
            }
            d
        }
        _ => "none (no near-wall plateau)".to_string(),
    }
}
