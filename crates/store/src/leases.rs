//! Leases: a worker takes a queued case, heartbeats while it runs, and completes, fails or
//! releases it; expired leases go back to the queue. Every write is one `BEGIN IMMEDIATE`
//! transaction, so the state a restart finds is always one of these steps done or not.

use super::*;

impl Store {
    /// Expired leases: the case goes back to the queue without spending an attempt (the
    /// worker, its node or the API went away: not the case's fault), or fails as
    /// `lease_expired` (with the error before, if any) once it has lost
    /// [`LOST_LEASES_PER_ATTEMPT`] × `max_attempts` leases; a late result of the lost lease is
    /// still accepted. Returns how many leases expired.
    pub async fn reap(&self, t: f64) -> Result<u64> {
        let mut tx = self.write().await?;
        let failed = sqlx::query(
            "UPDATE cases SET state = 'failed', finished_at = ?, lease_token = NULL, \
             leases_lost = leases_lost + 1, error_kind = 'lease_expired', \
             error = 'the workers stopped renewing its lease ' || (leases_lost + 1) || ' times' || \
                 CASE WHEN error IS NULL OR error_kind = 'lease_expired' THEN '' \
                 ELSE ' (before: ' || error_kind || ': ' || error || ')' END \
             WHERE state = 'running' AND lease_expires_at < ? AND leases_lost + 1 >= ? * max_attempts",
        )
        .bind(t)
        .bind(t)
        .bind(LOST_LEASES_PER_ATTEMPT)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        let requeued = sqlx::query(
            "UPDATE cases SET state = 'queued', lease_token = NULL, worker = NULL, progress = NULL, phase = NULL, \
             leases_lost = leases_lost + 1, error_kind = 'lease_expired', error = 'the worker stopped renewing its lease' \
             WHERE state = 'running' AND lease_expires_at < ?",
        )
        .bind(t)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        tx.commit().await?;
        Ok(failed + requeued)
    }

