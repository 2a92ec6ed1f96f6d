//! Helpers shared by the end-to-end test files: the API on port 0, worker processes that
//! are killed when the test ends, the smoke job, HTTP polling.
#![allow(dead_code)]
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

/// Every test that runs the DEM holds this lock: the end-to-end tests are one binary, and two
/// DEM jobs at once on two cores would slow each other past the timings the chaos and
/// lifecycle tests rely on. Tests without DEM run beside them.
static DEM_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub fn dem_lock() -> std::sync::MutexGuard<'static, ()> {
    DEM_LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Beds settle once per test run and are shared by every test.
pub fn bed_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("e2e-beds")
}

/// The real server on `db`, on any free loopback port, without workers (the tests start
/// their own).
pub async fn spawn_app(db: &Path, config: api::Config) -> api::Server {
    spawn_app_with(db, "127.0.0.1:0", config, None).await
}

/// The real server on `db` at `addr` (port 0: any free one) with `launcher`'s workers: the
/// one way every end-to-end test starts the API.
pub async fn spawn_app_with(
    db: &Path,
    addr: &str,
    config: api::Config,
    launcher: Option<api::Launcher>,
) -> api::Server {
    let addr: std::net::SocketAddr = addr.parse().expect("an address");
    api::start(db, addr, config, launcher)
        .await
        .expect("server starts")
}

pub fn spawn_worker(url: &str) -> Child {
    spawn_worker_with(url, 2, None)
}

/// A worker with `threads` per case and, optionally, a name of its own.
pub fn spawn_worker_with(url: &str, threads: usize, name: Option<&str>) -> Child {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_e2e-worker"));
    cmd.args([
        "--api",
        url,
        "--threads",
        &threads.to_string(),
        "--poll-secs",
        "0.2",
    ]);
    if let Some(n) = name {
        cmd.args(["--name", n]);
    }
    cmd.arg("--bed-dir")
        .arg(bed_dir())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .expect("worker starts")
}

pub struct Reaper(pub Vec<Child>);
impl Drop for Reaper {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The smallest job of the issue, with a short warm-up and measurement.
pub fn smoke_job(mu_g: &[f64]) -> Value {
    json!({"preset": "smoke",
           "grid": {"mu_g": mu_g, "mu_p": [0.4], "mu_w": [0.4]},
           "overrides": {"warmup_s": 0.15, "measure_s": 0.2},
           "measured": {"dataset": "gs15-d25-smooth", "mass_flow_g_s": 229}})
}

pub async fn get(c: &reqwest::Client, url: &str) -> Value {
    let r = c.get(url).send().await.expect("GET");
    assert!(r.status().is_success(), "GET {url}: {}", r.status());
    r.json().await.expect("json")
}

/// POSTs `body` as JSON to `url`; the answer's JSON, whatever its status.
pub async fn post_json(c: &reqwest::Client, url: &str, body: &Value) -> Value {
    c.post(url)
        .json(body)
        .send()
        .await
        .expect("POST")
        .json()
        .await
        .expect("json")
}

pub async fn post_job(c: &reqwest::Client, base: &str, job: &Value) -> Value {
    let r = c
        .post(format!("{base}/v1/jobs"))
        .json(job)
        .send()
        .await
        .expect("POST");
    assert_eq!(r.status(), 201);
    r.json().await.expect("json")
}

/// An API on port 0 over a fresh SQLite file, with one smoke job submitted.
pub struct Started {
    pub dir: tempfile::TempDir,
    pub server: api::Server,
    pub base: String,
    pub c: reqwest::Client,
    /// The answer to `POST /v1/jobs`, and the job's id.
    pub sub: Value,
    pub id: String,
}

/// Starts the API with `config` and the launcher `launcher` makes for the test's folder,
/// and submits the smoke job over `mu_g` with client `c`.
pub async fn start_with_job(
    config: api::Config,
    launcher: impl FnOnce(&Path) -> Option<api::Launcher>,
    c: reqwest::Client,
    mu_g: &[f64],
) -> Started {
    let dir = tempfile::tempdir().unwrap();
    let launcher = launcher(dir.path());
    let server = spawn_app_with(
        &dir.path().join("hopper.db"),
        "127.0.0.1:0",
        config,
        launcher,
    )
    .await;
    let base = server.url();
    let sub = post_job(&c, &base, &smoke_job(mu_g)).await;
    let id = sub["id"].as_str().unwrap().to_string();
    Started {
        dir,
        server,
        base,
        c,
        sub,
        id,
    }
}

/// Polls the job until `pred` holds.
pub async fn wait_job(
    c: &reqwest::Client,
    base: &str,
    id: &str,
    secs: u64,
    pred: impl Fn(&Value) -> bool,
) -> Value {
    let t0 = Instant::now();
    loop {
        if let Ok(r) = c.get(format!("{base}/v1/jobs/{id}")).send().await {
            if let Ok(v) = r.json::<Value>().await {
                if pred(&v) {
                    return v;
                }
                assert!(
                    t0.elapsed() < Duration::from_secs(secs),
                    "timed out; job is {v}"
                );
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(secs),
            "timed out waiting for job {id}"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

pub fn done(v: &Value) -> bool {
    v["state"] == "done"
}

/// A diagnosis's candidates, one line each, for assertion messages and the test log.
pub fn candidates_table(d: &Value) -> String {
    d["candidates"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|c| {
            format!(
                "{} Δχ²={:.1} ΔBIC={:.1} p={:.2e} est={:.4} sig={}",
                c["effect"],
                c["delta_chi2"].as_f64().unwrap_or(f64::NAN),
                c["delta_bic"].as_f64().unwrap_or(f64::NAN),
                c["p_value_adjusted"].as_f64().unwrap_or(f64::NAN),
                c["estimate"].as_f64().unwrap_or(f64::NAN),
                c["significant"]
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}
