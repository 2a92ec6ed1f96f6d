//! End-to-end tests of the Slurm launcher against a real Slurm: the API on a random port over
//! a SQLite file, its workers submitted with `sbatch` as job arrays of `e2e-worker` (the same
//! code as `hopper worker`), squeue and scancel as they come. `tests/slurm/up.sh` (run by
//! `.ci/run`) brings up a single-node cluster; without one these tests fail, they never skip.
//!
//! Also here, without Slurm: the walltime check of a lease (a worker with less time left
//! than the job's cases take gets none and stops).
#![allow(clippy::unwrap_used)]
// The DEM lock is held on purpose across awaits: it serialises the DEM tests.
#![allow(clippy::await_holding_lock)]

use crate::common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{bed_dir, dem_lock, done, get, start_with_job, wait_job, Started};
use serde_json::{json, Value};

/// Set in the server's environment only; a task that sees it exits with an error.
const LEAK: &str = "HOPPER_E2E_SERVER_SECRET";
const USER: &str = "e2e-user-secret";
const WORKER: &str = "e2e-worker-secret";

/// The default partition of a cluster that answers, or a failure that says why and how to
/// bring the test cluster up.
fn slurm_partition() -> String {
    let fail = |why: String| -> ! {
        panic!(
            "Slurm is not up: {why}. Bring up the single-node test cluster with \
             `bash tests/slurm/up.sh` (what .ci/run does before the tests); the Slurm tests \
             fail rather than skip without it."
        )
    };
    let out = match Command::new("sinfo")
        .args(["-h", "-o", "%P|%a|%T"])
        .stdin(Stdio::null())
        .output()
    {
        Ok(o) => o,
        Err(e) => fail(format!("sinfo cannot run ({e})")),
    };
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        fail(format!(
            "sinfo failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let usable = |l: &&str| {
        l.contains("|up|")
            && ["idle", "mixed", "alloc", "completing"]
                .iter()
                .any(|s| l.contains(s))
    };
    let line = text
        .lines()
        .filter(usable)
        .find(|l| l.contains("*|"))
        .or_else(|| text.lines().find(usable))
        .unwrap_or_else(|| fail(format!("no partition has a usable node: {text:?}")));
    line.split('|')
        .next()
        .unwrap()
        .trim_end_matches('*')
        .to_string()
}

/// Live tasks (array index and state) of a Slurm job, from squeue.
fn squeue_tasks(slurm_job: &str) -> Vec<String> {
    let out = Command::new("squeue")
        .args(["-h", "-r", "-j", slurm_job, "-o", "%K|%T"])
        .stdin(Stdio::null())
        .output()
        .expect("squeue runs");
    // A job that has left slurmctld's memory is "invalid": no tasks.
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::to_string)
        .filter(|l| !l.ends_with("|COMPLETING"))
        .collect()
}

fn slurm_config(dir: &Path, array_size: usize) -> api::SlurmConfig {
    api::SlurmConfig {
        array_size,
        cpus_per_task: 1,
        time: "00:10:00".into(),
        partition: Some(slurm_partition()),
        extra_sbatch: vec!["--comment=hopper-e2e".into()],
        setup: vec![
            "echo \"worker on $(hostname), task ${SLURM_ARRAY_TASK_ID}\"".into(),
            // Tasks get only what a worker needs, not sbatch's whole environment.
            format!(
                "if [ -n \"${{{LEAK}:-}}\" ]; then echo '{LEAK} reached the task' >&2; exit 3; fi"
            ),
        ],
        worker_command: vec![env!("CARGO_BIN_EXE_e2e-worker").into()],
        bed_dir: Some(bed_dir()),
        script_dir: dir.join("slurm"),
        poll_secs: 1.0,
        walltime_margin_secs: 30.0,
        ..Default::default()
    }
}

