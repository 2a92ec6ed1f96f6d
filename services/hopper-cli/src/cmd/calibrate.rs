//! `hopper calibrate`: the main job. Starts the API in-process on a loopback port with local
//! worker processes, submits the grid, shows a progress bar, prints the ranking. With no
//! arguments: the paper's 27 cases at the default preset on the bundled GS1.5 data.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use serde_json::Value;

use super::serve::ServiceArgs;

#[derive(clap::Args)]
pub struct CalibrateArgs {
    /// A job file (JSON, the body of `POST /v1/jobs`); the flags below override it.
    #[arg(long)]
    pub job: Option<PathBuf>,
    /// Preset (smoke, quick, standard, paper); default quick.
    #[arg(long)]
    pub preset: Option<String>,
    /// A grid axis, `KEY=V1,V2,…` (repeatable; any case parameter), e.g. `--grid mu_g=0.1,0.2`.
    /// Several axes may share one flag separated by `;` or spaces. Default: the paper's 27 cases.
    #[arg(long = "grid", value_name = "KEY=V1,V2,…")]
    pub grid: Vec<String>,
    /// Override one case parameter, e.g. `--set measure_s=0.5` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// A measured profile CSV of one's own (needs --mass-flow).
    #[arg(long)]
    pub measured: Option<PathBuf>,
    /// The measured mass flow rate, g/s (default: the dataset's, 229 for the bundled one).
    #[arg(long)]
    pub mass_flow: Option<f64>,
    /// Seed of the bed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// SQLite database file.
    #[arg(long, default_value = "hopper.db")]
    pub db: PathBuf,
    /// Print the ranking as one JSON document.
    #[arg(long)]
    pub json: bool,
    /// Fail (exit 1) when the best case misses the measured ṁ by more than PCT percent.
    #[arg(long, value_name = "PCT")]
    pub max_flow_error: Option<f64>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Start every case from the bed at rest, not from the grid centre's flowing state (the
    /// job option `"warm_start": false`).
    #[arg(long)]
    pub cold: bool,
    /// Measure every case for the whole `measure_s`, not only until its standard errors reach
    /// the default targets (the job option `"adaptive": false`).
    #[arg(long)]
    pub full: bool,
    /// After the grid, refine: propose and run up to N new cases between its points, then
    /// print the posterior (the job option `"refine": {"budget": N}`).
    #[arg(long, value_name = "N")]
    pub refine: Option<u32>,
    #[command(flatten)]
    pub service: ServiceArgs,
}

/// `mu_g=0.1,0.2;mu_p=0.4` → axes.
pub fn parse_grid(specs: &[String]) -> anyhow::Result<BTreeMap<String, Vec<Value>>> {
    let mut grid = BTreeMap::new();
    for spec in specs {
        for part in spec.split([';', ' ']).filter(|p| !p.trim().is_empty()) {
            let (k, vals) = part
                .split_once('=')
                .with_context(|| format!("--grid {part:?}: expected KEY=V1,V2,…"))?;
            let vals: Vec<Value> = vals
                .split(',')
                .filter(|v| !v.is_empty())
                .map(|v| hopper::spec::parse_value(v.trim()))
                .collect();
            grid.insert(k.trim().to_string(), vals);
        }
    }
    Ok(grid)
}

fn build_request(args: &CalibrateArgs) -> anyhow::Result<calib::JobRequest> {
    let mut req: calib::JobRequest = match &args.job {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            serde_json::from_str(&text).with_context(|| format!("job file {}", p.display()))?
        }
        None => calib::JobRequest::default(),
    };
    if let Some(p) = &args.preset {
        req.preset = Some(p.clone());
    }
    if !args.grid.is_empty() {
        req.grid = Some(parse_grid(&args.grid)?);
    }
    for (k, v) in super::simulate::parse_sets(&args.sets)? {
        req.overrides.insert(k, hopper::spec::parse_value(&v));
    }
    if let Some(p) = &args.measured {
        let csv = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        req.measured = calib::Measured {
            dataset: None,
            profile_csv: Some(csv),
            mass_flow_g_s: args.mass_flow,
        };
    } else if let Some(m) = args.mass_flow {
        req.measured.mass_flow_g_s = Some(m);
    }
    if args.seed.is_some() {
        req.seed = args.seed;
    }
    if args.cold {
        req.warm_start = Some(false);
    }
    if args.full {
        req.adaptive = Some(false);
    }
    if let Some(n) = args.refine {
        let mut r = req.refine.take().unwrap_or_default();
        r.budget = n;
        req.refine = Some(r);
    }
    Ok(req)
}

