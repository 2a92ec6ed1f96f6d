//! The calibration worker: lease a case from the API over HTTP, run the DEM core on it while a
//! heartbeat thread renews the lease, fit the paper's field model to the profile, post the
//! result, ask for the next. Survives the API going away: it waits and retries.
//!
//! As a Slurm array task it serves one job (`--job`), says where it runs (host, Slurm job id
//! and array index) with every message, stops leasing when its walltime left is shorter than
//! the job's cases take, and exits when its job is finished or no case came for
//! `--idle-secs`.
//!
//! SIGTERM (or SIGINT) stops it cleanly: the running case is cancelled, its lease handed back
//! (`release`, which spends no attempt) and the worker exits — what Slurm does at preemption
//! or `scancel`, and a service manager at shutdown.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use hopper::RunOptions;
use reqwest::blocking::Client;
use reqwest::StatusCode;
use wire::{
    Fit, HeartbeatRequest, HeartbeatResponse, LeaseRequest, LeaseResponse, Placement,
    ReleaseRequest, ResultRequest, ResultResponse, EXPECTED_CASE_SECS_HEADER, JOB_FINISHED_HEADER,
};

#[derive(clap::Args, Clone, Debug)]
pub struct WorkerArgs {
    /// Base URL of the API, e.g. http://127.0.0.1:8080.
    #[arg(long)]
    pub api: String,
    /// Threads per case.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Bearer token for the worker routes.
    #[arg(long, env = "HOPPER_WORKER_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Where settled beds are cached (shared by the workers of one machine).
    #[arg(long)]
    pub bed_dir: Option<PathBuf>,
    /// Name shown on the cases this worker runs (default host-pid).
    #[arg(long)]
    pub name: Option<String>,
    /// Exit when the queue is empty instead of waiting for work.
    #[arg(long)]
    pub exit_when_idle: bool,
    /// Exit after this many cases.
    #[arg(long)]
    pub max_cases: Option<usize>,
    /// Seconds between lease requests while the queue is empty or the API is unreachable.
    #[arg(long, default_value_t = 1.0)]
    pub poll_secs: f64,
    /// Lease only this job's cases (the Slurm launcher starts one array per job).
    #[arg(long)]
    pub job: Option<String>,
    /// Exit once the queue has been empty for this many seconds (a batch worker: long enough
    /// for a lost lease to expire and its case to come back to the queue).
    #[arg(long)]
    pub idle_secs: Option<f64>,
    /// When this worker must be done, in seconds since the epoch (default: from
    /// `SLURM_JOB_END_TIME`, else from `squeue` under Slurm, else none).
    #[arg(long)]
    pub deadline: Option<f64>,
    /// Seconds kept free at the end of the walltime for posting a result.
    #[arg(long, default_value_t = 60.0)]
    pub walltime_margin_secs: f64,
}

/// Where this worker runs: the Slurm node name (or the host name) and, under Slurm, its job
/// and array index.
pub fn placement() -> Placement {
    let env = |k: &str| std::env::var(k).ok().filter(|v| !v.trim().is_empty());
    let host = env("SLURMD_NODENAME")
        .or_else(|| {
            std::fs::read_to_string("/proc/sys/kernel/hostname")
                .ok()
                .map(|h| h.trim().to_string())
                .filter(|h| !h.is_empty())
        })
        .or_else(|| env("HOSTNAME"));
    Placement {
        host,
        slurm_job_id: env("SLURM_ARRAY_JOB_ID").or_else(|| env("SLURM_JOB_ID")),
        slurm_array_task_id: env("SLURM_ARRAY_TASK_ID").and_then(|v| v.parse().ok()),
    }
}

