//! `/v1/worker/…`: what workers call — lease, heartbeat, release, result — with the
//! lease token and the simulator version checked before anything is stored.

use super::*;

pub(super) fn store_placement(p: Option<Placement>) -> store::Placement {
    let p = p.unwrap_or_default();
    store::Placement {
        host: p.host,
        slurm_job_id: p.slurm_job_id,
        slurm_array_task_id: p.slurm_array_task_id,
    }
}

pub(super) async fn lease(
    State(s): State<SharedState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = body_of(body, crate::bounds::SMALL_BODY_LIMIT)?;
    let req: LeaseRequest = parse_json(&body)?;
    crate::bounds::lease(&req)?;
    check_simulator(req.simulator_version.as_deref())?;
    let lease_secs = s.config.lease_secs;
    let placement = store_placement(req.placement);
    if let Some(j) = &placement.slurm_job_id {
        s.sched.slurm_contact(j);
    }
    let query = LeaseQuery {
        worker: &req.worker,
        lease_secs,
        job_id: req.job_id.as_deref(),
        time_left_s: req.time_left_s,
        placement: &placement,
    };
    match s.sched.store.lease_with(&query).await? {
        None => {
            // Queued cases that do not fit the worker's walltime: say so, so it stops.
            let expected = match req.time_left_s {
                Some(left) => s
                    .sched
                    .store
                    .next_case_expected_secs(req.job_id.as_deref())
                    .await?
                    .filter(|e| *e > left),
                None => None,
            };
            if let Some(e) = expected {
                return Ok((
                    StatusCode::NO_CONTENT,
                    [(EXPECTED_CASE_SECS_HEADER, format!("{e:.1}"))],
                )
                    .into_response());
            }
            let finished = match req.job_id.as_deref() {
                Some(job) => match s.sched.store.job_counts(job).await {
                    Ok(c) => c.queued + c.running == 0,
                    Err(store::Error::NotFound(_)) => true,
                    Err(e) => return Err(e.into()),
                },
                None => false,
            };
            Ok(if finished {
                (StatusCode::NO_CONTENT, [(JOB_FINISHED_HEADER, "true")]).into_response()
            } else {
                StatusCode::NO_CONTENT.into_response()
            })
        }
        Some(l) => {
            s.metrics.leases.fetch_add(1, Ordering::Relaxed);
            tracing::info!(case = %l.case_id, worker = %req.worker, attempt = l.attempt,
                host = ?placement.host, slurm_job = ?placement.slurm_job_id,
                slurm_task = ?placement.slurm_array_task_id, "leased");
            // The stored spec is what `calib::plan` wrote from a `CaseSpec`; one that no longer
            // reads as one (a database edited by hand) fails its case at once, for good,
            // rather than being leased over and over.
            let spec: hopper::CaseSpec = match serde_json::from_str(&l.spec_json) {
                Ok(spec) => spec,
                Err(e) => {
                    let failure = Outcome::Failed {
                        kind: "invalid_spec".into(),
                        error: format!("stored case spec: {e}"),
                        permanent: true,
                    };
                    tracing::error!(case = %l.case_id, "stored case spec does not read: {e}");
                    s.sched
                        .store
                        .complete(&l.case_id, &l.lease_token, &failure)
                        .await?;
                    s.sched
                        .store
                        .end_attempt(&l.lease_token, "failed", &placement)
                        .await?;
                    if let Err(e) = jobs::case_finished(&s.sched, &l.case_id).await {
                        tracing::warn!(case = %l.case_id, "refreshing the jobs of the case: {e}");
                    }
                    return Ok(StatusCode::NO_CONTENT.into_response());
                }
            };
            Ok(Json(LeaseResponse {
                case_id: l.case_id,
                lease_token: l.lease_token,
                spec,
                attempt: l.attempt,
                lease_secs,
                heartbeat_secs: (lease_secs / 3.0).max(0.1),
            })
            .into_response())
        }
    }
}

