//! `hopper status ID`: a job's state, counts, progress and ETA, its Slurm arrays, and where
//! each case runs or ran (host, Slurm job and array index, attempts).

use serde_json::{json, Value};

use super::submit::ClientArgs;

#[derive(clap::Args)]
pub struct StatusArgs {
    /// Job id.
    pub id: String,
    #[command(flatten)]
    pub client: ClientArgs,
}

pub fn run(args: StatusArgs) -> anyhow::Result<std::process::ExitCode> {
    let mut v = args.client.get(&format!("/v1/jobs/{}", args.id))?;
    let cases = args.client.get(&format!("/v1/jobs/{}/cases", args.id))?;
    v["cases"] = Value::Array(
        cases["cases"]
            .as_array()
            .map(|cs| cs.iter().map(where_it_ran).collect())
            .unwrap_or_default(),
    );
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(std::process::ExitCode::SUCCESS)
}

/// One case in brief: its grid point, state, and where it ran (every attempt).
fn where_it_ran(c: &Value) -> Value {
    let runs: Vec<Value> = c["runs"]
        .as_array()
        .map(|rs| {
            rs.iter()
                .map(|r| {
                    json!({"host": r["host"], "slurm_job_id": r["slurm_job_id"],
                           "slurm_array_task_id": r["slurm_array_task_id"], "outcome": r["outcome"]})
                })
                .collect()
        })
        .unwrap_or_default();
    json!({
        "case_id": c["case_id"], "params": c["params"], "state": c["state"],
        "attempts": c["attempts"], "host": c["host"], "slurm_job_id": c["slurm_job_id"],
        "slurm_array_task_id": c["slurm_array_task_id"], "runs": runs,
    })
}