/// The API with the Slurm launcher (arrays of up to 2 tasks) and tokens, one smoke job
/// submitted over `mu_g`.
async fn slurm_job(lease_secs: f64, mu_g: &[f64]) -> Started {
    // A variable of the server's environment that no worker may see (set once, before the
    // first launcher runs sbatch).
    static ENV: std::sync::Once = std::sync::Once::new();
    ENV.call_once(|| std::env::set_var(LEAK, "server-only"));
    let config = api::Config {
        lease_secs,
        user_token: Some(USER.into()),
        worker_token: Some(WORKER.into()),
        ..Default::default()
    };
    let slurm = |dir: &Path| Some(api::Launcher::Slurm(Box::new(slurm_config(dir, 2))));
    start_with_job(config, slurm, client(), mu_g).await
}

fn client() -> reqwest::Client {
    let mut h = reqwest::header::HeaderMap::new();
    h.insert(
        reqwest::header::AUTHORIZATION,
        format!("Bearer {USER}").parse().unwrap(),
    );
    reqwest::Client::builder()
        .default_headers(h)
        .build()
        .unwrap()
}

/// The Slurm job ids of a job's arrays.
fn array_ids(job: &Value) -> Vec<String> {
    job["slurm_arrays"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|x| x["slurm_job_id"].as_str().unwrap().to_string())
                .collect()
        })
        .unwrap_or_default()
}