pub(super) async fn heartbeat(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<HeartbeatResponse>, ApiError> {
    let body = body_of(body, crate::bounds::SMALL_BODY_LIMIT)?;
    let req: HeartbeatRequest = parse_json(&body)?;
    crate::bounds::heartbeat(&req)?;
    s.metrics.heartbeats.fetch_add(1, Ordering::Relaxed);
    let out = s
        .sched
        .store
        .heartbeat(
            &id,
            &req.lease_token,
            s.config.lease_secs,
            req.progress,
            req.phase.as_deref(),
        )
        .await?;
    if out == HeartbeatOutcome::Renewed {
        s.sched
            .store
            .touch_attempt(&req.lease_token, &store_placement(req.placement))
            .await?;
    }
    let status = match out {
        HeartbeatOutcome::Renewed => "renewed",
        HeartbeatOutcome::Lost => "lost",
        HeartbeatOutcome::Cancelled => "cancelled",
    };
    Ok(Json(HeartbeatResponse {
        status: status.into(),
    }))
}

pub(super) async fn post_result(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<ResultResponse>, ApiError> {
    let body = body_of(body, s.config.result_body_limit)?;
    let req: ResultRequest = parse_json(&body)?;
    crate::bounds::token(&req.lease_token)?;
    crate::bounds::placement(req.placement.as_ref())?;
    let placement = store_placement(req.placement.clone());
    let outcome = match req.outcome.as_str() {
        "done" => {
            let result = req
                .result
                .ok_or_else(|| ApiError::invalid("result", "required when outcome is done"))?;
            let summary = wire::RunSummary::of(&result)
                .map_err(|(field, reason)| ApiError::invalid(field, reason))?;
            // A case id names the simulator version (see `calib::case_id`): a result from a
            // worker of another version is another simulator's answer and must not be stored
            // under it.
            check_simulator(Some(&summary.simulator_version))?;
            let csv = req
                .profile_csv
                .ok_or_else(|| ApiError::invalid("profile_csv", "required when outcome is done"))?;
            Outcome::Done(DoneResult {
                result_json: result.to_string(),
                profile_csv: csv,
                mass_flow_g_s: summary.mass_flow_g_s,
                mass_flow_se_g_s: summary.mass_flow_se_g_s.unwrap_or(f64::NAN),
                wall_time_s: summary.wall_time_s.unwrap_or(f64::NAN),
                fit: req.fit.map(|f| [f.a0, f.a1, f.b0, f.b1]),
                fit_error: req.fit_error,
            })
        }
        "failed" => {
            let kind = req.error_kind.unwrap_or_else(|| "error".into());
            crate::bounds::error_kind(&kind)?;
            Outcome::Failed {
                kind,
                error: crate::bounds::clip(
                    &req.error.unwrap_or_default(),
                    crate::bounds::MAX_ERROR,
                ),
                permanent: req.permanent,
            }
        }
        other => {
            return Err(ApiError::invalid(
                "outcome",
                format!("must be done or failed, got {other:?}"),
            ))
        }
    };
    let out = s
        .sched
        .store
        .complete(&id, &req.lease_token, &outcome)
        .await?;
    let status = match out {
        CompleteOutcome::Refused => {
            s.metrics.results_refused.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(case = %id, "result refused: its lease token is none of the case's");
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                "lease_mismatch",
                Some("lease_token".into()),
                "this lease token is not one of this case's attempts; nothing was changed",
            ));
        }
        CompleteOutcome::Stale => {
            s.metrics.results_stale.fetch_add(1, Ordering::Relaxed);
            "stale"
        }
        CompleteOutcome::Accepted => {
            s.metrics.results_accepted.fetch_add(1, Ordering::Relaxed);
            // The result is stored: a failing refresh must not turn its answer into a 5xx
            // (the worker would retry a result that is already in). Housekeeping refreshes
            // the job again and records the error on it.
            if let Err(e) = jobs::case_finished(&s.sched, &id).await {
                tracing::warn!(case = %id, "refreshing the jobs of the case: {e}");
            }
            "accepted"
        }
        CompleteOutcome::Requeued => {
            s.metrics.results_requeued.fetch_add(1, Ordering::Relaxed);
            "requeued"
        }
        CompleteOutcome::Duplicate => {
            s.metrics.results_duplicate.fetch_add(1, Ordering::Relaxed);
            "duplicate"
        }
    };
    let ended = match (out, &outcome) {
        (CompleteOutcome::Accepted, Outcome::Done(_)) => "done",
        (CompleteOutcome::Accepted, Outcome::Failed { .. }) => "failed",
        _ => status,
    };
    s.sched
        .store
        .end_attempt(&req.lease_token, ended, &placement)
        .await?;
    tracing::info!(case = %id, status, "result");
    Ok(Json(ResultResponse {
        status: status.into(),
    }))
}

/// Refuses a worker of another simulator version (409 `simulator_mismatch`). A worker that
/// does not say (older ones) is let through at the lease; its result still names the version.
pub(super) fn check_simulator(theirs: Option<&str>) -> Result<(), ApiError> {
    match theirs {
        Some(v) if v != hopper::SIMULATOR_VERSION => Err(ApiError::new(
            StatusCode::CONFLICT,
            "simulator_mismatch",
            Some("simulator_version".into()),
            format!(
                "this API runs simulator {}, the worker {}: upgrade the worker",
                hopper::SIMULATOR_VERSION,
                crate::bounds::clip(v, 64)
            ),
        )),
        _ => Ok(()),
    }
}

/// `POST /v1/worker/cases/{id}/release`: the worker gives its live lease back unfinished
/// (SIGTERM, preemption); the case is queued again at once without spending an attempt.
pub(super) async fn release(
    State(s): State<SharedState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<Value>, ApiError> {
    let body = body_of(body, crate::bounds::SMALL_BODY_LIMIT)?;
    let req: wire::ReleaseRequest = parse_json(&body)?;
    crate::bounds::token(&req.lease_token)?;
    s.sched.store.get_case(&id).await?;
    let released = s.sched.store.release(&id, &req.lease_token).await?;
    tracing::info!(case = %id, released, "lease released by its worker");
    Ok(Json(json!({
        "status": if released { "released" } else { "not_held" }
    })))
}
