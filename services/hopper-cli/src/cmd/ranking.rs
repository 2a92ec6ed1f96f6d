//! `hopper ranking ID`: a job's ranking as a table (or `--json`); the table printer that
//! `calibrate` shares.

use super::submit::ClientArgs;

#[derive(clap::Args)]
pub struct RankingArgs {
    /// Job id.
    pub id: String,
    /// Print the ranking as one JSON document.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub client: ClientArgs,
}

pub fn run(args: RankingArgs) -> anyhow::Result<std::process::ExitCode> {
    let v = args.client.get(&format!("/v1/jobs/{}/ranking", args.id))?;
    if args.json {
        println!("{}", serde_json::to_string(&v)?);
    } else {
        let r: calib::Ranking = serde_json::from_value(v)?;
        print!("{}", table(&r));
    }
    Ok(std::process::ExitCode::SUCCESS)
}

fn num(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.prec$}"),
        _ => "-".into(),
    }
}

/// A friction coefficient as typed: two decimals for a grid value, up to four for a refined
/// one (0.1346).
fn mu(x: f64) -> String {
    let s = format!("{x:.4}");
    let t = s.trim_end_matches('0');
    if t.len() < s.len() - 2 {
        format!("{x:.2}")
    } else {
        t.to_string()
    }
}

fn flags(e: &calib::RankEntry) -> String {
    let mut f = Vec::new();
    if e.refined {
        f.push(format!("refined, round {}", e.round));
    }
    if e.steady == Some(false) {
        f.push("unsteady".to_string());
    }
    if e.reentry_blocked == Some(true) {
        f.push("re-entry blocked".to_string());
    }
    if let Some(x) = &e.error {
        f.push(x.clone());
    }
    if f.is_empty() {
        String::new()
    } else {
        format!(" ({})", f.join("; "))
    }
}

/// The ranking as a text table: rank, the friction coefficients, ṁ and its error, the fit
/// constants a0, a1, b0, b1 and the field errors.
pub fn table(r: &calib::Ranking) -> String {
    let mut s = format!(
        "measured ṁ = {:.1} g/s, tolerance {:.1} %, field compared over r ∈ [{:.2}, {:.2}] cm{}\n",
        r.measured_mass_flow_g_s,
        100.0 * r.mass_flow_tolerance,
        r.r_range_cm.0,
        r.r_range_cm.1,
        if r.complete { "" } else { " (partial)" }
    );
    s.push_str(&format!(
        "{:>4} {:>6} {:>6} {:>6} {:>9} {:>7} {:>4} {:>8} {:>7} {:>7} {:>8} {:>9} {:>9}  {}\n",
        "rank",
        "mu_g",
        "mu_p",
        "mu_w",
        "mdot g/s",
        "dmdot%",
        "tol",
        "a0",
        "a1",
        "b0",
        "b1",
        "rmse cm/s",
        "chi2/dof",
        "state"
    ));
    for e in &r.entries {
        s.push_str(&format!(
            "{:>4} {:>6} {:>6} {:>6} {:>9} {:>7} {:>4} {:>8} {:>7} {:>7} {:>8} {:>9} {:>9}  {}{}\n",
            e.rank.map_or("-".into(), |r| r.to_string()),
            mu(e.mu_g),
            mu(e.mu_p),
            mu(e.mu_w),
            num(e.mass_flow_g_s, 1),
            num(e.mass_flow_rel_err.map(|x| 100.0 * x), 1),
            match e.within_tolerance {
                Some(true) => "yes",
                Some(false) => "no",
                None => "-",
            },
            num(e.a0, 1),
            num(e.a1, 2),
            num(e.b0, 3),
            num(e.b1, 4),
            num(e.vr_rmse_cm_s, 3),
            num(e.chi2_per_dof, 2),
            e.state,
            flags(e),
        ));
    }
    s
}
