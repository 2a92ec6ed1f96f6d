//! The SQLite store of the calibration service (WAL mode): jobs, the cases they share, leases,
//! results and per-job objectives. The only crate that writes SQL; the scheduler's whole state
//! lives here, so a restarted API loses nothing.
//!
//! Times are seconds since the Unix epoch (f64). The store takes plain strings and numbers:
//! it knows nothing of specs or profiles beyond their JSON/CSV text.

mod attempts;
mod diagnoses;
mod slurm;

pub use attempts::{AttemptRow, LeaseQuery, Placement};
pub use slurm::{OpenCase, SlurmArrayRow};

use std::path::Path;
use std::str::FromStr;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, SqlitePool};

pub use diagnoses::{DiagnosisRow, DiagnosisUpdate};

/// The migrations under `migrations/` at the workspace root, embedded in the binary.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../../migrations");

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("database: {0}")]
    Db(#[from] sqlx::Error),
    #[error("migration: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("not found: {0}")]
    NotFound(String),
    #[error("conflict: {0}")]
    Conflict(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// The database cannot take writes now — disk or quota full, a read-only file or
    /// directory, an I/O error — as opposed to a bug or a bad request: the API answers 503.
    pub fn is_storage_unavailable(&self) -> bool {
        let Error::Db(sqlx::Error::Database(e)) = self else {
            return matches!(self, Error::Db(sqlx::Error::Io(_)));
        };
        // The primary result code is the low byte of SQLite's extended code.
        let code = e.code().and_then(|c| c.parse::<i64>().ok()).unwrap_or(0) & 0xff;
        // SQLITE_READONLY 8, SQLITE_IOERR 10, SQLITE_FULL 13, SQLITE_CANTOPEN 14.
        matches!(code, 8 | 10 | 13 | 14)
    }
}

/// How many lost leases (expired without a result) a case may have per attempt before it
/// fails as `lease_expired`: lost leases do not spend attempts, but a case that kills every
/// worker it lands on must end.
pub const LOST_LEASES_PER_ATTEMPT: i64 = 4;

/// Now, in seconds since the epoch.
pub fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// A random 128-bit hex token (job ids, lease tokens).
pub fn random_token() -> String {
    let v: u128 = rand::random();
    format!("{v:032x}")
}

/// Per-job state of a case, as the API reports it.
pub const CASE_STATES: [&str; 5] = ["queued", "running", "done", "failed", "cancelled"];

#[derive(Clone, Debug)]
pub struct Store {
    pool: SqlitePool,
}

/// A job to insert with its cases.
#[derive(Clone, Debug)]
pub struct NewJob {
    pub id: String,
    pub spec_json: String,
    pub measured_csv: String,
    pub measured_mass_flow_g_s: f64,
    pub max_attempts: i64,
    pub cases: Vec<NewJobCase>,
}

#[derive(Clone, Debug)]
pub struct NewJobCase {
    pub case_id: String,
    pub spec_json: String,
    pub params_json: String,
}

#[derive(Clone, Debug, Serialize, Deserialize, sqlx::FromRow)]
pub struct JobRow {
    pub id: String,
    pub created_at: f64,
    pub spec_json: String,
    pub measured_csv: String,
    pub measured_mass_flow_g_s: f64,
    pub cancelled: bool,
    pub finished_at: Option<f64>,
    pub ranking_json: Option<String>,
    /// Why housekeeping last failed to refresh the job; `None` once a refresh succeeds.
    pub error: Option<String>,
}

/// Cases of a job per state (a case of a cancelled job that had not finished counts as
/// cancelled).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    pub queued: i64,
    pub running: i64,
    pub done: i64,
    pub failed: i64,
    pub cancelled: i64,
}

impl Counts {
    pub fn total(&self) -> i64 {
        self.queued + self.running + self.done + self.failed + self.cancelled
    }
    /// Every case has reached an end state.
    pub fn finished(&self) -> bool {
        self.queued == 0 && self.running == 0
    }
}

/// What a job's progress and ETA are computed from, aggregated in SQL so a page of jobs needs
/// no case rows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JobAgg {
    pub counts: Counts,
    /// Σ progress (clamped to 0…1) of the running cases.
    pub running_progress: f64,
    /// Σ and number of the wall times of the done cases that have one.
    pub done_wall_sum_s: f64,
    pub done_wall_n: i64,
}

/// One case of a job, with its result columns and this job's objectives.
#[derive(Clone, Debug, Serialize, Deserialize, sqlx::FromRow)]
pub struct JobCaseRow {
    pub job_id: String,
    pub case_id: String,
    pub ord: i64,
    pub params_json: String,
    pub spec_json: String,
    pub state: String,
    pub attempts: i64,
    pub max_attempts: i64,
    pub progress: Option<f64>,
    pub phase: Option<String>,
    pub worker: Option<String>,
    pub error_kind: Option<String>,
    pub error: Option<String>,
    pub started_at: Option<f64>,
    pub finished_at: Option<f64>,
    pub completions: i64,
    pub mass_flow_g_s: Option<f64>,
    pub mass_flow_se_g_s: Option<f64>,
    pub wall_time_s: Option<f64>,
    pub a0: Option<f64>,
    pub a1: Option<f64>,
    pub b0: Option<f64>,
    pub b1: Option<f64>,
    pub fit_error: Option<String>,
    pub mass_flow_rel_err: Option<f64>,
    pub within_tolerance: Option<bool>,
    pub vr_rmse_cm_s: Option<f64>,
    pub vr_rel_rmse: Option<f64>,
    pub chi2_per_dof: Option<f64>,
    pub n_bins: Option<i64>,
    pub r_min_cm: Option<f64>,
    pub r_max_cm: Option<f64>,
    pub score: Option<f64>,
    pub objectives_json: Option<String>,
}

