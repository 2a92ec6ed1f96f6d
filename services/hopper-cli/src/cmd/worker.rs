//! `hopper worker`: lease cases from an API, run them, post the results.

pub use worker::WorkerArgs;

pub fn run(args: WorkerArgs) -> anyhow::Result<std::process::ExitCode> {
    worker::run(args)?;
    Ok(std::process::ExitCode::SUCCESS)
}
