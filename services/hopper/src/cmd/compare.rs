//! `hopper compare` (being written).
#[derive(clap::Args)]
pub struct CompareArgs {}
pub fn run(_args: CompareArgs) -> anyhow::Result<std::process::ExitCode> {
    anyhow::bail!("not yet implemented")
}
