//! `hopper fit` (being written).
#[derive(clap::Args)]
pub struct FitArgs {}
pub fn run(_args: FitArgs) -> anyhow::Result<std::process::ExitCode> {
    anyhow::bail!("not yet implemented")
}