    /// A worker gives its lease back unfinished (SIGTERM, preemption, shutdown): the case goes
    /// back to the queue at once, without spending an attempt, and the attempt is recorded as
    /// `released`. Only the live lease can be released; anything else changes nothing.
    pub async fn release(&self, case_id: &str, lease_token: &str) -> Result<bool> {
        let mut tx = self.write().await?;
        let r = sqlx::query(
            "UPDATE cases SET state = 'queued', lease_token = NULL, worker = NULL, progress = NULL, phase = NULL, \
             leases_released = leases_released + 1 WHERE id = ? AND state = 'running' AND lease_token = ?",
        )
        .bind(case_id)
        .bind(lease_token)
        .execute(&mut *tx)
        .await?;
        let released = r.rows_affected() == 1;
        if released {
            sqlx::query(
                "UPDATE case_attempts SET outcome = 'released', ended_at = ? \
                 WHERE case_id = ? AND lease_token = ?",
            )
            .bind(now())
            .bind(case_id)
            .bind(lease_token)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(released)
    }

    /// Pushes every running lease's expiry to at least `until` (a restarted API's grace
    /// period: its workers may not have reached it while it was down). Returns how many.
    pub async fn extend_running_leases(&self, until: f64) -> Result<u64> {
        Ok(sqlx::query(
            "UPDATE cases SET lease_expires_at = ? WHERE state = 'running' AND lease_expires_at < ?",
        )
        .bind(until)
        .bind(until)
        .execute(&self.pool)
        .await?
        .rows_affected())
    }

    /// Leases the next queued case of a live job (oldest job first, grid order) to `worker`.
    pub async fn lease(&self, worker: &str, lease_secs: f64) -> Result<Option<Lease>> {
        self.lease_with(&LeaseQuery {
            worker,
            lease_secs,
            ..LeaseQuery::default()
        })
        .await
    }

    /// Leases the next queued case of a live job (oldest job first, grid order) that fits the
    /// query — of one job only, and no longer than the worker's time left judging by the
    /// longest finished case of its job — and records the attempt with its placement.
    pub async fn lease_with(&self, q: &LeaseQuery<'_>) -> Result<Option<Lease>> {
        let t = now();
        self.reap(t).await?;
        let token = random_token();
        let expires = t + q.lease_secs;
        let mut tx = self.write().await?;
        let row = sqlx::query(&format!(
            "UPDATE cases SET state = 'running', attempts = attempts + 1, lease_token = ?, lease_expires_at = ?, \
             worker = ?, progress = 0, phase = NULL, started_at = ? \
             WHERE id = (SELECT cases.id FROM cases \
                 JOIN job_cases jc ON jc.case_id = cases.id JOIN jobs j ON j.id = jc.job_id \
                 WHERE cases.state = 'queued' AND j.cancelled = 0 \
                 AND (? IS NULL OR j.id = ?) \
                 AND (? IS NULL OR COALESCE(({}), 0) <= ?) \
                 ORDER BY j.created_at, jc.ord LIMIT 1) \
             AND state = 'queued' AND {LIVE_CASE} \
             RETURNING id, spec_json, attempts",
            attempts::LONGEST_DONE_CASE_OF_J
        ))
        .bind(&token)
        .bind(expires)
        .bind(q.worker)
        .bind(t)
        .bind(q.job_id)
        .bind(q.job_id)
        .bind(q.time_left_s)
        .bind(q.time_left_s)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = row else {
            return Ok(None);
        };
        let lease = Lease {
            case_id: row.get("id"),
            lease_token: token,
            spec_json: row.get("spec_json"),
            attempt: row.get("attempts"),
            expires_at: expires,
        };
        attempts::insert(&mut tx, &lease, q.worker, q.placement, t).await?;
        tx.commit().await?;
        Ok(Some(lease))
    }

    /// Renews a lease and records the case's progress.
    pub async fn heartbeat(
        &self,
        case_id: &str,
        token: &str,
        lease_secs: f64,
        progress: Option<f64>,
        phase: Option<&str>,
    ) -> Result<HeartbeatOutcome> {
        let t = now();
        let r = sqlx::query(
            "UPDATE cases SET lease_expires_at = ?, progress = COALESCE(?, progress), phase = COALESCE(?, phase) \
             WHERE id = ? AND state = 'running' AND lease_token = ?",
        )
        .bind(t + lease_secs)
        .bind(progress)
        .bind(phase)
        .bind(case_id)
        .bind(token)
        .execute(&self.pool)
        .await?;
        if r.rows_affected() == 0 {
            return Ok(HeartbeatOutcome::Lost);
        }
        let live: i64 = sqlx::query_scalar(&format!(
            "SELECT COUNT(*) FROM cases WHERE id = ? AND {LIVE_CASE}"
        ))
        .bind(case_id)
        .fetch_one(&self.pool)
        .await?;
        Ok(if live > 0 {
            HeartbeatOutcome::Renewed
        } else {
            HeartbeatOutcome::Cancelled
        })
    }

    /// Records a worker's outcome, which must carry the lease token of one of this case's
    /// attempts: the live one, or one whose lease expired without a result (a worker that was
    /// slow, cut off or reaped). Any other token is [`CompleteOutcome::Refused`] and changes
    /// nothing, so a worker-token holder cannot write a result for a case it never leased.
    ///
    /// A `done` result is accepted once, from the live attempt or an expired one, while the
    /// case has no result: also when the reaper failed it for its spent attempts (the late
    /// result of the last attempt). A failure counts only from the live attempt; from an
    /// expired one it is [`CompleteOutcome::Stale`] and neither requeues nor fails a case that
    /// another worker may be running.
    pub async fn complete(
        &self,
        case_id: &str,
        lease_token: &str,
        outcome: &Outcome,
    ) -> Result<CompleteOutcome> {
        let t = now();
        let mut tx = self.write().await?;
        type CaseRow = (String, i64, i64, Option<String>, Option<String>);
        // Attempts spent: leases that ended with a result (lost and released ones do not count).
        let row: Option<CaseRow> = sqlx::query_as(
            "SELECT state, attempts - leases_lost - leases_released, max_attempts, lease_token, error_kind \
             FROM cases WHERE id = ?",
        )
        .bind(case_id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some((state, attempts, max_attempts, live_token, error_kind)) = row else {
            return Err(Error::NotFound(format!("case {case_id}")));
        };
        let attempt: Option<Option<String>> = sqlx::query_scalar(
            "SELECT outcome FROM case_attempts WHERE case_id = ? AND lease_token = ?",
        )
        .bind(case_id)
        .bind(lease_token)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(ended) = attempt else {
            return Ok(CompleteOutcome::Refused);
        };
        if ended.is_some() {
            // This attempt has posted before (a retry after a lost answer).
            return Ok(CompleteOutcome::Duplicate);
        }
        let state: CaseState = state
            .parse()
            .map_err(|e: wire::UnknownState| Error::Corrupt(e.to_string()))?;
        let live = state == CaseState::Running && live_token.as_deref() == Some(lease_token);
        let reaped = state == CaseState::Failed && error_kind.as_deref() == Some("lease_expired");
        if state == CaseState::Done
            || (state == CaseState::Failed && !(reaped && matches!(outcome, Outcome::Done(_))))
        {
            return Ok(CompleteOutcome::Duplicate);
        }
        if !live && matches!(outcome, Outcome::Failed { .. }) {
            return Ok(CompleteOutcome::Stale);
        }
        let out = match outcome {
            Outcome::Done(d) => {
                let (a0, a1, b0, b1) = match d.fit {
                    Some([a0, a1, b0, b1]) => (Some(a0), Some(a1), Some(b0), Some(b1)),
                    None => (None, None, None, None),
                };
                sqlx::query(
                    "UPDATE cases SET state = 'done', finished_at = ?, lease_token = NULL, progress = 1, \
                     completions = completions + 1, error_kind = NULL, error = NULL, \
                     result_json = ?, profile_csv = ?, mass_flow_g_s = ?, mass_flow_se_g_s = ?, wall_time_s = ?, \
                     a0 = ?, a1 = ?, b0 = ?, b1 = ?, fit_error = ? WHERE id = ?",
                )
                .bind(t)
                .bind(&d.result_json)
                .bind(&d.profile_csv)
                .bind(d.mass_flow_g_s)
                .bind(d.mass_flow_se_g_s)
                .bind(d.wall_time_s)
                .bind(a0)
                .bind(a1)
                .bind(b0)
                .bind(b1)
                .bind(&d.fit_error)
                .bind(case_id)
                .execute(&mut *tx)
                .await?;
                CompleteOutcome::Accepted
            }
            Outcome::Failed {
                kind,
                error,
                permanent,
            } => {
                if *permanent || attempts >= max_attempts {
                    sqlx::query(
                        "UPDATE cases SET state = 'failed', finished_at = ?, lease_token = NULL, \
                         completions = completions + 1, error_kind = ?, error = ? WHERE id = ?",
                    )
                    .bind(t)
                    .bind(kind)
                    .bind(error)
                    .bind(case_id)
                    .execute(&mut *tx)
                    .await?;
                    CompleteOutcome::Accepted
                } else {
                    sqlx::query(
                        "UPDATE cases SET state = 'queued', lease_token = NULL, worker = NULL, progress = NULL, \
                         phase = NULL, error_kind = ?, error = ? WHERE id = ?",
                    )
                    .bind(kind)
                    .bind(error)
                    .bind(case_id)
                    .execute(&mut *tx)
                    .await?;
                    CompleteOutcome::Requeued
                }
            }
        };
        tx.commit().await?;
        Ok(out)
    }
}
