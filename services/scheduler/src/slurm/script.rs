//! What the launcher says to Slurm and reads back: the batch script of a job's array, its job
//! name, and the live tasks in squeue's output.

use std::collections::{HashMap, HashSet};
use std::net::SocketAddr;

use super::config::SlurmConfig;

/// The URL of a bound address as another machine would reach it.
pub fn reachable_url(addr: SocketAddr) -> String {
    if addr.ip().is_unspecified() {
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .ok()
            .map(|h| h.trim().to_string())
            .filter(|h| !h.is_empty())
            .unwrap_or_else(|| "localhost".into());
        format!("http://{host}:{}", addr.port())
    } else {
        format!("http://{addr}")
    }
}

/// Quotes a word for a POSIX shell.
fn sh_quote(s: &str) -> String {
    if !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-_./:=@,+".contains(&b))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// What a batch script needs besides the settings.
pub struct ScriptParams<'a> {
    pub job_id: &'a str,
    pub tasks: usize,
    pub api_url: &'a str,
    pub worker_command: &'a [String],
    pub lease_secs: f64,
}

/// The batch script of one array of workers for a job. The token is not in it: it travels
/// in sbatch's environment (exported to the tasks by name), out of the script and of `ps`.
pub fn batch_script(cfg: &SlurmConfig, p: &ScriptParams<'_>) -> String {
    let name = job_name(p.job_id);
    let logs = cfg.script_dir.join("logs");
    let mut s = String::from("#!/bin/bash\n");
    let mut directive = |line: String| {
        s.push_str("#SBATCH ");
        s.push_str(&line);
        s.push('\n');
    };
    directive(format!("--job-name={name}"));
    directive(format!("--array=0-{}", p.tasks.saturating_sub(1)));
    directive("--ntasks=1".into());
    directive(format!("--cpus-per-task={}", cfg.cpus_per_task));
    directive(format!("--time={}", cfg.time.trim()));
    if let Some(part) = &cfg.partition {
        directive(format!("--partition={part}"));
    }
    if let Some(acct) = &cfg.account {
        directive(format!("--account={acct}"));
    }
    directive(format!("--output={}/%x-%A_%a.out", logs.display()));
    directive(format!("--chdir={}", cfg.script_dir.display()));
    for line in &cfg.extra_sbatch {
        let line = line.trim();
        match line.strip_prefix("#SBATCH") {
            Some(rest) => directive(rest.trim().to_string()),
            None => directive(line.to_string()),
        }
    }
    s.push_str(&format!(
        "# hopper-calib job {}: workers that lease its cases until none remain.\n",
        p.job_id
    ));
    s.push_str("set -e\nexport RUST_LOG=\"${RUST_LOG:-info}\" NO_COLOR=1\n");
    for line in &cfg.setup {
        s.push_str(line);
        s.push('\n');
    }
    let mut cmd: Vec<String> = p.worker_command.iter().map(|w| sh_quote(w)).collect();
    let poll = (p.lease_secs / 3.0).clamp(0.2, 5.0);
    for (k, v) in [
        ("--api", p.api_url.to_string()),
        ("--job", p.job_id.to_string()),
        ("--idle-secs", format!("{}", cfg.idle_secs(p.lease_secs))),
        ("--poll-secs", format!("{poll:.2}")),
        (
            "--walltime-margin-secs",
            format!("{}", cfg.walltime_margin_secs),
        ),
    ] {
        cmd.push(k.into());
        cmd.push(sh_quote(&v));
    }
    cmd.push("--threads".into());
    cmd.push(format!(
        "\"${{SLURM_CPUS_PER_TASK:-{}}}\"",
        cfg.cpus_per_task
    ));
    if let Some(b) = &cfg.bed_dir {
        cmd.push("--bed-dir".into());
        cmd.push(sh_quote(&b.display().to_string()));
    }
    s.push_str("exec ");
    s.push_str(&cmd.join(" "));
    s.push('\n');
    s
}

/// The Slurm job name of a job's arrays (squeue shows it).
pub fn job_name(job_id: &str) -> String {
    format!("hopper-{}", job_id.chars().take(12).collect::<String>())
}

/// Squeue states of a task that is, or will be, a worker.
const LIVE_STATES: [&str; 8] = [
    "PENDING",
    "RUNNING",
    "CONFIGURING",
    "SUSPENDED",
    "REQUEUED",
    "REQUEUE_HOLD",
    "REQUEUE_FED",
    "RESIZING",
];

/// Live tasks per Slurm job id (the array's): `%F|%K|%T` lines of `squeue -r`.
pub fn parse_squeue(text: &str) -> HashMap<String, HashSet<Option<i64>>> {
    let mut live: HashMap<String, HashSet<Option<i64>>> = HashMap::new();
    for line in text.lines() {
        let mut f = line.trim().split('|');
        let (Some(job), Some(task), Some(st)) = (f.next(), f.next(), f.next()) else {
            continue;
        };
        if job.is_empty() || !LIVE_STATES.contains(&st.trim()) {
            continue;
        }
        live.entry(job.trim().to_string())
            .or_default()
            .insert(task.trim().parse().ok());
    }
    live
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squeue_lines_count_live_tasks_only() {
        let live = parse_squeue("7|2|PENDING\n7|0|RUNNING\n7|1|COMPLETING\n8|N/A|PENDING\nbad\n");
        assert_eq!(live["7"], HashSet::from([Some(0), Some(2)]));
        assert_eq!(live["8"], HashSet::from([None]));
    }

    #[test]
    fn script_has_the_settings_and_no_token() {
        let cfg = SlurmConfig {
            partition: Some("debug".into()),
            account: Some("proj1".into()),
            extra_sbatch: vec!["--mem=2G".into(), "#SBATCH --qos=long".into()],
            setup: vec!["module load gcc".into()],
            bed_dir: Some("/shared/beds".into()),
            script_dir: "/shared/slurm".into(),
            ..Default::default()
        };
        let cmd = vec!["/opt/hopper".to_string(), "worker".to_string()];
        let s = batch_script(
            &cfg,
            &ScriptParams {
                job_id: "0123456789abcdef",
                tasks: 3,
                api_url: "http://head:8080",
                worker_command: &cmd,
                lease_secs: 30.0,
            },
        );
        for want in [
            "#SBATCH --job-name=hopper-0123456789ab\n",
            "#SBATCH --array=0-2\n",
            "#SBATCH --cpus-per-task=1\n",
            "#SBATCH --time=01:00:00\n",
            "#SBATCH --partition=debug\n",
            "#SBATCH --account=proj1\n",
            "#SBATCH --mem=2G\n",
            "#SBATCH --qos=long\n",
            "#SBATCH --output=/shared/slurm/logs/%x-%A_%a.out\n",
            "module load gcc\n",
            "exec /opt/hopper worker --api http://head:8080 --job 0123456789abcdef",
            "--threads \"${SLURM_CPUS_PER_TASK:-1}\" --bed-dir /shared/beds\n",
        ] {
            assert!(s.contains(want), "{want:?} missing in\n{s}");
        }
        assert!(!s.to_lowercase().contains("token"), "{s}");
        // Every directive comes before the first command.
        let first_cmd = s.find("set -e").unwrap_or(0);
        assert!(s.rfind("#SBATCH").unwrap_or(0) < first_cmd);
    }

    #[test]
    fn quoting() {
        assert_eq!(sh_quote("/a/b-c_d.e"), "/a/b-c_d.e");
        assert_eq!(sh_quote("a b"), "'a b'");
        assert_eq!(sh_quote("it's"), "'it'\\''s'");
        assert_eq!(sh_quote(""), "''");
    }
}
