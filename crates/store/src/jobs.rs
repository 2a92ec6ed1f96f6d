//! Jobs and the cases they share: creating a job with its grid, listing and paging, counts
//! and aggregates, cancelling and deleting, objectives and rankings.

use super::*;

impl Store {
    /// Inserts a job and links its cases; cases already stored (same id) are reused, so a
    /// case is never run twice across jobs.
    pub async fn create_job(&self, job: &NewJob) -> Result<()> {
        let t = now();
        let mut tx = self.write().await?;
        sqlx::query(
            "INSERT INTO jobs (id, created_at, spec_json, measured_csv, measured_mass_flow_g_s) VALUES (?, ?, ?, ?, ?)",
        )
        .bind(&job.id)
        .bind(t)
        .bind(&job.spec_json)
        .bind(&job.measured_csv)
        .bind(job.measured_mass_flow_g_s)
        .execute(&mut *tx)
        .await?;
        for (ord, c) in job.cases.iter().enumerate() {
            insert_job_case(&mut tx, &job.id, ord as i64, 0, job.max_attempts, t, c).await?;
        }
        tx.commit().await?;
        Ok(())
    }

    /// Adds refinement round `round`'s cases to a job, after its last (issue 19). A case the
    /// job already holds is left as it is, so the same round added twice (two refreshes of a
    /// finished grid) adds it once.
    pub async fn add_job_cases(
        &self,
        job_id: &str,
        round: i64,
        max_attempts: i64,
        cases: &[NewJobCase],
    ) -> Result<usize> {
        let t = now();
        let mut tx = self.write().await?;
        let (next,): (i64,) =
            sqlx::query_as("SELECT COALESCE(MAX(ord) + 1, 0) FROM job_cases WHERE job_id = ?")
                .bind(job_id)
                .fetch_one(&mut *tx)
                .await?;
        let mut added = 0;
        for (i, c) in cases.iter().enumerate() {
            added += insert_job_case(&mut tx, job_id, next + i as i64, round, max_attempts, t, c)
                .await?;
        }
        tx.commit().await?;
        Ok(added)
    }

