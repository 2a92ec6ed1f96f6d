//! Case attempts: one row per lease, with where it ran (host, Slurm job and array index) and
//! how it ended, so the views can show where each case ran — including the attempts a
//! walltime kill, a node failure or a preemption cut short.

use serde::{Deserialize, Serialize};
use sqlx::{Sqlite, Transaction};

use crate::{now, Lease, Result, Store};

/// Where a worker runs.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Placement {
    pub host: Option<String>,
    /// The Slurm job id (of the array, for an array task).
    pub slurm_job_id: Option<String>,
    pub slurm_array_task_id: Option<i64>,
}

/// What a lease asks for.
#[derive(Clone, Copy, Debug)]
pub struct LeaseQuery<'a> {
    pub worker: &'a str,
    pub lease_secs: f64,
    /// Only this job's cases.
    pub job_id: Option<&'a str>,
    /// Skip the cases of jobs whose longest finished case took longer than this (seconds).
    pub time_left_s: Option<f64>,
    pub placement: &'a Placement,
}

static NOWHERE: Placement = Placement {
    host: None,
    slurm_job_id: None,
    slurm_array_task_id: None,
};

impl Default for LeaseQuery<'_> {
    fn default() -> Self {
        Self {
            worker: "",
            lease_secs: 30.0,
            job_id: None,
            time_left_s: None,
            placement: &NOWHERE,
        }
    }
}

/// The longest wall time of the finished cases of job `j` (a correlated subquery): what a
/// case of that job is expected to take. The longest rather than the mean, because a case cut
/// off by the walltime costs a whole case and one of its capped attempts, while stopping a
/// worker early costs only the queue wait of the replacement.
pub(crate) const LONGEST_DONE_CASE_OF_J: &str = "SELECT MAX(c2.wall_time_s) FROM job_cases jc2 \
    JOIN cases c2 ON c2.id = jc2.case_id WHERE jc2.job_id = j.id AND c2.state = 'done'";

/// One attempt at a case.
#[derive(Clone, Debug, Serialize, Deserialize, sqlx::FromRow)]
pub struct AttemptRow {
    #[serde(skip)]
    pub id: i64,
    pub case_id: String,
    pub attempt: i64,
    pub worker: String,
    pub host: Option<String>,
    pub slurm_job_id: Option<String>,
    pub slurm_array_task_id: Option<i64>,
    pub started_at: f64,
    pub last_seen_at: f64,
    pub ended_at: Option<f64>,
    /// `running`, `done`, `failed`, `requeued`, `duplicate`, or `lost` (the lease expired or
    /// was given up without a result: the worker was killed, its node failed, it was
    /// preempted or told to stop).
    pub outcome: String,
}

const ATTEMPT_SELECT: &str =
    "SELECT a.id, a.case_id, a.attempt, a.worker, a.host, a.slurm_job_id, \
    a.slurm_array_task_id, a.started_at, a.last_seen_at, a.ended_at, \
    COALESCE(a.outcome, CASE WHEN c.state = 'running' AND c.lease_token = a.lease_token \
        THEN 'running' ELSE 'lost' END) AS outcome \
    FROM case_attempts a JOIN cases c ON c.id = a.case_id";

/// Records a granted lease (inside the lease's transaction).
pub(crate) async fn insert(
    tx: &mut Transaction<'_, Sqlite>,
    lease: &Lease,
    worker: &str,
    p: &Placement,
    t: f64,
) -> Result<()> {
    sqlx::query(
        "INSERT INTO case_attempts (case_id, attempt, lease_token, worker, host, slurm_job_id, \
         slurm_array_task_id, started_at, last_seen_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(&lease.case_id)
    .bind(lease.attempt)
    .bind(&lease.lease_token)
    .bind(worker)
    .bind(&p.host)
    .bind(&p.slurm_job_id)
    .bind(p.slurm_array_task_id)
    .bind(t)
    .bind(t)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

impl Store {
    /// A heartbeat of the attempt with this lease token: when it was last seen, and where it
    /// runs if the lease did not say.
    pub async fn touch_attempt(&self, lease_token: &str, p: &Placement) -> Result<()> {
        self.update_attempt(lease_token, None, p).await
    }

    /// Ends the attempt with this lease token with how its result was taken (`done`,
    /// `failed`, `requeued`, `duplicate`). An attempt ends once.
    pub async fn end_attempt(&self, lease_token: &str, outcome: &str, p: &Placement) -> Result<()> {
        self.update_attempt(lease_token, Some(outcome), p).await
    }

    async fn update_attempt(
        &self,
        lease_token: &str,
        outcome: Option<&str>,
        p: &Placement,
    ) -> Result<()> {
        let t = now();
        sqlx::query(
            "UPDATE case_attempts SET last_seen_at = ?, \
             ended_at = CASE WHEN ? IS NULL THEN ended_at ELSE ? END, outcome = ?, \
             host = COALESCE(host, ?), slurm_job_id = COALESCE(slurm_job_id, ?), \
             slurm_array_task_id = COALESCE(slurm_array_task_id, ?) \
             WHERE lease_token = ? AND outcome IS NULL",
        )
        .bind(t)
        .bind(outcome)
        .bind(t)
        .bind(outcome)
        .bind(&p.host)
        .bind(&p.slurm_job_id)
        .bind(p.slurm_array_task_id)
        .bind(lease_token)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// Every attempt at the cases of a job, per case in the order they were leased.
    pub async fn job_attempts(&self, job_id: &str) -> Result<Vec<AttemptRow>> {
        Ok(sqlx::query_as::<_, AttemptRow>(&format!(
            "{ATTEMPT_SELECT} JOIN job_cases jc ON jc.case_id = a.case_id \
             WHERE jc.job_id = ? ORDER BY jc.ord, a.id"
        ))
        .bind(job_id)
        .fetch_all(&self.pool)
        .await?)
    }

    /// Every attempt at one case, in the order they were leased.
    pub async fn case_attempts(&self, case_id: &str) -> Result<Vec<AttemptRow>> {
        Ok(sqlx::query_as::<_, AttemptRow>(&format!(
            "{ATTEMPT_SELECT} WHERE a.case_id = ? ORDER BY a.id"
        ))
        .bind(case_id)
        .fetch_all(&self.pool)
        .await?)
    }

    /// The longest finished case of the job whose case would be leased next (of `job_id`
    /// only, if given): why a lease with a `time_left_s` found nothing. `None` when nothing
    /// is queued or no case of that job has finished.
    pub async fn next_case_expected_secs(&self, job_id: Option<&str>) -> Result<Option<f64>> {
        Ok(sqlx::query_scalar::<_, Option<f64>>(&format!(
            "SELECT ({LONGEST_DONE_CASE_OF_J}) FROM cases \
             JOIN job_cases jc ON jc.case_id = cases.id JOIN jobs j ON j.id = jc.job_id \
             WHERE cases.state = 'queued' AND j.cancelled = 0 AND (? IS NULL OR j.id = ?) \
             ORDER BY j.created_at, jc.ord LIMIT 1"
        ))
        .bind(job_id)
        .bind(job_id)
        .fetch_optional(&self.pool)
        .await?
        .flatten())
    }
}
