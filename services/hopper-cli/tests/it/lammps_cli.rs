//! The cross-code test of `hopper export lammps` (issue 20): the smoke case exported, run by
//! Debian's LAMMPS (`lmp`, installed by `tests/lammps/up.sh`), read back, and compared with
//! `hopper simulate` of the same case: ṁ within 5 %, and the glass-wall field through
//! `hopper compare` over the preset's resolved range (relative RMS printed). Fails loudly
//! when `lmp` is missing. Model extensions LAMMPS has no counterpart for are refused by name.
#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

fn hopper() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hopper"));
    c.env(
        "HOPPER_BED_DIR",
        Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli-beds"),
    );
    c
}

fn ok(o: std::process::Output, what: &str) -> String {
    assert!(
        o.status.success(),
        "{what}: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).to_string()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn the_smoke_case_in_lammps_matches_hopper_simulate() {
    let lmp = Command::new("lmp").arg("-h").output();
    assert!(
        lmp.is_ok_and(|o| o.status.success()),
        "lmp not found: run tests/lammps/up.sh (Debian's lammps and python3-lammps), as .ci/run does"
    );
    let dir = tempfile::tempdir().unwrap();
    let (deck, ours) = (dir.path().join("deck"), dir.path().join("ours"));
    let said = ok(
        hopper()
            .args(["export", "lammps", "--preset", "smoke", "--out"])
            .arg(&deck)
            .output()
            .unwrap(),
        "hopper export lammps",
    );
    assert!(said.contains("lmp -in in.hopper"), "{said}");
    for f in ["in.hopper", "data.hopper", "hopper_lammps.py"] {
        assert!(deck.join(f).is_file(), "{f} not written");
    }
    let t0 = std::time::Instant::now();
    ok(
        Command::new("lmp")
            .args(["-in", "in.hopper", "-screen", "none", "-log", "log.lammps"])
            .current_dir(&deck)
            .output()
            .unwrap(),
        "lmp -in in.hopper",
    );
    let lammps_s = t0.elapsed().as_secs_f64();
    ok(
        hopper()
            .args(["simulate", "--preset", "smoke", "--quiet", "--out"])
            .arg(&ours)
            .output()
            .unwrap(),
        "hopper simulate",
    );
    let (theirs, mine) = (
        json(&deck.join("summary.json")),
        json(&ours.join("result.json")),
    );
    let (m_l, se_l) = (
        theirs["mass_flow_g_s"].as_f64().unwrap(),
        theirs["mass_flow_se_g_s"].as_f64().unwrap(),
    );
    let (m_h, se_h) = (
        mine["mass_flow_g_s"].as_f64().unwrap(),
        mine["mass_flow_se_g_s"].as_f64().unwrap(),
    );
    let rel = (m_h - m_l) / m_l;
    let mut figures = String::new();
    let mut say = |line: String| {
        eprintln!("{line}");
        figures.push_str(&line);
        figures.push('\n');
    };
    say(format!(
        "cross-code (smoke): ṁ hopper {m_h:.2} ± {se_h:.2} g/s, LAMMPS {m_l:.2} ± {se_l:.2} g/s, \
         {:+.2} % ({:.1} combined SE); LAMMPS {lammps_s:.0} s, {} beads recycled ({:.2} extra \
         draws each, {} raised)",
        100.0 * rel,
        (m_h - m_l).abs() / (se_h * se_h + se_l * se_l).sqrt(),
        theirs["recycled"],
        theirs["retries_per_bead"].as_f64().unwrap(),
        theirs["raised"],
    ));
    assert!(rel.abs() < 0.05, "ṁ differs by {:.2} %", 100.0 * rel);
    assert_eq!(
        theirs["atoms_end"], mine["particles"],
        "LAMMPS lost no bead"
    );

    // The field of the glass-wall layers, LAMMPS's as the reference, over the resolved range.
    let (lo, hi) = (
        mine["resolved_r_cm"][0].as_f64().unwrap(),
        mine["resolved_r_cm"][1].as_f64().unwrap(),
    );
    let cmp: serde_json::Value = serde_json::from_str(&ok(
        hopper()
            .arg("compare")
            .arg(deck.join("profile.csv"))
            .arg(ours.join("profile.csv"))
            .args([
                "--json",
                "--bins",
                "--r-min-cm",
                &lo.to_string(),
                "--r-max-cm",
            ])
            .arg(hi.to_string())
            .output()
            .unwrap(),
        "hopper compare",
    ))
    .unwrap();
    let bins = cmp["bins"].as_array().unwrap();
    let rel_rms = (bins
        .iter()
        .map(|b| b["rel_err"].as_f64().unwrap().powi(2))
        .sum::<f64>()
        / bins.len() as f64)
        .sqrt();
    say(format!(
        "cross-code (smoke): v_r over {} bins at r = {lo}–{hi} cm: relative RMS {:.2} %, \
         χ²/dof {:.2}, RMSE {:.3} cm/s",
        bins.len(),
        100.0 * rel_rms,
        cmp["chi2_per_dof"].as_f64().unwrap(),
        cmp["vr_rmse_cm_s"].as_f64().unwrap(),
    ));
    // .ci/run prints this file after the tests (a passing test's output is captured).
    std::fs::write(
        Path::new(env!("CARGO_TARGET_TMPDIR")).join("lammps-cross-code.txt"),
        &figures,
    )
    .unwrap();
    assert!(bins.len() >= 50, "{} common bins", bins.len());
    assert!(rel_rms < 0.05, "v_r relative RMS {:.2} %", 100.0 * rel_rms);
    assert!(cmp["chi2_per_dof"].as_f64().unwrap() < 3.0);
}

#[test]
fn what_lammps_has_no_counterpart_for_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    for (sets, key) in [
        (vec!["surface_energy_j_m2=0.01"], "surface_energy_j_m2"),
        (
            vec!["mu_r=0.1", "rolling_model=constant_torque"],
            "rolling_model",
        ),
    ] {
        let mut c = hopper();
        c.args(["export", "lammps", "--preset", "smoke", "--out"])
            .arg(dir.path().join(key));
        for s in &sets {
            c.args(["--set", s]);
        }
        let o = c.output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{sets:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(key), "{sets:?}: {err}");
        assert!(!dir.path().join(key).join("in.hopper").exists());
    }
}