/// A case as stored, whatever job it belongs to.
#[derive(Clone, Debug, Serialize, Deserialize, sqlx::FromRow)]
pub struct CaseRow {
    pub id: String,
    pub spec_json: String,
    pub state: String,
    pub attempts: i64,
    pub max_attempts: i64,
    pub error_kind: Option<String>,
    pub error: Option<String>,
    pub completions: i64,
    pub result_json: Option<String>,
    pub profile_csv: Option<String>,
    pub mass_flow_g_s: Option<f64>,
    pub a0: Option<f64>,
    pub a1: Option<f64>,
    pub b0: Option<f64>,
    pub b1: Option<f64>,
    pub fit_error: Option<String>,
}

/// A granted lease.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Lease {
    pub case_id: String,
    pub lease_token: String,
    pub spec_json: String,
    pub attempt: i64,
    pub expires_at: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeartbeatOutcome {
    /// The lease is renewed.
    Renewed,
    /// The lease is no longer this worker's (expired and given away, or the case finished).
    Lost,
    /// Every job of the case was cancelled: the worker may stop.
    Cancelled,
}

/// What a worker reports for a case.
#[derive(Clone, Debug)]
pub enum Outcome {
    Done(DoneResult),
    Failed {
        kind: String,
        error: String,
        /// Retrying gives the same failure (NaN, blown-up overlap, …).
        permanent: bool,
    },
}

#[derive(Clone, Debug, Default)]
pub struct DoneResult {
    pub result_json: String,
    pub profile_csv: String,
    pub mass_flow_g_s: f64,
    pub mass_flow_se_g_s: f64,
    pub wall_time_s: f64,
    pub fit: Option<[f64; 4]>,
    pub fit_error: Option<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CompleteOutcome {
    /// The case is done (or failed for good) with this result.
    Accepted,
    /// A retryable failure: the case is queued again.
    Requeued,
    /// The case already had its result; this one is ignored.
    Duplicate,
    /// A failure from an attempt whose lease expired: recorded on the attempt only.
    Stale,
    /// The lease token is none of this case's attempts: nothing is changed.
    Refused,
}

/// Objectives of one case against one job's measured data.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ObjectiveCols {
    pub mass_flow_rel_err: Option<f64>,
    pub within_tolerance: Option<bool>,
    pub vr_rmse_cm_s: Option<f64>,
    pub vr_rel_rmse: Option<f64>,
    pub chi2_per_dof: Option<f64>,
    pub n_bins: Option<i64>,
    pub r_min_cm: Option<f64>,
    pub r_max_cm: Option<f64>,
    pub score: Option<f64>,
    pub objectives_json: Option<String>,
}

const JOB_CASE_SELECT: &str = "SELECT jc.job_id, jc.case_id, jc.ord, jc.params_json, c.spec_json, \
    CASE WHEN j.cancelled = 1 AND c.state IN ('queued', 'running') THEN 'cancelled' ELSE c.state END AS state, \
    c.attempts, c.max_attempts, c.progress, c.phase, c.worker, c.error_kind, c.error, c.started_at, c.finished_at, \
    c.completions, c.mass_flow_g_s, c.mass_flow_se_g_s, c.wall_time_s, c.a0, c.a1, c.b0, c.b1, c.fit_error, \
    jc.mass_flow_rel_err, jc.within_tolerance, jc.vr_rmse_cm_s, jc.vr_rel_rmse, jc.chi2_per_dof, jc.n_bins, \
    jc.r_min_cm, jc.r_max_cm, jc.score, jc.objectives_json \
    FROM job_cases jc JOIN cases c ON c.id = jc.case_id JOIN jobs j ON j.id = jc.job_id";

/// A case can be leased when at least one of its jobs is not cancelled.
const LIVE_CASE: &str = "EXISTS (SELECT 1 FROM job_cases jc JOIN jobs j ON j.id = jc.job_id \
    WHERE jc.case_id = cases.id AND j.cancelled = 0)";

