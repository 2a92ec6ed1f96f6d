//! `hopper`: the command-line face of hopper-calib. Thin over the library crates.

mod cmd;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "hopper",
    version,
    about = "Calibrate a DEM model of a quasi-2D wedge hopper against measured velocity fields"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one hopper case; writes DIR/result.json, DIR/profile.csv and DIR/massflow.csv.
    Simulate(cmd::simulate::SimulateArgs),
    /// Throughput of the benchmark case (particle-steps per second), one JSON line per
    /// thread count.
    Bench(cmd::bench::BenchArgs),
    /// Fit the paper's velocity-field model (eqs 4.1–4.3, two-stage) to a profile CSV.
    Fit(cmd::fit::FitArgs),
    /// Compare two profile CSVs on the measured bins (the model re-binned or interpolated onto them).
    Compare(cmd::compare::CompareArgs),
    /// The main job: run a calibration grid with local workers and print the ranking.
    Calibrate(cmd::calibrate::CalibrateArgs),
    /// Start the calibration API with its local worker processes.
    Serve(cmd::serve::ServeArgs),
    /// Lease cases from an API, run them, post the results.
    Worker(cmd::worker::WorkerArgs),
    /// Submit a job (JSON file) to an API.
    Submit(cmd::submit::SubmitArgs),
    /// Show a job's state, counts, progress and ETA.
    Status(cmd::status::StatusArgs),
    /// Show a job's ranking.
    Ranking(cmd::ranking::RankingArgs),
    /// The posterior over a job's parameters: intervals, correlations, what the data do not
    /// pin, the cases inside the 95 % region.
    Posterior(cmd::posterior::PosteriorArgs),
    /// Close the loop on a finished job: find the missing effect behind the best case's
    /// residual, add it, recalibrate, report the error before and after.
    Diagnose(cmd::diagnose::DiagnoseArgs),
    /// Write a job's self-contained HTML report (figures, ranking, a0…b1 per case).
    Report(cmd::report::ReportArgs),
    /// Export for other tools: a job's cases as CSV/Parquet (`export cases`).
    Export(cmd::export::ExportArgs),
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(args) => cmd::simulate::run(args),
        Command::Bench(args) => cmd::bench::run(args),
        Command::Fit(args) => cmd::fit::run(args),
        Command::Compare(args) => cmd::compare::run(args),
        Command::Calibrate(args) => cmd::calibrate::run(args),
        Command::Serve(args) => cmd::serve::run(args),
        Command::Worker(args) => cmd::worker::run(args),
        Command::Submit(args) => cmd::submit::run(args),
        Command::Status(args) => cmd::status::run(args),
        Command::Ranking(args) => cmd::ranking::run(args),
        Command::Posterior(args) => cmd::posterior::run(args),
        Command::Diagnose(args) => cmd::diagnose::run(args),
        Command::Report(args) => cmd::report::run(args),
        Command::Export(args) => cmd::export::run(args),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::from(2)
        }
    }
}