/// The walltime deadline (seconds since the epoch): the flag, else `SLURM_JOB_END_TIME`
/// (newer Slurm sets it), else the job's time left as squeue tells it.
fn deadline(args: &WorkerArgs) -> Option<f64> {
    if args.deadline.is_some() {
        return args.deadline;
    }
    if let Some(end) = std::env::var("SLURM_JOB_END_TIME")
        .ok()
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|v| *v > 0.0)
    {
        return Some(end);
    }
    // An array task by its array id and index: `-j` with the array's id alone (which is also
    // the job id of one of its tasks) lists every task of the array.
    let job = match (
        std::env::var("SLURM_ARRAY_JOB_ID"),
        std::env::var("SLURM_ARRAY_TASK_ID"),
    ) {
        (Ok(a), Ok(t)) => format!("{a}_{t}"),
        _ => std::env::var("SLURM_JOB_ID").ok()?,
    };
    let out = std::process::Command::new("squeue")
        .args(["-h", "-j", &job, "-o", "%L"])
        .stdin(std::process::Stdio::null())
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            let left = text.lines().next().and_then(wire::slurm_duration_secs);
            if left.is_none() {
                tracing::info!("squeue gives no time limit ({:?})", text.trim());
            }
            left.map(|l| now() + l)
        }
        Ok(o) => {
            tracing::warn!(
                "squeue -j {job}: {}; running without a deadline",
                String::from_utf8_lossy(&o.stderr).trim()
            );
            None
        }
        Err(e) => {
            tracing::warn!("squeue: {e}; running without a deadline");
            None
        }
    }
}

fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

struct Api {
    client: Client,
    base: String,
    token: Option<String>,
    placement: Placement,
}

impl Api {
    fn post<B: serde::Serialize>(
        &self,
        path: &str,
        body: &B,
    ) -> reqwest::Result<reqwest::blocking::Response> {
        let mut r = self.client.post(format!("{}{path}", self.base)).json(body);
        if let Some(t) = &self.token {
            r = r.bearer_auth(t);
        }
        r.send()
    }
}

/// Runs the worker loop until it is told to stop: idle exit, case cap, or too little
/// walltime left for another case.
pub fn run(args: WorkerArgs) -> anyhow::Result<()> {
    let here = placement();
    let name = args.name.clone().unwrap_or_else(|| {
        let host = here.host.clone().unwrap_or_else(|| "worker".into());
        match (&here.slurm_job_id, here.slurm_array_task_id) {
            (Some(j), Some(t)) => format!("{host}-{j}_{t}"),
            (Some(j), None) => format!("{host}-{j}"),
            _ => format!("{host}-{}", std::process::id()),
        }
    });
    let deadline = deadline(&args);
    if let Some(d) = deadline {
        tracing::info!("walltime: {:.0} s left", d - now());
    }
    // SIGTERM and SIGINT set this flag; the loops below look at it between steps.
    let terminate = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, terminate.clone())
            .context("installing a signal handler")?;
    }
    let api = Api {
        client: Client::builder()
            .timeout(Duration::from_secs(60))
            .build()
            .context("HTTP client")?,
        base: args.api.trim_end_matches('/').to_string(),
        token: args.token.clone().filter(|t| !t.is_empty()),
        placement: here,
    };
    let mut done = 0usize;
    // The longest case this worker ran: it stops before one more would overrun its walltime.
    let mut longest = 0.0f64;
    let mut idle_since = Instant::now();
    loop {
        if terminate.load(Ordering::Relaxed) {
            tracing::info!("stopping: terminated");
            return Ok(());
        }
        if args.max_cases.is_some_and(|m| done >= m) {
            return Ok(());
        }
        let time_left_s = deadline.map(|d| d - now() - args.walltime_margin_secs);
        if let Some(left) = time_left_s {
            if left <= 0.0 || left < longest {
                tracing::info!(
                    "stopping: {left:.0} s of walltime left, a case took {longest:.0} s here"
                );
                return Ok(());
            }
        }
        let lease = match api.post(
            "/v1/worker/lease",
            &LeaseRequest {
                worker: name.clone(),
                job_id: args.job.clone(),
                time_left_s,
                placement: Some(api.placement.clone()),
                simulator_version: Some(hopper::SIMULATOR_VERSION.into()),
            },
        ) {
            Ok(r) if r.status() == StatusCode::NO_CONTENT => {
                if let Some(expected) = r
                    .headers()
                    .get(EXPECTED_CASE_SECS_HEADER)
                    .and_then(|v| v.to_str().ok())
                {
                    tracing::info!(
                        "stopping: {:.0} s of walltime left, the job's cases take {expected} s",
                        time_left_s.unwrap_or(f64::NAN)
                    );
                    return Ok(());
                }
                if r.headers().contains_key(JOB_FINISHED_HEADER) {
                    tracing::info!("stopping: the job has no case left to run");
                    return Ok(());
                }
                None
            }
            Ok(r) if r.status().is_success() => {
                Some(r.json::<LeaseResponse>().context("lease response")?)
            }
            Ok(r)
                if r.status() == StatusCode::UNAUTHORIZED
                    || r.status() == StatusCode::FORBIDDEN =>
            {
                anyhow::bail!("the API refused this worker's token ({})", r.status())
            }
            Ok(r) if r.status() == StatusCode::CONFLICT => {
                // The API runs another simulator version: this worker's results would be
                // another code's answers.
                let body = r.text().unwrap_or_default();
                anyhow::bail!("the API refused this worker: {body}")
            }
            Ok(r) => {
                tracing::warn!("lease: HTTP {}", r.status());
                None
            }
            Err(e) => {
                tracing::warn!("lease: API unreachable: {e}");
                pause(args.poll_secs, &terminate);
                continue;
            }
        };
        match lease {
            None => {
                let idle = idle_since.elapsed().as_secs_f64();
                if args.exit_when_idle || args.idle_secs.is_some_and(|s| idle >= s) {
                    return Ok(());
                }
                pause(args.poll_secs, &terminate);
            }
            Some(l) => {
                let t0 = Instant::now();
                run_one(&api, &args, l, &terminate);
                longest = longest.max(t0.elapsed().as_secs_f64());
                done += 1;
                idle_since = Instant::now();
            }
        }
    }
}

