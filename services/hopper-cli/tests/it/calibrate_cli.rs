//! `hopper calibrate` as a CI pipeline uses it: `--json` ranking, exit codes, and the
//! `--max-flow-error` check, on a one-case smoke grid with real worker processes.
#![allow(clippy::unwrap_used)]

use std::process::Command;

fn calibrate(db: &std::path::Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hopper"))
        .env(
            "HOPPER_BED_DIR",
            std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli-beds"),
        )
        .args([
            "calibrate",
            "--preset",
            "smoke",
            "--grid",
            "mu_g=0.1;mu_p=0.4;mu_w=0.4",
        ])
        .args([
            "--set",
            "warmup_s=0.1",
            "--set",
            "measure_s=0.1",
            "--json",
            "--quiet",
            "--db",
        ])
        .arg(db)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn calibrate_json_and_exit_codes() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("hopper.db");
    let o = calibrate(&db, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["state"], "done");
    let best = &doc["ranking"]["entries"][0];
    assert_eq!(best["rank"], 1);
    assert_eq!(best["mu_g"], 0.1);
    assert!(best["mass_flow_g_s"].as_f64().unwrap() > 10.0);
    for k in ["a0", "a1", "b0", "b1"] {
        assert!(
            best[k].as_f64().is_some_and(f64::is_finite),
            "{k}: {}",
            best[k]
        );
    }
    // The same job again reuses the finished case; the smoke hopper's ṁ is far from the
    // measured 229 g/s, so a 1 % flow check fails the run with exit code 1.
    let o = calibrate(&db, &["--max-flow-error", "1"]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("misses the measured"));
    // Bad input: exit code 2 and the field named.
    let o = Command::new(env!("CARGO_BIN_EXE_hopper"))
        .args([
            "calibrate",
            "--preset",
            "smoke",
            "--grid",
            "mu_g=-1",
            "--json",
            "--quiet",
            "--db",
        ])
        .arg(&db)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("grid.mu_g"));
}
