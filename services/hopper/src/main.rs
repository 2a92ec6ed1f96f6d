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
    /// Compare two profile CSVs on their common bins.
    Compare(cmd::compare::CompareArgs),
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
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::from(2)
        }
    }
}
