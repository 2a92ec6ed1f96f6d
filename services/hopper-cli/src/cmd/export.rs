//! `hopper export …`: the data out to the tools DEM people use (issue 20).
//!
//! `hopper export cases JOB --csv FILE [--parquet FILE]` writes a job's cases table (one row
//! per case, `export::JOB_CASE_COLUMNS` and every case parameter) from an API (its
//! `GET /v1/jobs/{id}/cases.csv`) or from a database file opened read-only. The Parquet file
//! is written from the same typed table either way: from the API the CSV is read back with
//! the types its text carries (see the `export` crate).

use std::path::{Path, PathBuf};

use anyhow::Context;

use super::submit::ClientArgs;

#[derive(clap::Args)]
pub struct ExportArgs {
    #[command(subcommand)]
    pub what: What,
}

#[derive(clap::Subcommand)]
pub enum What {
    /// A job's cases as one table: CSV for pandas (`--csv`) and/or Parquet (`--parquet`).
    Cases(CasesArgs),
}

#[derive(clap::Args)]
pub struct CasesArgs {
    /// Job id.
    pub job: String,
    /// Write the table as CSV to this file.
    #[arg(long, required_unless_present = "parquet")]
    pub csv: Option<PathBuf>,
    /// Write the table as Parquet to this file.
    #[arg(long)]
    pub parquet: Option<PathBuf>,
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
    /// Bearer token for user routes.
    #[arg(long, env = "HOPPER_USER_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
}

pub fn run(args: ExportArgs) -> anyhow::Result<std::process::ExitCode> {
    match args.what {
        What::Cases(a) => cases(a),
    }
}

fn cases(args: CasesArgs) -> anyhow::Result<std::process::ExitCode> {
    let table = match (&args.api, &args.db) {
        (Some(api), _) => {
            let csv = ClientArgs {
                api: api.clone(),
                token: args.token.clone(),
            }
            .get_text(&format!("/v1/jobs/{}/cases.csv", args.job))?;
            export::Table::read_csv(&csv, export::JOB_CASE_COLUMNS)
                .context("reading the API's cases.csv")?
        }
        (None, Some(db)) => from_db(db, &args.job)?,
        (None, None) => anyhow::bail!("give --api URL or --db FILE"),
    };
    let rows = table.rows().len();
    let cols = table.columns().len();
    if let Some(path) = &args.csv {
        let csv = table.to_csv()?;
        std::fs::write(path, csv).with_context(|| format!("writing {}", path.display()))?;
        println!("{} ({rows} cases, {cols} columns)", path.display());
    }
    if let Some(path) = &args.parquet {
        let file =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        table
            .write_parquet(std::io::BufWriter::new(file))
            .with_context(|| format!("writing {}", path.display()))?;
        println!("{} ({rows} cases, {cols} columns)", path.display());
    }
    Ok(std::process::ExitCode::SUCCESS)
}

fn from_db(db: &Path, job: &str) -> anyhow::Result<export::Table> {
    super::on_db_read_only(db, async |sched| {
        scheduler::table::cases_table(sched, job)
            .await
            .map_err(|e| anyhow::anyhow!("job {job}: {e}"))
    })
}
