//! Helpers shared by the store's test files: a job of named cases, a done outcome.
#![allow(dead_code)]

use store::{DoneResult, NewJob, NewJobCase, Outcome};

pub fn job(id: &str, cases: &[&str], max_attempts: i64) -> NewJob {
    NewJob {
        id: id.into(),
        spec_json: "{}".into(),
        measured_csv: "r_cm,theta_deg,vr_cm_s\n".into(),
        measured_mass_flow_g_s: 229.0,
        max_attempts,
        cases: cases
            .iter()
            .map(|c| NewJobCase {
                case_id: (*c).into(),
                spec_json: format!("{{\"c\":\"{c}\"}}"),
                params_json: "{}".into(),
            })
            .collect(),
    }
}

pub fn done() -> Outcome {
    Outcome::Done(DoneResult {
        result_json: "{}".into(),
        profile_csv: "x".into(),
        mass_flow_g_s: 200.0,
        fit: Some([1.0, 2.0, 3.0, 4.0]),
        ..Default::default()
    })
}

/// A retryable failure (an I/O error).
pub fn io() -> Outcome {
    Outcome::Failed {
        kind: "io".into(),
        error: "disk".into(),
        permanent: false,
    }
}