/// Sleeps `secs`, waking early when the worker is terminated.
fn pause(secs: f64, terminate: &AtomicBool) {
    let until = Instant::now() + Duration::from_secs_f64(secs.max(0.0));
    while Instant::now() < until && !terminate.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50).min(until - Instant::now()));
    }
}

fn run_one(api: &Api, args: &WorkerArgs, lease: LeaseResponse, terminate: &Arc<AtomicBool>) {
    let case_id = lease.case_id.clone();
    tracing::info!(case = %case_id, attempt = lease.attempt, "running");
    let progress = Arc::new(Mutex::new((0.0f64, String::from("filling"))));
    let finished = Arc::new(AtomicBool::new(false));
    // Set when the API says the lease is lost or the case's jobs were cancelled.
    let stop = Arc::new(AtomicBool::new(false));
    let hb = {
        let progress = progress.clone();
        let finished = finished.clone();
        let stop = stop.clone();
        let client = api.client.clone();
        let url = format!("{}/v1/worker/cases/{case_id}/heartbeat", api.base);
        let token = api.token.clone();
        let lease_token = lease.lease_token.clone();
        let placement = api.placement.clone();
        let every = Duration::from_secs_f64(lease.heartbeat_secs.max(0.05));
        let terminate = terminate.clone();
        std::thread::spawn(move || {
            let mut last = Instant::now();
            while !finished.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(50));
                if terminate.load(Ordering::Relaxed) {
                    stop.store(true, Ordering::Relaxed);
                }
                if last.elapsed() < every {
                    continue;
                }
                last = Instant::now();
                let (p, phase) = progress
                    .lock()
                    .map(|g| g.clone())
                    .unwrap_or((0.0, String::from("filling")));
                let body = HeartbeatRequest {
                    lease_token: lease_token.clone(),
                    progress: Some(p.clamp(0.0, 1.0)),
                    phase: Some(phase),
                    placement: Some(placement.clone()),
                };
                let mut r = client.post(&url).json(&body);
                if let Some(t) = &token {
                    r = r.bearer_auth(t);
                }
                match r.send().and_then(|r| r.json::<HeartbeatResponse>()) {
                    Ok(h) if h.status != "renewed" => {
                        tracing::warn!("heartbeat: {}; stopping the run", h.status);
                        stop.store(true, Ordering::Relaxed);
                    }
                    Ok(_) => {}
                    Err(e) => tracing::warn!("heartbeat failed: {e}"),
                }
            }
        })
    };
    let body = execute(args, &lease, &progress, &stop);
    finished.store(true, Ordering::Relaxed);
    let _ = hb.join();
    match body {
        Some(mut body) => {
            body.placement = Some(api.placement.clone());
            post_result(api, &case_id, &body)
        }
        None if terminate.load(Ordering::Relaxed) => {
            // Terminated mid-run: hand the lease back so the case is queued now, not after
            // the lease expires, and without spending one of its attempts.
            let released = api.post(
                &format!("/v1/worker/cases/{case_id}/release"),
                &ReleaseRequest {
                    lease_token: lease.lease_token.clone(),
                },
            );
            match released {
                Ok(r) if r.status().is_success() => {
                    tracing::info!(case = %case_id, "terminated: lease released")
                }
                Ok(r) => tracing::warn!(case = %case_id, "release: HTTP {}", r.status()),
                Err(e) => tracing::warn!(case = %case_id, "release: {e}"),
            }
        }
        None => tracing::info!(case = %case_id, "stopped: the lease is no longer ours"),
    }
}

