//! Reading and writing the profile CSV: the reference file, round trips, extra columns, and
//! every kind of bad input with the line and column its message names.
#![allow(clippy::unwrap_used)]

use crate::common;

use profile::{Bin, Profile, ProfileError};

const HEADER: &str = "r_cm,theta_deg,vr_cm_s,vr_se_cm_s";

/// A valid three-angle radius, lines 2–4 after the header.
fn rows() -> Vec<String> {
    vec![
        "5.0,1.0,40.0,0.5".into(),
        "5.0,10.0,35.0,0.5".into(),
        "5.0,19.0,25.0,0.5".into(),
    ]
}

fn csv(header: &str, rows: &[String]) -> String {
    let mut s = String::from(header);
    s.push('\n');
    for r in rows {
        s.push_str(r);
        s.push('\n');
    }
    s
}

/// Parses `rows` with row `i` (0-based: line i + 2) replaced, and returns the error.
fn err_with(i: usize, row: &str) -> ProfileError {
    let mut r = rows();
    r[i] = row.into();
    Profile::from_csv_str(&csv(HEADER, &r), 20.0).unwrap_err()
}

fn assert_msg(err: &ProfileError, line: usize, parts: &[&str]) {
    let msg = err.to_string();
    assert!(msg.starts_with(&format!("line {line}")), "{msg}");
    assert_eq!(err.line(), Some(line), "{msg}");
    for p in parts {
        assert!(msg.contains(p), "{msg:?} lacks {p:?}");
    }
}

#[test]
fn reads_the_bundled_reference() {
    let p = profile::datasets::gs15_d25_smooth().unwrap();
    assert_eq!(p.len(), 810);
    assert_eq!(p.radii().len(), 81);
    assert!(p.has_vr_se() && p.has_vtheta());
    let first = p.bins()[0];
    assert_eq!(first.r_cm, 3.95);
    assert_eq!(first.theta_deg, 1.0);
    assert_eq!(first.vr_cm_s, 55.088);
    assert_eq!(first.vr_se_cm_s, Some(0.848));
    assert_eq!(first.vtheta_cm_s, Some(0.0331));
    assert_eq!(first.vtheta_se_cm_s, Some(0.03));
}

#[test]
fn bundled_copy_equals_shared_reference() {
    let path = common::shared_reference_path();
    match std::fs::read_to_string(&path) {
        Ok(shared) => assert_eq!(shared, profile::datasets::GS15_D25_SMOOTH),
        Err(_) => eprintln!("{} not present; skipping", path.display()),
    }
    assert!(profile::datasets::GS15_D25_SMOOTH_PROVENANCE.contains("Reconstructed"));
}