    pub async fn get_job(&self, id: &str) -> Result<JobRow> {
        sqlx::query_as::<_, JobRow>("SELECT * FROM jobs WHERE id = ?")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| Error::NotFound(format!("job {id}")))
    }

    /// Jobs, newest first.
    pub async fn list_jobs(&self, limit: i64) -> Result<Vec<JobRow>> {
        self.list_jobs_page(limit, 0).await
    }

    /// A page of jobs, newest first.
    pub async fn list_jobs_page(&self, limit: i64, offset: i64) -> Result<Vec<JobRow>> {
        Ok(sqlx::query_as::<_, JobRow>(
            "SELECT * FROM jobs ORDER BY created_at DESC, id LIMIT ? OFFSET ?",
        )
        .bind(limit)
        .bind(offset)
        .fetch_all(&self.pool)
        .await?)
    }

    /// Counts, running progress and done wall times of each job in `ids`, in one query.
    pub async fn job_aggregates(
        &self,
        ids: &[String],
    ) -> Result<std::collections::HashMap<String, JobAgg>> {
        let mut out: std::collections::HashMap<String, JobAgg> = ids
            .iter()
            .map(|id| (id.clone(), JobAgg::default()))
            .collect();
        if ids.is_empty() {
            return Ok(out);
        }
        let marks = vec!["?"; ids.len()].join(", ");
        let sql = format!(
            "SELECT job_id, state, COUNT(*) AS n, \
             SUM(CASE WHEN state = 'running' THEN MIN(MAX(COALESCE(progress, 0.0), 0.0), 1.0) ELSE 0.0 END) AS work, \
             SUM(CASE WHEN state = 'done' THEN wall_time_s END) AS wall_sum, \
             COUNT(CASE WHEN state = 'done' THEN wall_time_s END) AS wall_n \
             FROM ({JOB_CASE_SELECT} WHERE jc.job_id IN ({marks})) GROUP BY job_id, state"
        );
        let mut q = sqlx::query(&sql);
        for id in ids {
            q = q.bind(id);
        }
        for r in q.fetch_all(&self.pool).await? {
            let id: String = r.get("job_id");
            let n: i64 = r.get("n");
            let a = out.entry(id).or_default();
            let c = &mut a.counts;
            match r.get::<String, _>("state").as_str() {
                "queued" => c.queued += n,
                "running" => c.running += n,
                "done" => c.done += n,
                "failed" => c.failed += n,
                _ => c.cancelled += n,
            }
            a.running_progress += r.get::<Option<f64>, _>("work").unwrap_or(0.0);
            a.done_wall_sum_s += r.get::<Option<f64>, _>("wall_sum").unwrap_or(0.0);
            a.done_wall_n += r.get::<i64, _>("wall_n");
        }
        Ok(out)
    }

    pub async fn job_counts(&self, id: &str) -> Result<Counts> {
        let rows = sqlx::query(&format!(
            "SELECT state, COUNT(*) AS n FROM ({JOB_CASE_SELECT} WHERE jc.job_id = ?) GROUP BY state"
        ))
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        let mut c = Counts::default();
        for r in rows {
            let n: i64 = r.get("n");
            match r.get::<String, _>("state").as_str() {
                "queued" => c.queued = n,
                "running" => c.running = n,
                "done" => c.done = n,
                "failed" => c.failed = n,
                _ => c.cancelled = n,
            }
        }
        Ok(c)
    }

    /// The cases of a job in grid order.
    pub async fn job_cases(&self, id: &str) -> Result<Vec<JobCaseRow>> {
        Ok(sqlx::query_as::<_, JobCaseRow>(&format!(
            "{JOB_CASE_SELECT} WHERE jc.job_id = ? ORDER BY jc.ord"
        ))
        .bind(id)
        .fetch_all(&self.pool)
        .await?)
    }

    /// A page of the cases of a job in grid order.
    pub async fn job_cases_page(
        &self,
        id: &str,
        limit: i64,
        offset: i64,
    ) -> Result<Vec<JobCaseRow>> {
        Ok(sqlx::query_as::<_, JobCaseRow>(&format!(
            "{JOB_CASE_SELECT} WHERE jc.job_id = ? ORDER BY jc.ord LIMIT ? OFFSET ?"
        ))
        .bind(id)
        .bind(limit)
        .bind(offset)
        .fetch_all(&self.pool)
        .await?)
    }

    /// A case's stored profile CSV (none before it is done), without the rest of its result.
    pub async fn case_profile_csv(&self, id: &str) -> Result<Option<String>> {
        let row: Option<(Option<String>,)> =
            sqlx::query_as("SELECT profile_csv FROM cases WHERE id = ?")
                .bind(id)
                .fetch_optional(&self.pool)
                .await?;
        row.map(|r| r.0)
            .ok_or_else(|| Error::NotFound(format!("case {id}")))
    }

    pub async fn get_case(&self, id: &str) -> Result<CaseRow> {
        sqlx::query_as::<_, CaseRow>(
            "SELECT id, spec_json, state, attempts, max_attempts, error_kind, error, completions, result_json, \
             profile_csv, mass_flow_g_s, a0, a1, b0, b1, fit_error FROM cases WHERE id = ?",
        )
        .bind(id)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| Error::NotFound(format!("case {id}")))
    }

    /// Marks a job cancelled; its unfinished cases are no longer leased unless another job
    /// shares them.
    pub async fn cancel_job(&self, id: &str) -> Result<()> {
        let r = sqlx::query(
            "UPDATE jobs SET cancelled = 1, finished_at = COALESCE(finished_at, ?) WHERE id = ?",
        )
        .bind(now())
        .bind(id)
        .execute(&self.pool)
        .await?;
        if r.rows_affected() == 0 {
            return Err(Error::NotFound(format!("job {id}")));
        }
        Ok(())
    }

    /// Deletes a job and its links; the cases stay (other jobs may share them, and a finished
    /// case is a cache).
    pub async fn delete_job(&self, id: &str) -> Result<()> {
        let r = sqlx::query("DELETE FROM jobs WHERE id = ?")
            .bind(id)
            .execute(&self.pool)
            .await?;
        if r.rows_affected() == 0 {
            return Err(Error::NotFound(format!("job {id}")));
        }
        Ok(())
    }

    /// Ids of the jobs that hold a case.
    pub async fn jobs_of_case(&self, case_id: &str) -> Result<Vec<String>> {
        Ok(
            sqlx::query_scalar("SELECT job_id FROM job_cases WHERE case_id = ? ORDER BY job_id")
                .bind(case_id)
                .fetch_all(&self.pool)
                .await?,
        )
    }

    pub async fn set_objectives(
        &self,
        job_id: &str,
        case_id: &str,
        o: &ObjectiveCols,
    ) -> Result<()> {
        sqlx::query(
            "UPDATE job_cases SET mass_flow_rel_err = ?, within_tolerance = ?, vr_rmse_cm_s = ?, vr_rel_rmse = ?, \
             chi2_per_dof = ?, n_bins = ?, r_min_cm = ?, r_max_cm = ?, score = ?, objectives_json = ? \
             WHERE job_id = ? AND case_id = ?",
        )
        .bind(o.mass_flow_rel_err)
        .bind(o.within_tolerance)
        .bind(o.vr_rmse_cm_s)
        .bind(o.vr_rel_rmse)
        .bind(o.chi2_per_dof)
        .bind(o.n_bins)
        .bind(o.r_min_cm)
        .bind(o.r_max_cm)
        .bind(o.score)
        .bind(&o.objectives_json)
        .bind(job_id)
        .bind(case_id)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// Stores the final ranking of a finished job, unless one is stored already: the first
    /// complete ranking stays. Returns whether this call stored it.
    pub async fn set_ranking(&self, job_id: &str, ranking_json: &str) -> Result<bool> {
        let r = sqlx::query(
            "UPDATE jobs SET ranking_json = ?, finished_at = COALESCE(finished_at, ?), error = NULL \
             WHERE id = ? AND ranking_json IS NULL",
        )
        .bind(ranking_json)
        .bind(now())
        .bind(job_id)
        .execute(&self.pool)
        .await?;
        Ok(r.rows_affected() == 1)
    }

    /// Records (or, with `None`, clears) why housekeeping could not refresh a job.
    pub async fn set_job_error(&self, job_id: &str, error: Option<&str>) -> Result<()> {
        sqlx::query("UPDATE jobs SET error = ? WHERE id = ? AND error IS NOT ?")
            .bind(error)
            .bind(job_id)
            .bind(error)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// The live jobs without a stored ranking, oldest first: what housekeeping refreshes. Only
    /// ids are read, not the jobs' specs and measured CSVs.
    pub async fn unranked_jobs(&self) -> Result<Vec<String>> {
        Ok(sqlx::query_scalar(
            "SELECT id FROM jobs WHERE ranking_json IS NULL AND cancelled = 0 ORDER BY created_at, id",
        )
        .fetch_all(&self.pool)
        .await?)
    }

    /// Cases per stored state, over all jobs (metrics), in the order of [`CaseState::ALL`].
    pub async fn case_state_totals(&self) -> Result<Vec<(CaseState, i64)>> {
        let rows: Vec<(String, i64)> =
            sqlx::query_as("SELECT state, COUNT(*) FROM cases GROUP BY state")
                .fetch_all(&self.pool)
                .await?;
        let mut out = Vec::with_capacity(rows.len());
        for (state, n) in rows {
            let state = state
                .parse::<CaseState>()
                .map_err(|e| Error::Corrupt(e.to_string()))?;
            out.push((state, n));
        }
        out.sort_by_key(|(s, _)| *s);
        Ok(out)
    }

    pub async fn job_total(&self) -> Result<i64> {
        Ok(sqlx::query_scalar("SELECT COUNT(*) FROM jobs")
            .fetch_one(&self.pool)
            .await?)
    }
}

/// One case of a job: the case itself unless stored already, fresh attempts for one that
/// failed for a reason that may pass, and the link. Returns the links added (0 or 1).
async fn insert_job_case(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    job_id: &str,
    ord: i64,
    round: i64,
    max_attempts: i64,
    t: f64,
    c: &NewJobCase,
) -> Result<usize> {
    sqlx::query(
        "INSERT INTO cases (id, spec_json, state, max_attempts, created_at) VALUES (?, ?, 'queued', ?, ?) \
         ON CONFLICT (id) DO NOTHING",
    )
    .bind(&c.case_id)
    .bind(&c.spec_json)
    .bind(max_attempts)
    .bind(t)
    .execute(&mut **tx)
    .await?;
    // A case that failed for a reason that may pass (an expired lease, an I/O error) gets a
    // fresh set of attempts from a new job; a physical failure stays failed.
    sqlx::query(
        "UPDATE cases SET state = 'queued', attempts = 0, leases_lost = 0, leases_released = 0, finished_at = NULL, \
         max_attempts = ? WHERE id = ? AND state = 'failed' AND error_kind IN ('lease_expired', 'io')",
    )
    .bind(max_attempts)
    .bind(&c.case_id)
    .execute(&mut **tx)
    .await?;
    let done = sqlx::query(
        "INSERT INTO job_cases (job_id, case_id, ord, params_json, round) VALUES (?, ?, ?, ?, ?) \
         ON CONFLICT (job_id, case_id) DO NOTHING",
    )
    .bind(job_id)
    .bind(&c.case_id)
    .bind(ord)
    .bind(&c.params_json)
    .bind(round)
    .execute(&mut **tx)
    .await?;
    Ok(done.rows_affected() as usize)
}
