//! The scheduler's loop: expired leases back to the queue, jobs refreshed and diagnoses
//! advanced every few seconds.

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::watch;

use crate::jobs::refresh_job;
use crate::Scheduler;

/// Expires leases and finishes jobs whose last case failed by expiry, every few seconds.
pub async fn run(state: Arc<Scheduler>, mut stop: watch::Receiver<bool>) {
    let every = Duration::from_secs_f64((state.settings.lease_secs / 3.0).clamp(0.2, 5.0));
    loop {
        tokio::select! {
            _ = stop.wait_for(|s| *s) => return,
            _ = tokio::time::sleep(every) => {}
        }
        tick(&state).await;
    }
}

/// One round of housekeeping. Each step and each job stands alone: a job whose refresh
/// fails is logged and recorded on the job (`error`, shown by `GET /v1/jobs/{id}`), and
/// the others are refreshed all the same.
pub async fn tick(state: &Scheduler) {
    if let Err(e) = state.store.reap(store::now()).await {
        tracing::warn!("housekeeping: reaping leases: {e:?}");
    }
    match state.store.unranked_jobs().await {
        Ok(ids) => {
            for id in ids {
                let outcome = refresh_job(state, &id).await;
                let error = outcome.as_ref().err().map(|e| e.to_string());
                if let Some(e) = &error {
                    tracing::warn!(job = %id, "housekeeping: refreshing the job: {e}");
                }
                if let Err(e) = state.store.set_job_error(&id, error.as_deref()).await {
                    tracing::warn!(job = %id, "housekeeping: recording the job's error: {e:?}");
                }
            }
        }
        Err(e) => tracing::warn!("housekeeping: listing jobs: {e:?}"),
    }
    if let Err(e) = crate::diagnosis::advance_all(state).await {
        tracing::warn!("housekeeping: diagnoses: {e:?}");
    }
}
