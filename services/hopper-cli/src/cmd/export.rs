//! `hopper export …`: the data out to the tools DEM people use (issue 20).
//!
//! `hopper export lammps [CASE] [--preset P] [--set K=V] --out DIR` (or `--case-id ID` with
//! `--db FILE` or `--api URL`: a stored case) writes the case as a LAMMPS deck that
//! reproduces it (`export::lammps`), settling its bed first when the bed cache lacks it.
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
    /// A case as a LAMMPS deck that reproduces it: in.hopper, data.hopper (its settled bed)
    /// and hopper_lammps.py (the warm-up, window, our recycling, outputs in our formats).
    Lammps(LammpsArgs),
}

#[derive(clap::Args)]
pub struct LammpsArgs {
    /// Case file (TOML or JSON) with parameters in the paper's names; optional.
    pub case: Option<PathBuf>,
    /// Preset the case starts from (smoke, quick, standard, paper).
    #[arg(long, conflicts_with = "case_id")]
    pub preset: Option<String>,
    /// Override one parameter, e.g. `--set mu_g=0.2`; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE", conflicts_with = "case_id")]
    pub sets: Vec<String>,
    /// A stored case (its spec, as run), read from `--db` or `--api`.
    #[arg(long, conflicts_with = "case")]
    pub case_id: Option<String>,
    /// The database to read `--case-id` from (read-only).
    #[arg(long, requires = "case_id", conflicts_with = "api")]
    pub db: Option<PathBuf>,
    /// The API to read `--case-id` from.
    #[arg(long, requires = "case_id")]
    pub api: Option<String>,
    /// Bearer token for user routes.
    #[arg(long, env = "HOPPER_USER_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Directory to write the deck into (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Where settled beds are cached. Default: $HOPPER_BED_DIR or ./.hopper-beds.
    #[arg(long)]
    pub bed_dir: Option<PathBuf>,
    /// Threads for settling the bed when it is not cached. Default: all cores.
    #[arg(long)]
    pub threads: Option<usize>,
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
        What::Lammps(a) => lammps(a),
    }
}

fn lammps(args: LammpsArgs) -> anyhow::Result<std::process::ExitCode> {
    let (spec, label) = match &args.case_id {
        None => {
            let spec =
                super::simulate::load_spec(args.case.as_ref(), args.preset.as_deref(), &args.sets)?;
            let label = format!("{} case", spec.preset.name());
            (spec, label)
        }
        Some(id) => {
            let text = match (&args.db, &args.api) {
                (Some(db), _) => super::on_db_read_only(db, async |sched| {
                    Ok(sched
                        .store
                        .get_case(id)
                        .await
                        .map_err(|e| anyhow::anyhow!("case {id}: {e}"))?
                        .spec_json)
                })?,
                (None, Some(api)) => {
                    let v = ClientArgs {
                        api: api.clone(),
                        token: args.token.clone(),
                    }
                    .get(&format!("/v1/cases/{id}"))?;
                    v["spec"].to_string()
                }
                (None, None) => anyhow::bail!("--case-id needs --db FILE or --api URL"),
            };
            let spec: hopper::CaseSpec = serde_json::from_str(&text)
                .with_context(|| format!("case {id}: its stored spec does not read"))?;
            (spec, format!("case {id}"))
        }
    };
    let case = hopper::Case::new(spec)?;
    export::lammps::supported(&case)?;
    let mut opts = hopper::RunOptions {
        threads: super::simulate::threads_or_all(args.threads),
        bed_dir: Some(
            args.bed_dir
                .clone()
                .unwrap_or_else(super::simulate::default_bed_dir),
        ),
        ..Default::default()
    };
    let bed = hopper::run::obtain_bed(&case, &mut opts)?;
    let deck = export::lammps::deck(&case, &bed, &label)?;
    deck.write(&args.out)
        .with_context(|| format!("writing the deck into {}", args.out.display()))?;
    println!(
        "{}: in.hopper, data.hopper ({} beads), hopper_lammps.py; run: cd {} && lmp -in in.hopper",
        args.out.display(),
        bed.mobile,
        args.out.display()
    );
    Ok(std::process::ExitCode::SUCCESS)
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
