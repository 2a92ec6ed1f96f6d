//! Many writers on one database file at once (issue 16): every write transaction takes the
//! write lock at `BEGIN IMMEDIATE`, so none fails with "database is locked" when two upgrade
//! a read to a write together, and no case is leased twice.
#![allow(clippy::unwrap_used)]

use crate::common;

use std::collections::HashSet;

use common::{done, job};
use store::{CompleteOutcome, Store};

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn sixteen_writers_lease_and_complete_without_busy_errors_or_double_leases() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.db");
    let cases: Vec<String> = (0..64).map(|i| format!("case{i:02}")).collect();
    let names: Vec<&str> = cases.iter().map(String::as_str).collect();
    Store::open(&path)
        .await
        .unwrap()
        .create_job(&job("j", &names, 3))
        .await
        .unwrap();
    // Sixteen stores (pools) on one file: sixteen API-like writers, each leasing and
    // completing until the queue is empty.
    let mut tasks = Vec::new();
    for w in 0..16 {
        let path = path.clone();
        tasks.push(tokio::spawn(async move {
            let s = Store::open(&path).await.unwrap();
            let mut mine = Vec::new();
            let mut errors = Vec::new();
            loop {
                match s.lease(&format!("w{w}"), 60.0).await {
                    Ok(Some(l)) => {
                        match s.complete(&l.case_id, &l.lease_token, &done()).await {
                            Ok(CompleteOutcome::Accepted) => {}
                            Ok(other) => errors.push(format!("complete: {other:?}")),
                            Err(e) => errors.push(format!("complete: {e}")),
                        }
                        mine.push(l.case_id);
                    }
                    Ok(None) => break,
                    Err(e) => errors.push(format!("lease: {e}")),
                }
                if errors.len() > 50 {
                    break;
                }
            }
            s.close().await;
            (mine, errors)
        }));
    }
    let mut leased = Vec::new();
    let mut errors = Vec::new();
    for t in tasks {
        let (mine, errs) = t.await.unwrap();
        leased.extend(mine);
        errors.extend(errs);
    }
    assert!(
        errors.is_empty(),
        "{} errors, first: {:?}",
        errors.len(),
        &errors[..errors.len().min(3)]
    );
    let unique: HashSet<&String> = leased.iter().collect();
    assert_eq!(unique.len(), leased.len(), "a case was leased twice");
    assert_eq!(leased.len(), cases.len());
    let s = Store::open(&path).await.unwrap();
    assert_eq!(s.job_counts("j").await.unwrap().done, 64);
}

/// Requests dropped mid-write (an API whose client went away: axum drops the handler's
/// future wherever it waits) leave no connection of the pool inside a transaction: after
/// hundreds of leases cancelled at every point of their `BEGIN IMMEDIATE` — some while another
/// writer holds the lock, so that the `BEGIN` waits — every later lease and result succeeds.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn writes_cancelled_mid_begin_leave_the_pool_usable() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cancel.db");
    let cases: Vec<String> = (0..32).map(|i| format!("case{i:02}")).collect();
    let names: Vec<&str> = cases.iter().map(String::as_str).collect();
    let s = Store::open(&path).await.unwrap();
    s.create_job(&job("j", &names, 3)).await.unwrap();
    let other = Store::open(&path).await.unwrap();
    for round in 0..400u64 {
        // Every fourth round another writer holds the lock for a moment.
        let holder = (round % 4 == 0).then(|| {
            let other = other.clone();
            tokio::spawn(async move {
                let l = other.lease("holder", 60.0).await.unwrap();
                tokio::time::sleep(std::time::Duration::from_millis(3)).await;
                l
            })
        });
        let wait = std::time::Duration::from_micros(round % 50 * 20);
        // Cancelled or not, a lease given here is only held: it expires unused.
        let _ = tokio::time::timeout(wait, s.lease("cancelled", 0.001)).await;
        if let Some(h) = holder {
            if let Some(l) = h.await.unwrap() {
                s.complete(&l.case_id, &l.lease_token, &done())
                    .await
                    .unwrap();
            }
        }
    }
    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    // Each of the pool's connections is taken in turn: none may be stuck in a transaction.
    let mut errors = Vec::new();
    while let Some(l) = match s.lease("after", 60.0).await {
        Ok(l) => l,
        Err(e) => {
            errors.push(e.to_string());
            None
        }
    } {
        if let Err(e) = s.complete(&l.case_id, &l.lease_token, &done()).await {
            errors.push(e.to_string());
        }
    }
    assert!(errors.is_empty(), "{errors:?}");
    // Every case ended: done, or failed by the leases that lapsed unused.
    let c = s.job_counts("j").await.unwrap();
    assert_eq!(
        (c.queued, c.running, c.done + c.failed),
        (0, 0, 32),
        "{c:?}"
    );
    assert!(c.done > 0, "{c:?}");
}
