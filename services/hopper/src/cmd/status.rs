//! `hopper status ID`: a job's state, counts, progress and ETA.

use super::submit::ClientArgs;

#[derive(clap::Args)]
pub struct StatusArgs {
    /// Job id.
    pub id: String,
    #[command(flatten)]
    pub client: ClientArgs,
}

pub fn run(args: StatusArgs) -> anyhow::Result<std::process::ExitCode> {
    let v = args.client.get(&format!("/v1/jobs/{}", args.id))?;
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(std::process::ExitCode::SUCCESS)
}
