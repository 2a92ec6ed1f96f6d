//! `hopper posterior JOB`: the posterior over a job's parameters (issue 19) as text, or
//! `--json` as the API answers it; the text printer that `calibrate --refine` shares.

use super::submit::ClientArgs;

#[derive(clap::Args)]
pub struct PosteriorArgs {
    /// Job id.
    pub id: String,
    /// Print the posterior as one JSON document (the body of `GET /v1/jobs/{id}/posterior`).
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub client: ClientArgs,
}

pub fn run(args: PosteriorArgs) -> anyhow::Result<std::process::ExitCode> {
    let v = args
        .client
        .get(&format!("/v1/jobs/{}/posterior", args.id))?;
    if args.json {
        println!("{}", serde_json::to_string(&v)?);
    } else {
        print!("{}", text(&v));
    }
    Ok(std::process::ExitCode::SUCCESS)
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// The posterior as text: per parameter the mean, SD, 68 % and 95 % intervals and the box;
/// the correlations; the directions, least pinned first; the cases inside the 95 % region.
/// Reads the JSON (what the API serves), so the CLI prints what a client would see.
pub fn text(v: &serde_json::Value) -> String {
    let p = &v["posterior"];
    let mut s = String::new();
    s.push_str(&format!(
        "posterior over {} from {} cases ({} refined), {} samples, acceptance {:.2}\n",
        v["parameters"]
            .as_array()
            .map(|a| a
                .iter()
                .filter_map(|x| x.as_str())
                .collect::<Vec<_>>()
                .join(", "))
            .unwrap_or_default(),
        v["surrogates"]["observations"],
        v["refined_cases"],
        p["n_samples"],
        f(&p["acceptance"]),
    ));
    s.push_str(&format!(
        "{:>8} {:>8} {:>8} {:>19} {:>19} {:>15}\n",
        "param", "mean", "sd", "68 %", "95 %", "box"
    ));
    for m in p["marginals"].as_array().into_iter().flatten() {
        let pair = |k: &str| format!("[{:.4}, {:.4}]", f(&m[k][0]), f(&m[k][1]));
        s.push_str(&format!(
            "{:>8} {:>8.4} {:>8.4} {:>19} {:>19} {:>15}\n",
            m["name"].as_str().unwrap_or("?"),
            f(&m["mean"]),
            f(&m["sd"]),
            pair("ci68"),
            pair("ci95"),
            format!("[{}, {}]", m["prior"][0], m["prior"][1]),
        ));
    }
    s.push_str("correlations:\n");
    for row in p["correlation"].as_array().into_iter().flatten() {
        let cells: Vec<String> = row
            .as_array()
            .into_iter()
            .flatten()
            .map(|c| format!("{:>6.2}", f(c)))
            .collect();
        s.push_str(&format!("  {}\n", cells.join(" ")));
    }
    s.push_str("directions (posterior SD / prior SD), least pinned first:\n");
    for d in p["directions"].as_array().into_iter().flatten() {
        s.push_str(&format!(
            "  {:<40} {:>5.2}  {}\n",
            d["label"].as_str().unwrap_or(""),
            f(&d["sd_ratio"]),
            d["verdict"].as_str().unwrap_or("")
        ));
    }
    let inside: Vec<String> = v["cases"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|c| c["inside_95"].as_bool() == Some(true))
        .map(|c| {
            format!(
                "{}{}",
                c["params"],
                if c["refined"].as_bool() == Some(true) {
                    " (refined)"
                } else {
                    ""
                }
            )
        })
        .collect();
    s.push_str(&format!(
        "cases inside the 95 % region: {} ({} of the grid)\n",
        inside.len(),
        v["grid_cases_inside_95"]
    ));
    for c in inside {
        s.push_str(&format!("  {c}\n"));
    }
    if let Some(m) = v["method"].as_str() {
        s.push_str(&format!("method: {m}\n"));
    }
    s
}
