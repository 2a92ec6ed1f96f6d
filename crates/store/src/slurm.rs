//! The Slurm job arrays submitted for each job, and the open cases the Slurm launcher sizes
//! them by. The launcher's whole state is here and in squeue, so a restarted API goes on
//! managing the arrays it submitted before.

use serde::{Deserialize, Serialize};
use wire::CaseState;

use crate::{now, Result, Store};

/// One submitted job array.
#[derive(Clone, Debug, Serialize, Deserialize, sqlx::FromRow)]
pub struct SlurmArrayRow {
    #[serde(skip)]
    pub id: i64,
    pub job_id: String,
    pub slurm_job_id: String,
    pub tasks: i64,
    pub submitted_at: f64,
    /// `active`, `ended` (no task left in the queue) or `cancelled` (scancelled with its job).
    pub state: String,
    pub ended_at: Option<f64>,
    /// Tasks pending or running at the launcher's last check.
    pub live_tasks: Option<i64>,
    pub checked_at: Option<f64>,
}

/// A queued or running case of a live job, with where its current attempt runs.
#[derive(Clone, Debug, sqlx::FromRow)]
pub struct OpenCase {
    pub job_id: String,
    pub case_id: String,
    #[sqlx(try_from = "String")]
    pub state: CaseState,
    pub slurm_job_id: Option<String>,
    pub slurm_array_task_id: Option<i64>,
}

const ARRAY_SELECT: &str =
    "SELECT id, job_id, slurm_job_id, tasks, submitted_at, state, ended_at, \
    live_tasks, checked_at FROM slurm_arrays";

impl Store {
    /// Records an array submitted for a job.
    pub async fn add_slurm_array(
        &self,
        job_id: &str,
        slurm_job_id: &str,
        tasks: i64,
    ) -> Result<()> {
        sqlx::query(
            "INSERT INTO slurm_arrays (job_id, slurm_job_id, tasks, submitted_at, state, live_tasks) \
             VALUES (?, ?, ?, ?, 'active', ?)",
        )
        .bind(job_id)
        .bind(slurm_job_id)
        .bind(tasks)
        .bind(now())
        .bind(tasks)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// Arrays that may still have tasks in the queue, oldest first.
    pub async fn active_slurm_arrays(&self) -> Result<Vec<SlurmArrayRow>> {
        Ok(sqlx::query_as::<_, SlurmArrayRow>(&format!(
            "{ARRAY_SELECT} WHERE state = 'active' ORDER BY id"
        ))
        .fetch_all(&self.pool)
        .await?)
    }

    /// The arrays submitted for a job, oldest first.
    pub async fn job_slurm_arrays(&self, job_id: &str) -> Result<Vec<SlurmArrayRow>> {
        Ok(sqlx::query_as::<_, SlurmArrayRow>(&format!(
            "{ARRAY_SELECT} WHERE job_id = ? ORDER BY id"
        ))
        .bind(job_id)
        .fetch_all(&self.pool)
        .await?)
    }

    /// What the launcher saw of an active array: its live tasks; `end` as `ended` or
    /// `cancelled` takes it out of the active ones.
    pub async fn update_slurm_array(
        &self,
        id: i64,
        live_tasks: i64,
        end: Option<&str>,
    ) -> Result<()> {
        let t = now();
        sqlx::query(
            "UPDATE slurm_arrays SET live_tasks = ?, checked_at = ?, state = COALESCE(?, state), \
             ended_at = CASE WHEN ? IS NULL THEN ended_at ELSE ? END WHERE id = ? AND state = 'active'",
        )
        .bind(live_tasks)
        .bind(t)
        .bind(end)
        .bind(end)
        .bind(t)
        .bind(id)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// How many attempts ran on tasks of this Slurm job (array): none means its tasks started
    /// no worker that reached the API.
    pub async fn attempts_on_slurm_job(&self, slurm_job_id: &str) -> Result<i64> {
        Ok(
            sqlx::query_scalar("SELECT COUNT(*) FROM case_attempts WHERE slurm_job_id = ?")
                .bind(slurm_job_id)
                .fetch_one(&self.pool)
                .await?,
        )
    }

    /// The queued and running cases of every live (not cancelled) job; a running case comes
    /// with the Slurm placement of its current attempt.
    pub async fn open_cases(&self) -> Result<Vec<OpenCase>> {
        Ok(sqlx::query_as::<_, OpenCase>(
            "SELECT jc.job_id, c.id AS case_id, c.state, a.slurm_job_id, a.slurm_array_task_id \
             FROM job_cases jc JOIN cases c ON c.id = jc.case_id JOIN jobs j ON j.id = jc.job_id \
             LEFT JOIN case_attempts a ON a.lease_token = c.lease_token AND c.state = 'running' \
             WHERE j.cancelled = 0 AND c.state IN ('queued', 'running') ORDER BY j.created_at, jc.ord",
        )
        .fetch_all(&self.pool)
        .await?)
    }

    /// Whether a job exists and is cancelled: `None` when it was deleted.
    pub async fn job_cancelled(&self, job_id: &str) -> Result<Option<bool>> {
        Ok(
            sqlx::query_scalar("SELECT cancelled FROM jobs WHERE id = ?")
                .bind(job_id)
                .fetch_optional(&self.pool)
                .await?,
        )
    }
}
