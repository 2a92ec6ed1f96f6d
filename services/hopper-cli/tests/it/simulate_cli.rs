//! `hopper simulate CASE --out DIR` end to end on the smoke preset, and its input errors.
#![allow(clippy::unwrap_used)]

use std::process::Command;

fn hopper() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hopper"));
    c.env(
        "HOPPER_BED_DIR",
        std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli-beds"),
    );
    c
}

#[test]
fn simulate_writes_result_profile_and_massflow() {
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("case.toml");
    std::fs::write(
        &case,
        "preset = \"smoke\"\nmu_g = 0.2\nwarmup_s = 0.1\nmeasure_s = 0.1\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = hopper()
        .args([
            "simulate",
            case.to_str().unwrap(),
            "--set",
            "mu_w=0.5",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    for key in [
        "mass_flow_g_s",
        "mass_flow_se_g_s",
        "max_overlap_over_d",
        "particles",
        "steps",
        "particle_steps_per_s",
    ] {
        assert!(r[key].is_number(), "result.json lacks {key}");
    }
    assert_eq!(r["spec"]["mu_g"], 0.2);
    assert_eq!(r["spec"]["mu_w"], 0.5);
    assert_eq!(r["steps"], 20_000);
    assert!(r["mass_flow_g_s"].as_f64().unwrap() > 10.0);
    let profile = std::fs::read_to_string(out.join("profile.csv")).unwrap();
    assert!(profile.starts_with("r_cm,theta_deg,vr_cm_s,vr_se_cm_s,vtheta_cm_s,vtheta_se_cm_s"));
    assert!(profile.lines().count() > 50);
    let mf = std::fs::read_to_string(out.join("massflow.csv")).unwrap();
    assert!(mf.starts_with("t_s,mass_flow_g_s"));
    assert!(mf.lines().count() >= 19);
}

#[test]
fn simulate_rejects_bad_parameters_by_name() {
    let dir = tempfile::tempdir().unwrap();
    for (args, want) in [
        (vec!["--preset", "smoke", "--set", "mu_p=-1"], "mu_p:"),
        (
            vec!["--preset", "smoke", "--set", "rho_kg_m3=0"],
            "rho_kg_m3:",
        ),
        (vec!["--preset", "smoke", "--set", "dt_s=0.001"], "dt_s:"),
        (vec!["--preset", "smoke", "--set", "d0_cm=30"], "d0_cm:"),
        (vec!["--preset", "smoke", "--set", "colour=red"], "colour:"),
        (vec!["--preset", "smoke", "--set", "mu_g"], "KEY=VALUE"),
        (vec!["--preset", "galactic"], "preset:"),
    ] {
        let o = hopper()
            .arg("simulate")
            .args(&args)
            .arg("--out")
            .arg(dir.path())
            .output()
            .unwrap();
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
    }
}
