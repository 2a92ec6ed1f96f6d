//! `hopper report`: from a running API and from its database file (read-only, while the API
//! runs), the same self-contained HTML with every figure valid and the tables; a missing job
//! or database is exit code 2. Results come from a stand-in worker, so no DEM runs here.
#![allow(clippy::unwrap_used)]

use std::process::Command;

use testkit::{check, svgs_in};

fn report(args: &[&str], out: &std::path::Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hopper"))
        .env_remove("HOPPER_API")
        .arg("report")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// The report without the line that says when it was made.
fn undated(html: &str) -> String {
    html.lines()
        .filter(|l| !l.contains("Generated"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn report_from_the_api_and_from_the_database() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("hopper.db");
    let (_serve, base) = crate::common::serve(&db, 0);

    let job = serde_json::json!({"preset": "quick",
        "grid": {"mu_g": [0.10, 0.15], "mu_p": [0.4], "mu_w": [0.4]},
        "measured": {"dataset": "gs15-d25-smooth", "mass_flow_g_s": 229}});
    let sub: serde_json::Value = reqwest::blocking::Client::new()
        .post(format!("{base}/v1/jobs"))
        .json(&job)
        .send()
        .unwrap()
        .json()
        .unwrap();
    let id = sub["id"].as_str().unwrap().to_string();
    let cases = e2e::post_fake_results(&base, None, |k| 1.0 + 0.05 * k as f64, |_| 231.0).unwrap();
    assert_eq!(cases.len(), 2);

    let from_api = dir.path().join("api");
    let o = report(&[&id, "--api", &base], &from_api);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(from_api.join("report.html")).unwrap();
    let svgs = svgs_in(&html);
    assert_eq!(
        svgs.len(),
        report::JOB_FIGURES.len() + report::CASE_FIGURES.len()
    );
    for s in &svgs {
        check(s).unwrap();
    }
    // The fits table: the measured field and both cases, each with its a0.
    let fits = &html[html.find("id=\"fits\"").unwrap()..];
    assert_eq!(
        fits[..fits.find("</table>").unwrap()]
            .matches("<tr>")
            .count(),
        4
    );
    assert!(html.contains(&format!("job {id}")));

    let from_db = dir.path().join("db");
    let o = report(&[&id, "--db", db.to_str().unwrap()], &from_db);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html_db = std::fs::read_to_string(from_db.join("report.html")).unwrap();
    assert_eq!(
        undated(&html_db),
        undated(&html),
        "the same report either way"
    );

    let o = report(&["nope", "--db", db.to_str().unwrap()], &from_db);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("job nope"));
    let o = report(&[&id, "--db", "/nonexistent/hopper.db"], &from_db);
    assert_eq!(o.status.code(), Some(2));
    let o = report(&[&id], &from_db);
    assert_eq!(o.status.code(), Some(2), "neither --api nor --db");
}
