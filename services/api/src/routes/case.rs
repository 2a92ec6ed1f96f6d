//! `/v1/cases/{id}`: one case with where it ran, and its profile CSV.

use super::*;

#[derive(Deserialize)]
pub(super) struct CaseQuery {
    /// `summary`: the result without its bins, maps and ṁ series (the case page; its figures
    /// come as SVG).
    view: Option<String>,
}

pub(super) async fn get_case(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    Query(q): Query<CaseQuery>,
) -> Result<Json<scheduler::views::CaseView>, ApiError> {
    let c = s.sched.store.get_case(&id).await?;
    let attempts = s.sched.store.case_attempts(&id).await?;
    let placement = scheduler::views::Placement::of(attempts);
    let summary = q.view.as_deref() == Some("summary");
    Ok(Json(scheduler::views::CaseView::of(&c, placement, summary)))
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