fn failed(lease: &LeaseResponse, kind: &str, error: String, permanent: bool) -> ResultRequest {
    ResultRequest {
        lease_token: lease.lease_token.clone(),
        outcome: "failed".into(),
        result: None,
        profile_csv: None,
        fit: None,
        fit_error: None,
        error_kind: Some(kind.into()),
        error: Some(error),
        permanent,
        placement: None,
    }
}

/// Runs the case and builds the result to post.
fn execute(
    args: &WorkerArgs,
    lease: &LeaseResponse,
    progress: &Arc<Mutex<(f64, String)>>,
    stop: &AtomicBool,
) -> Option<ResultRequest> {
    let spec = &lease.spec;
    let mut cb = |p: &hopper::Progress| {
        if let Ok(mut g) = progress.lock() {
            let phase = serde_json::to_value(p.phase)
                .ok()
                .and_then(|v| v.as_str().map(String::from))
                .unwrap_or_default();
            *g = (p.fraction, phase);
        }
    };
    let opts = RunOptions {
        threads: args.threads.max(1),
        bed_dir: args.bed_dir.clone(),
        progress: Some(&mut cb),
        cancel: Some(stop),
        snapshots: None,
    };
    let result = match hopper::run_case(spec, opts) {
        Ok(r) => r,
        Err(hopper::Error::Cancelled { .. }) => return None,
        Err(hopper::Error::Failed { kind, detail }) => {
            return Some(failed(lease, &kind.to_string(), detail, true));
        }
        Err(e @ hopper::Error::Invalid { .. }) => {
            return Some(failed(lease, "invalid_spec", e.to_string(), true));
        }
        Err(e @ hopper::Error::Dem(_)) => return Some(failed(lease, "dem", e.to_string(), true)),
        Err(e) => return Some(failed(lease, "io", e.to_string(), false)),
    };
    if !result.mass_flow_g_s.is_finite() {
        return Some(failed(
            lease,
            "non_finite",
            format!("mass flow rate is {}", result.mass_flow_g_s),
            true,
        ));
    }
    // The fit takes the profile in memory; the CSV is what is posted and stored.
    let (fit, fit_error) = match calib::fit_run(&result) {
        Ok(f) => (
            Some(Fit {
                a0: f.a0,
                a1: f.a1,
                b0: f.b0,
                b1: f.b1,
            }),
            None,
        ),
        Err(e) => (None, Some(e)),
    };
    let value = match serde_json::to_value(&result) {
        Ok(v) => v,
        Err(e) => return Some(failed(lease, "serialize", e.to_string(), true)),
    };
    Some(ResultRequest {
        lease_token: lease.lease_token.clone(),
        outcome: "done".into(),
        result: Some(value),
        profile_csv: Some(result.profile_csv()),
        fit,
        fit_error,
        error_kind: None,
        error: None,
        permanent: false,
        placement: None,
    })
}

/// Posts a result, retrying while the API is unreachable or failing (up to an hour).
fn post_result(api: &Api, case_id: &str, body: &ResultRequest) {
    let started = Instant::now();
    let mut wait = 0.5f64;
    loop {
        match api.post(&format!("/v1/worker/cases/{case_id}/result"), body) {
            Ok(r) if r.status().is_success() => {
                let status = r
                    .json::<ResultResponse>()
                    .map(|r| r.status)
                    .unwrap_or_default();
                tracing::info!(case = %case_id, %status, "result posted");
                return;
            }
            Ok(r) if r.status().is_client_error() => {
                tracing::error!(case = %case_id, "result refused: HTTP {}: {}", r.status(), r.text().unwrap_or_default());
                return;
            }
            Ok(r) => tracing::warn!(case = %case_id, "result: HTTP {}; retrying", r.status()),
            Err(e) => tracing::warn!(case = %case_id, "result: {e}; retrying"),
        }
        if started.elapsed() > Duration::from_secs(3600) {
            tracing::error!(case = %case_id, "giving up posting the result");
            return;
        }
        std::thread::sleep(Duration::from_secs_f64(wait));
        wait = (wait * 2.0).min(5.0);
    }
}