pub fn run(args: CalibrateArgs) -> anyhow::Result<std::process::ExitCode> {
    let req = build_request(&args)?;
    // Validate before anything starts, so a typo fails fast with the field named.
    calib::plan(&req, args.service.max_cases).map_err(|e| anyhow::anyhow!("invalid job: {e}"))?;
    let rt = tokio::runtime::Runtime::new().context("tokio runtime")?;
    rt.block_on(async move {
        let launcher = args.service.launcher(&args.db)?;
        let bind = "127.0.0.1:0".parse().context("loopback address")?;
        let server = api::start(&args.db, bind, args.service.config(), Some(launcher)).await?;
        let sched = &server.state.sched;
        let sub = scheduler::submit(sched, &req).await.map_err(|e| anyhow::anyhow!("{e}"))?;
        let id = sub.id.clone();
        let bar = if args.quiet || args.json {
            indicatif::ProgressBar::hidden()
        } else {
            let b = indicatif::ProgressBar::new(1000);
            b.set_style(
                indicatif::ProgressStyle::with_template("{bar:40} {percent:>3}% {msg}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        };
        if !args.json {
            eprintln!("job {id}: {} case(s), {} already stored; database {}", sub.cases, sub.reused, args.db.display());
        }
        let view = loop {
            let v = scheduler::job_view(sched, &id).await?;
            bar.set_position((v.progress * 1000.0) as u64);
            let eta = v.eta_s.map_or(String::from("eta -"), |e| format!("eta {e:.0} s"));
            bar.set_message(format!(
                "{} done, {} running, {} queued, {} failed, {eta}",
                v.counts.done, v.counts.running, v.counts.queued, v.counts.failed
            ));
            if v.state.is_finished() {
                break v;
            }
            tokio::time::sleep(Duration::from_millis(500)).await;
        };
        bar.finish_and_clear();
        let ranking = scheduler::ranking_of(sched, &id).await?;
        let refined = req.refine.as_ref().is_some_and(|r| r.budget > 0);
        let posterior = if refined {
            match scheduler::jobs::posterior(sched, &id).await {
                Ok(p) => Some(serde_json::to_value(p.as_ref())?),
                Err(e) => {
                    eprintln!("no posterior: {e}");
                    None
                }
            }
        } else {
            None
        };
        server.shutdown().await;
        if args.json {
            let doc = serde_json::json!({"job_id": id, "state": view.state, "counts": view.counts, "ranking": ranking, "posterior": posterior});
            println!("{}", serde_json::to_string(&doc)?);
        } else {
            println!("job {id}: {}", view.state);
            print!("{}", super::ranking::table(&ranking));
            if let Some(end) = &ranking.refinement {
                println!(
                    "refinement: {} case(s) in {} round(s) of a budget of {}; {}",
                    end.cases, end.rounds, end.budget, end.reason
                );
            }
            if let Some(p) = &posterior {
                print!("{}", super::posterior::text(p));
            }
        }
        let mut ok = view.state == wire::JobState::Done && view.counts.failed == 0;
        if let Some(pct) = args.max_flow_error {
            let best = ranking.entries.iter().find(|e| e.rank == Some(1));
            let err = best.and_then(|e| e.mass_flow_rel_err).map(|x| 100.0 * x.abs());
            match err {
                Some(e) if e <= pct => {}
                Some(e) => {
                    eprintln!("best case misses the measured ṁ by {e:.1} % (> {pct} %)");
                    ok = false;
                }
                None => {
                    eprintln!("no ranked case to check against --max-flow-error");
                    ok = false;
                }
            }
        }
        Ok(if ok { std::process::ExitCode::SUCCESS } else { std::process::ExitCode::from(1) })
    })
}
