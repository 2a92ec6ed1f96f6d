//! What the store's test suites share.

use store::{NewJob, NewJobCase};

/// A job `id` over the cases `cases` (ids; the spec of each names it).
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
