//! `hopper fit` and `hopper compare` as a user runs them: the built binary on the reference
//! CSV (JSON and table), and on bad CSVs whose errors must name the line and column.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn hopper(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hopper"))
        .args(args)
        .output()
        .unwrap()
}

/// The shared reference CSV, or the crate's bundled copy written to a temp dir when the
/// shared folder is absent.
fn reference_csv(dir: &tempfile::TempDir) -> PathBuf {
    let shared =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/gs15-d25-smooth.csv");
    if shared.exists() {
        return shared;
    }
    let path = dir.path().join("gs15-d25-smooth.csv");
    std::fs::write(&path, profile::datasets::GS15_D25_SMOOTH).unwrap();
    path
}

fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn stdout_json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn fit_json_on_the_reference_gives_the_published_constants() {
    let dir = tempfile::tempdir().unwrap();
    let csv = reference_csv(&dir);
    let v = stdout_json(&hopper(&["fit", csv.to_str().unwrap(), "--json"]));
    let get = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {v}"));
    assert!((get("a0") / 214.0 - 1.0).abs() < 0.03);
    assert!((get("a1") - 2.4).abs() < get("a1_se"));
    assert!((get("b0") - 0.23).abs() < get("b0_se"));
    assert!((get("b1") - 0.03).abs() < get("b1_se"));
    assert!(get("a0_se") > 0.0 && get("r2_eq42") > 0.99 && get("r2_eq43") > 0.96);
    assert_eq!(v["radii"].as_array().unwrap().len(), 81);
    assert!(v["radii"][0]["r_cm"].is_f64() && v["radii"][0]["vr0_cm_s"].is_f64());
    assert_eq!(v["rough_wall_cut"]["applied"], false);
    assert_eq!(v["rough_wall_cut"]["excluded_bins"], 0);
    let m = v["mass_flow"]["mass_flow_g_s"].as_f64().unwrap();
    assert!((m / 252.0 - 1.0).abs() < 0.01, "{m}");
    assert_eq!(v["mass_flow"]["r_cm"], 8.75);
    assert!(v["vtheta_eq44"]["rmse_cm_s"].is_f64());
}

#[test]
fn fit_table_on_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let csv = reference_csv(&dir);
    let out = hopper(&[
        "fit",
        csv.to_str().unwrap(),
        "--measured-mass-flow-g-s",
        "229",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for part in [
        "a0 = 213.",
        "b0 = 0.22",
        "eq 4.6",
        "ṁc = 25",
        "implied bulk solid fraction",
        "  3.950  10   10",
    ] {
        assert!(text.contains(part), "{part:?} not in:\n{text}");
    }
}

#[test]
fn fit_of_a_bad_csv_names_the_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let bad = write(
        &dir,
        "bad.csv",
        "r_cm,theta_deg,vr_cm_s,vr_se_cm_s\n5,1,40,0.5\n5,10,35,0.5\n5,19,25,-0.5\n",
    );
    let out = hopper(&["fit", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("line 4"), "{err}");
    assert!(
        err.contains("vr_se_cm_s") && err.contains("negative standard error"),
        "{err}"
    );
    assert!(err.contains("bad.csv"), "{err}");

    let bad = write(
        &dir,
        "nan.csv",
        "r_cm,theta_deg,vr_cm_s\n5,1,40\n5,10,NaN\n5,19,25\n",
    );
    let err = String::from_utf8(hopper(&["fit", bad.to_str().unwrap(), "--json"]).stderr).unwrap();
    assert!(err.contains("line 3, column `vr_cm_s`"), "{err}");
}

#[test]
fn compare_json_of_the_reference_with_itself() {
    let dir = tempfile::tempdir().unwrap();
    let csv = reference_csv(&dir);
    let c = csv.to_str().unwrap();
    let v = stdout_json(&hopper(&[
        "compare",
        c,
        c,
        "--json",
        "--r-min-cm",
        "6",
        "--r-max-cm",
        "12",
    ]));
    assert_eq!(v["n_bins"], 300);
    assert_eq!(v["vr_rmse_cm_s"], 0.0);
    assert_eq!(v["constants"]["a0"]["diff"], 0.0);
    assert!(v["r_min_cm"].as_f64().unwrap() >= 6.0);
    assert!(v.get("bins").is_none());
    let out = hopper(&["compare", c, c]);
    assert!(out.status.success());
    assert!(String::from_utf8(out.stdout)
        .unwrap()
        .contains("common bins: 810 at 81 radii"));
}

#[test]
fn compare_of_a_bad_csv_names_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let csv = reference_csv(&dir);
    let bad = write(
        &dir,
        "dup.csv",
        "r_cm,theta_deg,vr_cm_s\n5,1,40\n5,10,35\n5,1,25\n",
    );
    let out = hopper(&["compare", csv.to_str().unwrap(), bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("line 4") && err.contains("duplicate bin"),
        "{err}"
    );
}
