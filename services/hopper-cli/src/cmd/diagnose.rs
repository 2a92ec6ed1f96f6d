//! `hopper diagnose JOB`: close the loop on a finished job — what the best case still gets
//! wrong, which missing effect explains it, and the error before and after adding it.
//! Against a running API (`--api URL`), or on a database file (`--db FILE`) with the API and
//! local workers started in-process, as `calibrate` does.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use serde_json::{json, Value};

use super::serve::ServiceArgs;
use super::submit::ClientArgs;

#[derive(clap::Args)]
pub struct DiagnoseArgs {
    /// Job id (a finished job).
    pub job: String,
    /// Work on this database file with an in-process API and local workers instead of `--api`.
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// Print the diagnosis as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Significance level (default 0.01).
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Standard error of the measured ṁ, g/s (default 1 % of it).
    #[arg(long)]
    pub mass_flow_se: Option<f64>,
    /// Only these candidate effects (comma-separated keys, e.g. `rolling_resistance,cohesion`).
    #[arg(long, value_delimiter = ',')]
    pub effects: Vec<String>,
    /// Keep the best case's friction in the recalibration (only the effect's axis varies).
    #[arg(long)]
    pub fixed_friction: bool,
    /// Start a new diagnosis even when the job has one.
    #[arg(long)]
    pub new: bool,
    #[command(flatten)]
    pub client: ClientArgs,
    #[command(flatten)]
    pub service: ServiceArgs,
}

fn options(args: &DiagnoseArgs) -> Value {
    let mut o = serde_json::Map::new();
    if let Some(a) = args.alpha {
        o.insert("alpha".into(), json!(a));
    }
    if let Some(s) = args.mass_flow_se {
        o.insert("mass_flow_se_g_s".into(), json!(s));
    }
    if !args.effects.is_empty() {
        o.insert("effects".into(), json!(args.effects));
    }
    if args.fixed_friction {
        o.insert("recalibrate_friction".into(), json!(false));
    }
    Value::Object(o)
}

pub fn run(args: DiagnoseArgs) -> anyhow::Result<std::process::ExitCode> {
    match &args.db {
        None => diagnose(&args.client, &args),
        Some(db) => {
            let rt = tokio::runtime::Runtime::new().context("tokio runtime")?;
            let server = rt.block_on(async {
                let launcher = args.service.launcher(db)?;
                let bind = "127.0.0.1:0".parse().context("loopback address")?;
                api::start(db, bind, args.service.config(), Some(launcher)).await
            })?;
            let client = ClientArgs {
                api: server.url(),
                token: args.service.user_token.clone(),
            };
            let out = diagnose(&client, &args);
            rt.block_on(server.shutdown());
            out
        }
    }
}

fn diagnose(client: &ClientArgs, args: &DiagnoseArgs) -> anyhow::Result<std::process::ExitCode> {
    let path = format!("/v1/jobs/{}/diagnosis", args.job);
    let existing = if args.new {
        None
    } else {
        client.get(&path).ok()
    };
    let mut v = match existing {
        Some(v) if v["state"] != "failed" => v,
        _ => client.post(&path, options(args).to_string())?,
    };
    let quiet = args.json;
    let mut last = String::new();
    while matches!(v["state"].as_str(), Some("probing" | "recalibrating")) {
        let line = format!(
            "diagnosis {}: {} ({} of {} cases)",
            v["id"].as_str().unwrap_or("?"),
            v["state"].as_str().unwrap_or("?"),
            v["cases_finished"],
            v["cases_total"]
        );
        if !quiet && line != last {
            eprintln!("{line}");
            last = line;
        }
        std::thread::sleep(Duration::from_secs(1));
        v = client.get(&path)?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&v)?);
    } else {
        print!("{}", table(&v));
    }
    Ok(if v["state"] == "done" {
        std::process::ExitCode::SUCCESS
    } else {
        std::process::ExitCode::from(1)
    })
}

fn num(v: &Value, prec: usize) -> String {
    match v.as_f64() {
        Some(x) if x.is_finite() => format!("{x:.prec$}"),
        _ => "-".into(),
    }
}

/// The diagnosis as text: the answer, the candidate table, before and after.
pub fn table(v: &Value) -> String {
    let mut s = format!(
        "diagnosis {} of job {}: {}\n",
        v["id"].as_str().unwrap_or("?"),
        v["job_id"].as_str().unwrap_or("?"),
        v["state"].as_str().unwrap_or("?")
    );
    if let Some(e) = v["error"].as_str() {
        s.push_str(&format!("error: {e}\n"));
        return s;
    }
    s.push_str(&format!(
        "effect: {}{}\n{}\n",
        v["effect"].as_str().unwrap_or("?"),
        match (
            v["parameter"]["param"].as_str(),
            v["parameter"]["value"].as_f64()
        ) {
            (Some(p), Some(x)) => format!(" ({p} = {x})"),
            _ => String::new(),
        },
        v["conclusion"].as_str().unwrap_or("")
    ));
    s.push_str(&format!(
        "v_r χ²/dof: before {}, after {}; χ² over {} observables: best {}, friction only {}\n\n",
        num(&v["chi2_dof_before"], 2),
        num(&v["chi2_dof_after"], 2),
        v["n_observables"],
        num(&v["chi2_best"], 1),
        num(&v["chi2_friction_only"], 1),
    ));
    s.push_str(&format!(
        "{:<20} {:<20} {:>9} {:>9} {:>8} {:>9} {:>10} {:>9}  {}\n",
        "candidate",
        "parameter",
        "probe",
        "Δχ²",
        "explain",
        "ΔBIC",
        "p (adj)",
        "estimate",
        "verdict"
    ));
    for c in v["candidates"].as_array().into_iter().flatten() {
        s.push_str(&format!(
            "{:<20} {:<20} {:>9} {:>9} {:>7}% {:>9} {:>10} {:>9} {:>9}  {}\n",
            c["effect"].as_str().unwrap_or("?"),
            c["param"].as_str().unwrap_or("?"),
            num(&c["probe_value"], 3),
            num(&c["delta_chi2"], 1),
            num(
                &json!(c["explained_fraction"].as_f64().map(|x| 100.0 * x)),
                0
            ),
            num(&c["delta_bic"], 1),
            c["p_value_adjusted"]
                .as_f64()
                .map_or("-".into(), |p| format!("{p:.1e}")),
            num(&c["estimate"], 3),
            num(&c["chi2_dof_recalibrated"], 2),
            c["why"].as_str().unwrap_or(""),
        ));
    }
    for (name, key) in [("before", "before"), ("after", "after")] {
        let b = &v[key];
        if b.is_null() {
            continue;
        }
        s.push_str(&format!(
            "\n{name:<6} case {}  {}\n  v_r χ²/dof {}  v_r RMSE {} cm/s  ṁ {} g/s ({}%)  Δa0 {}  Δa1 {}  Δb0 {}  Δb1 {}\n",
            b["case_id"].as_str().map_or("?", |c| &c[..c.len().min(12)]),
            b["params"],
            num(&b["chi2_dof_vr"], 2),
            num(&b["vr_rmse_cm_s"], 3),
            num(&b["mass_flow_g_s"], 1),
            num(&json!(b["mass_flow_rel_err"].as_f64().map(|x| 100.0 * x)), 1),
            num(&b["d_a0"], 1),
            num(&b["d_a1"], 2),
            num(&b["d_b0"], 3),
            num(&b["d_b1"], 4),
        ));
    }
    s
}