#[test]
fn from_csv_path_reads_and_names_missing_files() {
    let path = common::shared_reference_path();
    if path.exists() {
        let p = Profile::from_csv_path(&path, 20.0).unwrap();
        assert_eq!(p, profile::datasets::gs15_d25_smooth().unwrap());
    }
    let err = Profile::from_csv_path("/nonexistent/profile.csv", 20.0).unwrap_err();
    assert!(matches!(err, ProfileError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/profile.csv"));
}

#[test]
fn csv_round_trip_keeps_every_value() {
    let p = profile::datasets::gs15_d25_smooth().unwrap();
    let text = p.to_csv_string();
    assert!(text.starts_with("r_cm,theta_deg,vr_cm_s,vr_se_cm_s,vtheta_cm_s,vtheta_se_cm_s\n"));
    assert_eq!(Profile::from_csv_str(&text, 20.0).unwrap(), p);

    // DEM-style extras and missing optional values survive too.
    let mut bins = vec![
        Bin::new(4.0, 1.0, 30.123456789),
        Bin::new(4.0, 9.0, 25.0),
        Bin::new(4.0, 19.0, 10.0),
    ];
    bins[0].phi = Some(0.61);
    bins[1].count = Some(1234);
    bins[2] = bins[2].with_vtheta(0.5, Some(0.01));
    let p = Profile::new(bins, 20.0).unwrap();
    let text = p.to_csv_string();
    assert_eq!(
        text.lines().next().unwrap(),
        "r_cm,theta_deg,vr_cm_s,vtheta_cm_s,vtheta_se_cm_s,phi,count"
    );
    assert_eq!(Profile::from_csv_str(&text, 20.0).unwrap(), p);
}

#[test]
fn accepts_extra_columns_in_any_order_and_optional_columns_absent() {
    let text = "frame,vr_cm_s,note,theta_deg,r_cm\n1,40,a,1,5\n2,35,b,10,5\n3,25,c,19,5\n";
    let p = Profile::from_csv_str(text, 20.0).unwrap();
    assert_eq!(p.len(), 3);
    assert_eq!(p.bins()[1], Bin::new(5.0, 10.0, 35.0));
    assert!(!p.has_vr_se());
}

#[test]
fn skips_blank_and_comment_lines_but_counts_them() {
    let text = "# measured 2024\nr_cm,theta_deg,vr_cm_s\n\n5,1,40\n5,10,35\n5,19,abc\n";
    let err = Profile::from_csv_str(text, 20.0).unwrap_err();
    assert_msg(&err, 6, &["`vr_cm_s`", "not a number", "abc"]);
}

#[test]
fn theta_range_uses_the_given_theta_w() {
    let text = csv(
        "r_cm,theta_deg,vr_cm_s",
        &["5,1,40".into(), "5,13,35".into(), "5,25,25".into()],
    );
    assert!(Profile::from_csv_str(&text, 20.0).is_err());
    assert_eq!(
        Profile::from_csv_str(&text, 30.0).unwrap().theta_w_deg,
        30.0
    );
    assert!(matches!(
        Profile::from_csv_str(&text, 0.0),
        Err(ProfileError::InvalidThetaW(_))
    ));
}

#[test]
fn error_missing_header() {
    let err = Profile::from_csv_str(&csv("5.0,1.0,40.0,0.5", &rows()), 20.0).unwrap_err();
    assert!(matches!(err, ProfileError::MissingHeader { .. }));
    assert_msg(&err, 1, &["missing header", "looks like data"]);
    let err = Profile::from_csv_str("", 20.0).unwrap_err();
    assert_msg(&err, 1, &["missing header", "empty"]);
}

#[test]
fn error_missing_column() {
    let text = csv("r_cm,vr_cm_s,vr_se_cm_s", &["5,40,0.5".into()]);
    let err = Profile::from_csv_str(&text, 20.0).unwrap_err();
    assert_msg(&err, 1, &["missing column `theta_deg`"]);
    assert_eq!(err.column(), Some("theta_deg"));
}

#[test]
fn error_duplicate_column() {
    let text = csv("r_cm,theta_deg,vr_cm_s,r_cm", &["5,1,40,5".into()]);
    let err = Profile::from_csv_str(&text, 20.0).unwrap_err();
    assert_msg(&err, 1, &["`r_cm`", "twice"]);
}

#[test]
fn error_wrong_field_count() {
    let err = err_with(1, "5.0,10.0,35.0");
    assert_msg(&err, 3, &["expected 4 fields", "found 3"]);
}

#[test]
fn error_missing_value() {
    let err = err_with(2, "5.0,,25.0,0.5");
    assert_msg(&err, 4, &["column `theta_deg`", "missing value"]);
}

#[test]
fn error_non_numeric() {
    let err = err_with(1, "5.0,10.0,fast,0.5");
    assert_msg(&err, 3, &["column `vr_cm_s`", "not a number", "\"fast\""]);
    assert_eq!(err.column(), Some("vr_cm_s"));
}

#[test]
fn error_non_finite() {
    for bad in ["NaN", "inf", "-inf"] {
        let err = err_with(0, &format!("5.0,1.0,{bad},0.5"));
        assert_msg(&err, 2, &["column `vr_cm_s`", "not finite"]);
    }
    let err = err_with(2, "5.0,19.0,25.0,NaN");
    assert_msg(&err, 4, &["column `vr_se_cm_s`", "not finite"]);
}

#[test]
fn error_theta_outside_range() {
    let err = err_with(2, "5.0,20.5,25.0,0.5");
    assert_msg(&err, 4, &["column `theta_deg`", "outside [0, 20]"]);
    let err = err_with(0, "5.0,-1.0,40.0,0.5");
    assert_msg(&err, 2, &["column `theta_deg`", "-1", "outside"]);
    // θ = 0 and θ = θw are allowed.
    let mut r = rows();
    r[0] = "5.0,0.0,40.0,0.5".into();
    r[2] = "5.0,20.0,25.0,0.5".into();
    assert!(Profile::from_csv_str(&csv(HEADER, &r), 20.0).is_ok());
}

#[test]
fn error_non_positive_radius() {
    let err = err_with(1, "0.0,10.0,35.0,0.5");
    assert_msg(&err, 3, &["column `r_cm`", "must be > 0"]);
    let err = err_with(1, "-2.0,10.0,35.0,0.5");
    assert_msg(&err, 3, &["column `r_cm`", "-2"]);
}

#[test]
fn error_negative_standard_error() {
    let err = err_with(1, "5.0,10.0,35.0,-0.5");
    assert_msg(&err, 3, &["column `vr_se_cm_s`", "negative standard error"]);
    let text = "r_cm,theta_deg,vr_cm_s,vtheta_cm_s,vtheta_se_cm_s\n5,1,40,0.1,0.01\n5,10,35,0.2,-0.01\n5,19,25,0.1,0.01\n";
    let err = Profile::from_csv_str(text, 20.0).unwrap_err();
    assert_msg(
        &err,
        3,
        &["column `vtheta_se_cm_s`", "negative standard error"],
    );
}

#[test]
fn error_zero_standard_error() {
    let err = err_with(2, "5.0,19.0,25.0,0");
    assert_msg(&err, 4, &["column `vr_se_cm_s`", "zero standard error"]);
}

#[test]
fn error_duplicate_bin() {
    let mut r = rows();
    r.push("5.00,10.0,36.0,0.5".into());
    let err = Profile::from_csv_str(&csv(HEADER, &r), 20.0).unwrap_err();
    assert_msg(
        &err,
        5,
        &[
            "duplicate bin",
            "r = 5 cm",
            "θ = 10°",
            "first given on line 3",
        ],
    );
}

/// A radius cut to two angles (by the free surface, a mask, the orifice) is read, not refused
/// (issue 15): the fit leaves it out and says so.
#[test]
fn a_radius_with_fewer_than_three_angles_is_read() {
    let mut r = rows();
    r.push("7.0,1.0,30.0,0.5".into());
    r.push("7.0,9.0,28.0,0.5".into());
    let p = Profile::from_csv_str(&csv(HEADER, &r), 20.0).unwrap();
    assert_eq!(p.radii().last().unwrap().bins.len(), 2);
}

#[test]
fn bin_widths_are_read_and_written_back() {
    let text = "r_cm,theta_deg,vr_cm_s,dr_cm,dtheta_deg\n5,1,40,0.25,2.5\n5,3.5,35,0.25,2.5\n";
    let p = Profile::from_csv_str(text, 20.0).unwrap();
    assert_eq!(p.bins()[0].dr_cm, Some(0.25));
    assert_eq!(p.bins()[1].dtheta_deg, Some(2.5));
    let back = Profile::from_csv_str(&p.to_csv_string(), 20.0).unwrap();
    assert_eq!(back, p);
    let err =
        Profile::from_csv_str("r_cm,theta_deg,vr_cm_s,dr_cm\n5,1,40,-0.2\n", 20.0).unwrap_err();
    assert_msg(&err, 2, &["column `dr_cm`", "not positive"]);
}

#[test]
fn error_no_rows_and_bad_extras() {
    let err = Profile::from_csv_str("r_cm,theta_deg,vr_cm_s\n", 20.0).unwrap_err();
    assert_msg(&err, 1, &["no data rows"]);
    let text = "r_cm,theta_deg,vr_cm_s,phi,count\n5,1,40,0.6,10\n5,10,35,1.2,10\n5,19,25,0.6,10\n";
    let err = Profile::from_csv_str(text, 20.0).unwrap_err();
    assert_msg(&err, 3, &["column `phi`", "outside [0, 1]"]);
    let text = "r_cm,theta_deg,vr_cm_s,count\n5,1,40,10\n5,10,35,2.5\n5,19,25,10\n";
    let err = Profile::from_csv_str(text, 20.0).unwrap_err();
    assert_msg(&err, 3, &["column `count`", "non-negative integer"]);
}

#[test]
fn profile_new_checks_like_the_reader() {
    let bins = vec![
        Bin::new(5.0, 1.0, 40.0),
        Bin::new(5.0, 9.0, 35.0).with_vr_se(-1.0),
        Bin::new(5.0, 19.0, 25.0),
    ];
    let err = Profile::new(bins, 20.0).unwrap_err();
    assert_msg(&err, 3, &["negative standard error"]);
}

#[test]
fn restrict_r_keeps_whole_radii() {
    let p = profile::datasets::gs15_d25_smooth().unwrap();
    let q = p.restrict_r(Some(8.0), Some(12.0)).unwrap();
    let (lo, hi) = q.r_range_cm();
    assert!(lo >= 8.0 && hi <= 12.0);
    assert_eq!(q.len() % 10, 0);
    assert!(p.restrict_r(Some(50.0), None).is_none());
}

#[test]
fn serde_round_trip_checks_invariants() {
    let p = profile::datasets::gs15_d25_smooth().unwrap();
    let json = serde_json::to_string(&p).unwrap();
    let back: Profile = serde_json::from_str(&json).unwrap();
    assert_eq!(back, p);
    let bad = r#"{"theta_w_deg": 20.0, "bins": [
        {"r_cm": 5.0, "theta_deg": 25.0, "vr_cm_s": 40.0, "vr_se_cm_s": null, "vtheta_cm_s": null,
         "vtheta_se_cm_s": null, "phi": null, "count": null}]}"#;
    let err = serde_json::from_str::<Profile>(bad).unwrap_err();
    assert!(err.to_string().contains("outside [0, 20]"), "{err}");
}
