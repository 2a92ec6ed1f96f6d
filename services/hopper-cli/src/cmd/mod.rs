//! One module per subcommand.
pub mod bench;
pub mod calibrate;
pub mod compare;
pub mod diagnose;
pub mod export;
pub mod fit;
pub mod posterior;
pub mod ranking;
pub mod report;
pub mod serve;
pub mod simulate;
pub mod status;
pub mod submit;
pub mod worker;

/// Runs `f` on a scheduler over the database file at `db`, opened read-only so that a running
/// API stays its only writer (`report --db`, `export cases --db`).
pub fn on_db_read_only<T>(
    db: &std::path::Path,
    f: impl AsyncFnOnce(&scheduler::Scheduler) -> anyhow::Result<T>,
) -> anyhow::Result<T> {
    use anyhow::Context;
    if !db.exists() {
        anyhow::bail!("no database at {}", db.display());
    }
    let rt = tokio::runtime::Runtime::new().context("tokio runtime")?;
    rt.block_on(async {
        let store = store::Store::open_read_only(db)
            .await
            .with_context(|| format!("opening {} read-only", db.display()))?;
        let sched = scheduler::Scheduler::new(store, scheduler::Settings::default());
        let out = f(&sched).await;
        sched.store.close().await;
        out
    })
}