/// Waits until squeue has no live task of any of `ids`.
async fn wait_squeue_empty(ids: &[String], secs: u64) {
    let t0 = Instant::now();
    loop {
        let left: Vec<String> = ids.iter().flat_map(|id| squeue_tasks(id)).collect();
        if left.is_empty() {
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(secs),
            "tasks of {ids:?} still queued after {secs} s: {left:?}"
        );
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .unwrap()
        .trim()
        .to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn smoke_job_runs_through_slurm_to_done() {
    slurm_partition();
    let _g = dem_lock();
    let t0 = Instant::now();
    let Started {
        dir,
        server,
        base,
        c,
        id,
        ..
    } = slurm_job(30.0, &[0.10, 0.20]).await;
    let job = wait_job(&c, &base, &id, 400, done).await;
    eprintln!(
        "smoke job through Slurm: done in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    assert_eq!(job["counts"]["done"], 2);
    let arrays = array_ids(&job);
    assert!(!arrays.is_empty(), "no Slurm array recorded: {job}");
    assert_eq!(job["slurm_arrays"][0]["tasks"], 2, "{job}");

    let cases = get(&c, &format!("{base}/v1/jobs/{id}/cases")).await;
    for k in cases["cases"].as_array().unwrap() {
        assert_eq!(k["state"], "done");
        assert_eq!(k["completions"], 1);
        assert_eq!(k["host"], hostname().as_str(), "{k}");
        let sj = k["slurm_job_id"].as_str().unwrap_or_else(|| panic!("{k}"));
        assert!(arrays.iter().any(|a| a == sj), "{sj} not in {arrays:?}");
        let task = k["slurm_array_task_id"]
            .as_i64()
            .unwrap_or_else(|| panic!("{k}"));
        assert!((0..2).contains(&task), "{k}");
        let runs = k["runs"].as_array().unwrap();
        assert_eq!(runs.last().unwrap()["outcome"], "done", "{k}");
        let case = get(
            &c,
            &format!("{base}/v1/cases/{}", k["case_id"].as_str().unwrap()),
        )
        .await;
        assert_eq!(case["slurm_job_id"], sj);
    }
    let ranking = get(&c, &format!("{base}/v1/jobs/{id}/ranking")).await;
    assert_eq!(ranking["complete"], true);

    // The batch script carries the settings; the token travelled in the environment only.
    let scripts: Vec<String> = std::fs::read_dir(dir.path().join("slurm"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "sh"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap())
        .collect();
    assert_eq!(scripts.len(), arrays.len());
    for want in [
        "#SBATCH --array=0-1\n",
        "#SBATCH --cpus-per-task=1\n",
        "#SBATCH --time=00:10:00\n",
        "#SBATCH --partition=",
        "#SBATCH --comment=hopper-e2e\n",
        &format!("--job {id}"),
    ] {
        assert!(
            scripts[0].contains(want),
            "{want:?} missing in\n{}",
            scripts[0]
        );
    }
    assert!(!scripts[0].contains(WORKER), "the token is in the script");
    let logs = std::fs::read_dir(dir.path().join("slurm/logs"))
        .unwrap()
        .count();
    assert!(logs >= 1, "no task log");

    // The job is done: its workers leave the queue and its arrays end.
    wait_squeue_empty(&arrays, 60).await;
    let t1 = Instant::now();
    loop {
        let job = get(&c, &format!("{base}/v1/jobs/{id}")).await;
        if job["slurm_arrays"]
            .as_array()
            .unwrap()
            .iter()
            .all(|a| a["state"] == "ended")
        {
            break;
        }
        assert!(
            t1.elapsed() < Duration::from_secs(30),
            "arrays not ended: {job}"
        );
        tokio::time::sleep(Duration::from_millis(300)).await;
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scancel_of_one_task_mid_case_still_completes_the_job() {
    slurm_partition();
    let _g = dem_lock();
    let t0 = Instant::now();
    // Short leases so that the killed task's case comes back quickly.
    let Started {
        dir: _dir,
        server,
        base,
        c,
        id,
        ..
    } = slurm_job(3.0, &[0.12, 0.18]).await;
    // A case running on a Slurm task that has reported progress.
    let victim = {
        let t = Instant::now();
        loop {
            let cases = get(&c, &format!("{base}/v1/jobs/{id}/cases")).await;
            let hit = cases["cases"].as_array().unwrap().iter().find(|k| {
                k["state"] == "running"
                    && k["progress"].as_f64().unwrap_or(0.0) > 0.0
                    && k["slurm_array_task_id"].is_i64()
            });
            if let Some(k) = hit {
                break k.clone();
            }
            assert!(
                t.elapsed() < Duration::from_secs(120),
                "no case ran: {cases}"
            );
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    };
    let case_id = victim["case_id"].as_str().unwrap().to_string();
    let sj = victim["slurm_job_id"].as_str().unwrap().to_string();
    let task = victim["slurm_array_task_id"].as_i64().unwrap();
    let st = Command::new("scancel")
        .arg(format!("{sj}_{task}"))
        .status()
        .unwrap();
    assert!(st.success(), "scancel {sj}_{task}");
    eprintln!(
        "scancelled task {sj}_{task} running case {case_id} after {:.1} s",
        t0.elapsed().as_secs_f64()
    );

    let job = wait_job(&c, &base, &id, 400, done).await;
    eprintln!(
        "job done {:.1} s after the start",
        t0.elapsed().as_secs_f64()
    );
    assert_eq!(job["counts"]["done"], 2);
    let cases = get(&c, &format!("{base}/v1/jobs/{id}/cases")).await;
    let cases = cases["cases"].as_array().unwrap();
    for k in cases {
        assert_eq!(k["completions"], 1, "each case done exactly once: {k}");
    }
    let again = cases
        .iter()
        .find(|k| k["case_id"] == case_id.as_str())
        .unwrap();
    assert_eq!(again["attempts"], 2, "the killed case ran again: {again}");
    let runs = again["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2, "{again}");
    assert_eq!(runs[0]["slurm_job_id"], sj.as_str());
    assert_eq!(runs[0]["slurm_array_task_id"], task);
    // scancel sends SIGTERM: the worker cancels the case and releases its lease (issue 16),
    // rather than leaving it to expire.
    assert_eq!(runs[0]["outcome"], "released", "{again}");
    assert_eq!(runs[1]["outcome"], "done", "{again}");
    let elsewhere = (
        runs[1]["slurm_job_id"].as_str(),
        runs[1]["slurm_array_task_id"].as_i64(),
    );
    assert_ne!(elsewhere, (Some(sj.as_str()), Some(task)), "{again}");
    assert_eq!(again["slurm_job_id"], runs[1]["slurm_job_id"]);
    let arrays = array_ids(&job);
    eprintln!("arrays of the job: {arrays:?}");
    wait_squeue_empty(&arrays, 60).await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancelling_a_job_scancels_its_arrays() {
    slurm_partition();
    let _g = dem_lock();
    let Started {
        dir: _dir,
        server,
        base,
        c,
        id,
        ..
    } = slurm_job(30.0, &[0.13, 0.17]).await;
    let job = wait_job(&c, &base, &id, 60, |v| !array_ids(v).is_empty()).await;
    let arrays = array_ids(&job);
    assert!(
        arrays.iter().any(|a| !squeue_tasks(a).is_empty()),
        "the array is not in squeue"
    );
    let r = c
        .post(format!("{base}/v1/jobs/{id}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    wait_squeue_empty(&arrays, 30).await;
    let job = wait_job(&c, &base, &id, 30, |v| {
        v["slurm_arrays"]
            .as_array()
            .is_some_and(|a| a.iter().all(|x| x["state"] == "cancelled"))
    })
    .await;
    assert_eq!(job["state"], "cancelled");
    server.shutdown().await;
}

/// A worker with less walltime left than the job's finished cases took gets no lease (a
/// `204` that says why) and stops, leaving the case queued for a worker with more time.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_short_of_walltime_gets_no_case_and_stops() {
    let Started {
        dir: _dir,
        server,
        base,
        c,
        id,
        ..
    } = start_with_job(
        api::Config::default(),
        |_| None,
        reqwest::Client::new(),
        &[0.14, 0.16],
    )
    .await;
    // The first case "ran" for 100 s, on task 3 of Slurm job 77.
    let placement = json!({"host": "node7", "slurm_job_id": "77", "slurm_array_task_id": 3});
    let lease: Value = c
        .post(format!("{base}/v1/worker/lease"))
        .json(&json!({"worker": "w", "job_id": id, "placement": placement}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let r = c
        .post(format!(
            "{base}/v1/worker/cases/{}/result",
            lease["case_id"].as_str().unwrap()
        ))
        .json(
            &json!({"lease_token": lease["lease_token"], "outcome": "done",
                      "result": {"mass_flow_g_s": 200.0, "wall_time_s": 100.0,
                                 "simulator_version": hopper::SIMULATOR_VERSION},
                      "profile_csv": "r_cm,theta_deg,vr_cm_s\n", "placement": placement}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let cases = get(&c, &format!("{base}/v1/jobs/{id}/cases")).await;
    let first = &cases["cases"][0];
    assert_eq!(
        (
            &first["host"],
            &first["slurm_job_id"],
            &first["slurm_array_task_id"]
        ),
        (&json!("node7"), &json!("77"), &json!(3))
    );

    let ask = |left: f64| {
        c.post(format!("{base}/v1/worker/lease"))
            .json(&json!({"worker": "w", "job_id": id, "time_left_s": left}))
            .send()
    };
    let r = ask(50.0).await.unwrap();
    assert_eq!(r.status(), 204);
    assert_eq!(
        r.headers()["hopper-expected-case-secs"].to_str().unwrap(),
        "100.0"
    );
    // A worker process with 50 s left stops at once and leases nothing.
    let deadline = store::now() + 50.0;
    let t0 = Instant::now();
    let st = Command::new(env!("CARGO_BIN_EXE_e2e-worker"))
        .args([
            "--api",
            &base,
            "--job",
            &id,
            "--walltime-margin-secs",
            "0",
            "--deadline",
        ])
        .arg(format!("{deadline}"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    assert!(t0.elapsed() < Duration::from_secs(20));
    let job = get(&c, &format!("{base}/v1/jobs/{id}")).await;
    assert_eq!(job["counts"]["queued"], 1, "{job}");
    // With enough time left the case is leased.
    let r = ask(150.0).await.unwrap();
    assert_eq!(r.status(), 200);
    server.shutdown().await;
}