impl Store {
    /// Opens (creating it if missing) the database file in WAL mode and migrates it.
    pub async fn open(path: &Path) -> Result<Self> {
        let opts = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true)
            .busy_timeout(Duration::from_secs(10));
        Self::connect(opts, 4).await
    }

    /// Opens an existing database for reading only (reports next to a running API: only
    /// the API writes). It must have been migrated by [`Store::open`].
    pub async fn open_read_only(path: &Path) -> Result<Self> {
        let opts = SqliteConnectOptions::new()
            .filename(path)
            .read_only(true)
            .busy_timeout(Duration::from_secs(10));
        let pool = SqlitePoolOptions::new()
            .max_connections(2)
            .connect_with(opts)
            .await?;
        Ok(Self { pool })
    }

    /// An in-memory database (tests).
    pub async fn open_memory() -> Result<Self> {
        let opts = SqliteConnectOptions::from_str("sqlite::memory:")?.foreign_keys(true);
        Self::connect(opts, 1).await
    }

    async fn connect(opts: SqliteConnectOptions, max: u32) -> Result<Self> {
        let pool = SqlitePoolOptions::new()
            .max_connections(max)
            .connect_with(opts)
            .await?;
        MIGRATOR.run(&pool).await?;
        Ok(Self { pool })
    }

    /// A write transaction that takes the write lock at `BEGIN`. A deferred transaction that
    /// reads and then writes must upgrade its lock, and SQLite fails that upgrade at once with
    /// SQLITE_BUSY (the busy timeout does not apply) when another writer got there first;
    /// `BEGIN IMMEDIATE` waits for the lock up to the busy timeout instead.
    pub(crate) async fn write(&self) -> Result<sqlx::Transaction<'static, sqlx::Sqlite>> {
        Ok(self.pool.begin_with("BEGIN IMMEDIATE").await?)
    }

    /// The journal mode the database runs in (`wal` for [`Store::open`]).
    pub async fn journal_mode(&self) -> Result<String> {
        Ok(sqlx::query_scalar("PRAGMA journal_mode")
            .fetch_one(&self.pool)
            .await?)
    }

    pub async fn close(&self) {
        self.pool.close().await;
    }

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
            sqlx::query(
                "INSERT INTO cases (id, spec_json, state, max_attempts, created_at) VALUES (?, ?, 'queued', ?, ?) \
                 ON CONFLICT (id) DO NOTHING",
            )
            .bind(&c.case_id)
            .bind(&c.spec_json)
            .bind(job.max_attempts)
            .bind(t)
            .execute(&mut *tx)
            .await?;
            // A case that failed for a reason that may pass (an expired lease, an I/O error)
            // gets a fresh set of attempts from a new job; a physical failure stays failed.
            sqlx::query(
                "UPDATE cases SET state = 'queued', attempts = 0, leases_lost = 0, leases_released = 0, finished_at = NULL, \
                 max_attempts = ? WHERE id = ? AND state = 'failed' AND error_kind IN ('lease_expired', 'io')",
            )
            .bind(job.max_attempts)
            .bind(&c.case_id)
            .execute(&mut *tx)
            .await?;
            sqlx::query(
                "INSERT INTO job_cases (job_id, case_id, ord, params_json) VALUES (?, ?, ?, ?) \
                 ON CONFLICT (job_id, case_id) DO NOTHING",
            )
            .bind(&job.id)
            .bind(&c.case_id)
            .bind(ord as i64)
            .bind(&c.params_json)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(())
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
        let live = state == "running" && live_token.as_deref() == Some(lease_token);
        let reaped = state == "failed" && error_kind.as_deref() == Some("lease_expired");
        if state == "done"
            || (state == "failed" && !(reaped && matches!(outcome, Outcome::Done(_))))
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

    /// Cases per stored state, over all jobs (metrics).
    pub async fn case_state_totals(&self) -> Result<Vec<(String, i64)>> {
        Ok(
            sqlx::query_as("SELECT state, COUNT(*) FROM cases GROUP BY state ORDER BY state")
                .fetch_all(&self.pool)
                .await?,
        )
    }

    /// Writes one row (the health check): fails as [`Error::is_storage_unavailable`] when
    /// the database cannot take writes — full disk, read-only file — even with no job or
    /// result arriving to find out.
    pub async fn probe_write(&self) -> Result<()> {
        sqlx::query(
            "INSERT INTO health (id, checked_at) VALUES (1, ?) \
             ON CONFLICT (id) DO UPDATE SET checked_at = excluded.checked_at",
        )
        .bind(now())
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    pub async fn job_total(&self) -> Result<i64> {
        Ok(sqlx::query_scalar("SELECT COUNT(*) FROM jobs")
            .fetch_one(&self.pool)
            .await?)
    }

    /// A digest of every row (tests: "nothing stored changed").
    pub async fn fingerprint(&self) -> Result<String> {
        let jobs: Vec<(String, i64, Option<String>)> =
            sqlx::query_as("SELECT id, cancelled, ranking_json FROM jobs ORDER BY id")
                .fetch_all(&self.pool)
                .await?;
        let cases: Vec<(String, String, i64)> =
            sqlx::query_as("SELECT id, state, attempts FROM cases ORDER BY id")
                .fetch_all(&self.pool)
                .await?;
        let links: Vec<(String, String)> =
            sqlx::query_as("SELECT job_id, case_id FROM job_cases ORDER BY job_id, case_id")
                .fetch_all(&self.pool)
                .await?;
        Ok(format!("{jobs:?}|{cases:?}|{links:?}"))
    }
}
