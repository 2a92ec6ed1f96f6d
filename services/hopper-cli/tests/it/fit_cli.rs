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
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("compared bins: 810 at 81 radii"), "{text}");
    assert!(
        text.contains("810 used (810 same as the model's, 0 re-binned from it, 0 interpolated)"),
        "{text}"
    );
}

/// A field on another grid (the reference shifted by half a bin in r) and a Cartesian PIV
/// field: `compare` evaluates the model on the measured bins, `fit` reads the Cartesian file
/// with `--orifice-cm` and says what it did.
#[test]
fn compare_on_an_offset_grid_and_fit_a_cartesian_field() {
    let dir = tempfile::tempdir().unwrap();
    let csv = reference_csv(&dir);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut shifted = String::from("r_cm,theta_deg,vr_cm_s,vr_se_cm_s\n");
    for l in text.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let r: f64 = f[0].parse().unwrap();
        shifted.push_str(&format!("{},{},{},{}\n", r + 0.1, f[1], f[2], f[3]));
    }
    let off = write(&dir, "offset.csv", &shifted);
    let out = hopper(&["compare", off.to_str().unwrap(), csv.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("interpolated)"), "{text}");
    assert!(!text.contains(" 0 interpolated"), "{text}");

    // A small Cartesian field of eq 4.1 with the paper's constants: v = −v_r e_r.
    let y_apex = -1.25 / 20f64.to_radians().tan();
    let mut cart = String::from("x_cm,y_cm,vx_cm_s,vy_cm_s,vx_se_cm_s,vy_se_cm_s\n");
    for i in -12..=12 {
        for j in 2..40 {
            let (x, y) = (i as f64 * 0.2, j as f64 * 0.2);
            let (r, t) = (x.hypot(y - y_apex), x.abs().atan2(y - y_apex));
            if t.to_degrees() > 19.0 || r < 3.6 {
                continue;
            }
            let c = profile::datasets::GS15_D25_PUBLISHED_FIT;
            let v = c.vr_cm_s(r, t.to_degrees(), 20.0);
            let (ex, ey) = (x / r, (y - y_apex) / r);
            cart.push_str(&format!("{x},{y},{},{},0.2,0.2\n", -v * ex, -v * ey));
        }
    }
    let cf = write(&dir, "piv.csv", &cart);
    let out = hopper(&["fit", cf.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--orifice-cm"));
    let out = hopper(&["fit", cf.to_str().unwrap(), "--orifice-cm", "2.5"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("Cartesian field"));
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
