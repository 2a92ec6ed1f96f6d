//! `/v1/cases/{id}`: one case with where it ran, and its profile CSV.

use super::*;

#[derive(Deserialize)]
pub(super) struct CaseQuery {
    /// `summary`: the result without its bins, maps and ṁ series (the case page; its figures
    /// come as SVG).
    view: Option<String>,
}

/// The bulky parts of a stored result that `?view=summary` leaves out.
pub(super) const RESULT_ARRAYS: [&str; 4] = ["profile", "profile_bulk", "maps", "mass_flow_series"];

pub(super) async fn get_case(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    Query(q): Query<CaseQuery>,
) -> Result<Json<Value>, ApiError> {
    let c = s.sched.store.get_case(&id).await?;
    let attempts = s.sched.store.case_attempts(&id).await?;
    let mut result = c
        .result_json
        .as_deref()
        .and_then(|t| serde_json::from_str::<Value>(t).ok());
    if q.view.as_deref() == Some("summary") {
        if let Some(Value::Object(m)) = result.as_mut() {
            for k in RESULT_ARRAYS {
                m.remove(k);
            }
        }
    }
    let mut v = json!({
        "case_id": c.id, "state": c.state, "attempts": c.attempts, "max_attempts": c.max_attempts,
        "completions": c.completions,
        "spec": serde_json::from_str::<Value>(&c.spec_json).unwrap_or(Value::Null),
        "mass_flow_g_s": c.mass_flow_g_s, "a0": c.a0, "a1": c.a1, "b0": c.b0, "b1": c.b1, "fit_error": c.fit_error,
        "error_kind": c.error_kind, "error": c.error,
        "result": result,
    });
    add_placement(&mut v, &attempts.iter().collect::<Vec<_>>());
    Ok(Json(v))
}

/// Where a case ran: `host`, `slurm_job_id` and `slurm_array_task_id` of the attempt whose
/// result was taken (else the latest), and `runs`, every attempt with its outcome.
pub(super) fn add_placement(v: &mut Value, runs: &[&AttemptRow]) {
    let main = runs
        .iter()
        .rev()
        .find(|a| a.outcome == "done" || a.outcome == "failed")
        .or(runs.last());
    v["host"] = json!(main.and_then(|a| a.host.clone()));
    v["slurm_job_id"] = json!(main.and_then(|a| a.slurm_job_id.clone()));
    v["slurm_array_task_id"] = json!(main.and_then(|a| a.slurm_array_task_id));
    v["runs"] = json!(runs);
}

pub(super) async fn case_profile(
    State(s): State<SharedState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let c = s.sched.store.get_case(&id).await?;
    match c.profile_csv {
        Some(csv) => Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response()),
        None => Err(ApiError::not_found(format!(
            "case {id} has no profile yet (state {})",
            c.state
        ))),
    }
}
