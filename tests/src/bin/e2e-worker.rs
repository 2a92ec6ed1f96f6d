//! A worker process for the end-to-end tests: the same `worker::run` that `hopper worker`
//! runs, as its own OS process.

use clap::Parser;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    args: worker::WorkerArgs,
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    match worker::run(Cli::parse().args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
