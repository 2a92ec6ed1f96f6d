//! The SQLite store of the calibration service (WAL mode): jobs, the cases they share, leases,
//! results and per-job objectives. The only crate that writes SQL; the scheduler's whole state
//! lives here, so a restarted API loses nothing.
//!
//! Times are seconds since the Unix epoch (f64). The store takes plain strings and numbers:
//! it knows nothing of specs or profiles beyond their JSON/CSV text.

mod attempts;
mod diagnoses;
mod jobs;
mod leases;
mod rows;
mod slurm;

pub use attempts::{AttemptRow, LeaseQuery, Placement};
pub use rows::*;
pub use slurm::{OpenCase, SlurmArrayRow};

use std::path::Path;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, SqlitePool};

pub use diagnoses::{DiagnosisRow, DiagnosisUpdate};
pub use wire::{CaseState, DiagnosisState};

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
    /// A stored value that reads back as none of its kind (a state no version wrote).
    #[error("stored data: {0}")]
    Corrupt(String),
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

const JOB_CASE_SELECT: &str = "SELECT jc.job_id, jc.case_id, jc.ord, jc.params_json, c.spec_json, \
    CASE WHEN j.cancelled = 1 AND c.state IN ('queued', 'running') THEN 'cancelled' ELSE c.state END AS state, \
    c.attempts, c.max_attempts, c.progress, c.phase, c.worker, c.error_kind, c.error, c.started_at, c.finished_at, \
    c.completions, c.mass_flow_g_s, c.mass_flow_se_g_s, c.wall_time_s, c.a0, c.a1, c.b0, c.b1, c.fit_error, \
    jc.mass_flow_rel_err, jc.within_tolerance, jc.vr_rmse_cm_s, jc.vr_rel_rmse, jc.chi2_per_dof, jc.n_bins, \
    jc.r_min_cm, jc.r_max_cm, jc.score, jc.objectives_json, jc.round \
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

    /// The store over a pool opened elsewhere (a `#[sqlx::test]` database: one fresh SQLite
    /// file per test), migrated here like every other store.
    pub async fn from_pool(pool: SqlitePool) -> Result<Self> {
        MIGRATOR.run(&pool).await?;
        Ok(Self { pool })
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
    ///
    /// The `BEGIN` runs to its end on a task of its own. A request whose client goes away
    /// (a worker killed mid-lease) is dropped wherever it waits, and sqlx 0.8's
    /// `begin_with` has an await between its `BEGIN` and the `Transaction` that would roll
    /// it back: dropped there, the connection went back to the pool inside a transaction,
    /// and every later `BEGIN IMMEDIATE` on it failed ("begin_with at non-zero transaction
    /// depth", a 500 per lease for as long as the pool kept it; seen once in the chaos test).
    /// Here a caller that goes away drops the finished `Transaction` instead, which rolls it
    /// back.
    pub(crate) async fn write(&self) -> Result<sqlx::Transaction<'static, sqlx::Sqlite>> {
        let pool = self.pool.clone();
        let begun = tokio::spawn(async move { pool.begin_with("BEGIN IMMEDIATE").await })
            .await
            .map_err(|e| match e.try_into_panic() {
                Ok(panic) => std::panic::resume_unwind(panic),
                // Cancelled: the runtime is shutting down.
                Err(_) => Error::Db(sqlx::Error::PoolClosed),
            })?;
        Ok(begun?)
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
