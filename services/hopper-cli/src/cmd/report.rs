//! `hopper report JOB --api URL --out DIR` (or `--db FILE`): the job's self-contained HTML
//! report, DIR/report.html. From an API it is the server's own report; from a database file
//! (opened read-only, so a running API stays the only writer) it is drawn here by the same
//! code, so both give the same page.

use std::path::PathBuf;

use anyhow::Context;

use super::submit::ClientArgs;

#[derive(clap::Args)]
pub struct ReportArgs {
    /// Job id.
    pub job: String,
    /// Base URL of the API to read the job from.
    #[arg(
        long,
        env = "HOPPER_API",
        required_unless_present = "db",
        conflicts_with = "db"
    )]
    pub api: Option<String>,
    /// Read the job from this SQLite database instead (read-only).
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// Directory to write report.html into (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Bearer token for user routes.
    #[arg(long, env = "HOPPER_USER_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
}

pub fn run(args: ReportArgs) -> anyhow::Result<std::process::ExitCode> {
    let html = match (&args.api, &args.db) {
        (Some(api), _) => ClientArgs {
            api: api.clone(),
            token: args.token.clone(),
        }
        .get_text(&format!("/v1/jobs/{}/report", args.job))?,
        (None, Some(db)) => from_db(db, &args.job)?,
        (None, None) => anyhow::bail!("give --api URL or --db FILE"),
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let path = args.out.join("report.html");
    std::fs::write(&path, &html).with_context(|| format!("writing {}", path.display()))?;
    println!("{} ({} bytes)", path.display(), html.len());
    Ok(std::process::ExitCode::SUCCESS)
}

fn from_db(db: &std::path::Path, job: &str) -> anyhow::Result<String> {
    super::on_db_read_only(db, async |sched| {
        let report = scheduler::figures::job_report(sched, job)
            .await
            .map_err(|e| anyhow::anyhow!("job {job}: {e}"))?;
        Ok(report::report_html(&report))
    })
}
