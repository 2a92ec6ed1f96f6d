//! `hopper submit JOB.json`: post a job to an API and print its id and state.

use std::path::PathBuf;

use anyhow::Context;

/// Where the API is and how to authenticate.
#[derive(clap::Args, Clone)]
pub struct ClientArgs {
    /// Base URL of the API.
    #[arg(long, env = "HOPPER_API", default_value = "http://127.0.0.1:8080")]
    pub api: String,
    /// Bearer token for user routes.
    #[arg(long, env = "HOPPER_USER_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
}

impl ClientArgs {
    pub fn get(&self, path: &str) -> anyhow::Result<serde_json::Value> {
        let text = self.get_text(path)?;
        serde_json::from_str(&text).with_context(|| format!("response is not JSON: {text}"))
    }

    /// GET as text (HTML, SVG, CSV); an error status is an error with the body.
    pub fn get_text(&self, path: &str) -> anyhow::Result<String> {
        let client = reqwest::blocking::Client::new();
        let mut r = client.get(format!("{}{path}", self.api.trim_end_matches('/')));
        if let Some(t) = &self.token {
            r = r.bearer_auth(t);
        }
        let r = r.send().with_context(|| format!("GET {path}"))?;
        let status = r.status();
        let text = r.text().unwrap_or_default();
        if !status.is_success() {
            anyhow::bail!("HTTP {status}: {text}");
        }
        Ok(text)
    }

    pub fn post(&self, path: &str, body: String) -> anyhow::Result<serde_json::Value> {
        let client = reqwest::blocking::Client::new();
        let mut r = client
            .post(format!("{}{path}", self.api.trim_end_matches('/')))
            .header("content-type", "application/json")
            .body(body);
        if let Some(t) = &self.token {
            r = r.bearer_auth(t);
        }
        answer(r.send().with_context(|| format!("POST {path}"))?)
    }
}

fn answer(r: reqwest::blocking::Response) -> anyhow::Result<serde_json::Value> {
    let status = r.status();
    let text = r.text().unwrap_or_default();
    if !status.is_success() {
        anyhow::bail!("HTTP {status}: {text}");
    }
    serde_json::from_str(&text).with_context(|| format!("response is not JSON: {text}"))
}

#[derive(clap::Args)]
pub struct SubmitArgs {
    /// The job, as JSON (see SERVICE.md); `-` reads standard input.
    pub job: PathBuf,
    #[command(flatten)]
    pub client: ClientArgs,
}

pub fn run(args: SubmitArgs) -> anyhow::Result<std::process::ExitCode> {
    let body = if args.job.as_os_str() == "-" {
        std::io::read_to_string(std::io::stdin()).context("reading standard input")?
    } else {
        std::fs::read_to_string(&args.job)
            .with_context(|| format!("reading {}", args.job.display()))?
    };
    let v = args.client.post("/v1/jobs", body)?;
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(std::process::ExitCode::SUCCESS)
}
