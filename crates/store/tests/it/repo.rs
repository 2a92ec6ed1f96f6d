//! Repository tests of the store: jobs share cases, leases expire and are retried, results
//! are accepted once.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{done, job};
use store::{CompleteOutcome, HeartbeatOutcome, Outcome, Store};

#[tokio::test]
async fn file_store_is_wal_and_migrated() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.db");
    let s = Store::open(&path).await.unwrap();
    s.create_job(&job("j1", &["a"], 3)).await.unwrap();
    // The journal mode as SQLite reports it (a rollback-journal database says `delete`), and
    // the write-ahead log beside the file while a connection is open.
    assert_eq!(s.journal_mode().await.unwrap(), "wal");
    assert!(dir.path().join("t.db-wal").exists());
    s.close().await;
    let s = Store::open(&path).await.unwrap();
    assert_eq!(s.job_counts("j1").await.unwrap().queued, 1);
    assert_eq!(s.journal_mode().await.unwrap(), "wal");
}

#[sqlx::test(migrations = false)]
async fn jobs_share_cases_and_results_are_accepted_once(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j1", &["a", "b"], 3)).await.unwrap();
    let l = s.lease("w1", 60.0).await.unwrap().unwrap();
    assert_eq!(l.case_id, "a");
    assert_eq!(l.attempt, 1);
    assert_eq!(
        s.heartbeat("a", &l.lease_token, 60.0, Some(0.5), Some("warmup"))
            .await
            .unwrap(),
        HeartbeatOutcome::Renewed
    );
    assert_eq!(
        s.heartbeat("a", "wrong", 60.0, None, None).await.unwrap(),
        HeartbeatOutcome::Lost
    );
    assert_eq!(
        s.complete("a", &l.lease_token, &done()).await.unwrap(),
        CompleteOutcome::Accepted
    );
    assert_eq!(
        s.complete("a", &l.lease_token, &done()).await.unwrap(),
        CompleteOutcome::Duplicate
    );
    let c = s.job_counts("j1").await.unwrap();
    assert_eq!((c.done, c.queued), (1, 1));
    // A second job with the same cases reuses "a".
    s.create_job(&job("j2", &["a", "b", "c"], 3)).await.unwrap();
    let c2 = s.job_counts("j2").await.unwrap();
    assert_eq!((c2.done, c2.queued, c2.total()), (1, 2, 3));
    let rows = s.job_cases("j2").await.unwrap();
    assert_eq!(rows[0].a0, Some(1.0));
    assert_eq!(rows[0].completions, 1);
    // Oldest job first: "b" before "c".
    assert_eq!(s.lease("w1", 60.0).await.unwrap().unwrap().case_id, "b");
}

#[sqlx::test(migrations = false)]
async fn expired_leases_are_retried_without_spending_attempts_then_failed(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j", &["a"], 2)).await.unwrap();
    let l1 = s.lease("w1", -1.0).await.unwrap().unwrap();
    // Expired immediately: the next lease takes it again (lease 2).
    let l2 = s.lease("w2", 60.0).await.unwrap().unwrap();
    assert_eq!((l2.case_id.as_str(), l2.attempt), ("a", 2));
    assert_eq!(
        s.heartbeat("a", &l1.lease_token, 60.0, None, None)
            .await
            .unwrap(),
        HeartbeatOutcome::Lost
    );
    // The lost lease spent no attempt (the worker went away: infrastructure, not the case):
    // a retryable failure of lease 2 is the first of the two allowed, and requeues.
    let io = common::io();
    assert_eq!(
        s.complete("a", &l2.lease_token, &io).await.unwrap(),
        CompleteOutcome::Requeued
    );
    // A case that loses every worker it lands on still ends: after
    // LOST_LEASES_PER_ATTEMPT × max_attempts lost leases it fails as expired.
    let cap = store::LOST_LEASES_PER_ATTEMPT * 2;
    s.lease("w", -1.0).await.unwrap().unwrap();
    // Leases lost so far or about to be: l1 and this one.
    let mut lost = 2;
    while s.lease("w", -1.0).await.unwrap().is_some() {
        lost += 1;
        assert!(lost <= cap, "lost {lost} leases");
    }
    assert_eq!(lost, cap);
    let c = s.get_case("a").await.unwrap();
    assert_eq!(c.state, wire::CaseState::Failed);
    assert_eq!(c.error_kind.as_deref(), Some("lease_expired"));
    assert!(
        c.error.as_deref().unwrap().contains("8 times"),
        "{:?}",
        c.error
    );
    // A new job that holds the case gives it fresh attempts.
    s.create_job(&job("j2", &["a"], 2)).await.unwrap();
    let c = s.get_case("a").await.unwrap();
    assert_eq!((c.state.as_str(), c.attempts), ("queued", 0));
    assert_eq!(s.lease("w", 60.0).await.unwrap().unwrap().attempt, 1);
}

#[sqlx::test(migrations = false)]
async fn a_released_lease_requeues_at_once_without_spending_an_attempt(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j", &["a"], 1)).await.unwrap();
    let l = s.lease("w1", 600.0).await.unwrap().unwrap();
    // Only the live lease can be released.
    assert!(!s.release("a", "not-the-token").await.unwrap());
    assert_eq!(
        s.get_case("a").await.unwrap().state,
        wire::CaseState::Running
    );
    assert!(s.release("a", &l.lease_token).await.unwrap());
    assert_eq!(
        s.get_case("a").await.unwrap().state,
        wire::CaseState::Queued
    );
    // With one attempt allowed, the case can still run — and fail for good only now.
    let l2 = s.lease("w2", 600.0).await.unwrap().unwrap();
    assert_eq!(l2.attempt, 2);
    let attempts = s.case_attempts("a").await.unwrap();
    assert_eq!(attempts[0].outcome, "released");
    // The released attempt cannot post a result afterwards.
    assert_eq!(
        s.complete("a", &l.lease_token, &done()).await.unwrap(),
        CompleteOutcome::Duplicate
    );
    assert_eq!(
        s.get_case("a").await.unwrap().state,
        wire::CaseState::Running
    );
    let io = common::io();
    assert_eq!(
        s.complete("a", &l2.lease_token, &io).await.unwrap(),
        CompleteOutcome::Accepted
    );
    assert_eq!(
        s.get_case("a").await.unwrap().state,
        wire::CaseState::Failed
    );
}

#[sqlx::test(migrations = false)]
async fn a_restart_extends_running_leases_by_a_grace_period(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j", &["a", "b"], 1)).await.unwrap();
    let l = s.lease("w1", -1.0).await.unwrap().unwrap();
    // Expired while the API was away; the restart gives it time to heartbeat again.
    assert_eq!(
        s.extend_running_leases(store::now() + 60.0).await.unwrap(),
        1
    );
    s.reap(store::now()).await.unwrap();
    assert_eq!(
        s.heartbeat(&l.case_id, &l.lease_token, 60.0, None, None)
            .await
            .unwrap(),
        HeartbeatOutcome::Renewed
    );
}

#[sqlx::test(migrations = false)]
async fn the_first_ranking_stored_stays(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j", &["a"], 1)).await.unwrap();
    assert!(s.set_ranking("j", "first").await.unwrap());
    assert!(!s.set_ranking("j", "second").await.unwrap());
    assert_eq!(
        s.get_job("j").await.unwrap().ranking_json.as_deref(),
        Some("first")
    );
    assert!(s.unranked_jobs().await.unwrap().is_empty());
}

#[sqlx::test(migrations = false)]
async fn failures_permanent_or_retried(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j", &["a", "b"], 3)).await.unwrap();
    let l = s.lease("w", 60.0).await.unwrap().unwrap();
    let io = common::io();
    assert_eq!(
        s.complete("a", &l.lease_token, &io).await.unwrap(),
        CompleteOutcome::Requeued
    );
    let l = s.lease("w", 60.0).await.unwrap().unwrap();
    let nan = Outcome::Failed {
        kind: "non_finite".into(),
        error: "NaN at t=0.1".into(),
        permanent: true,
    };
    assert_eq!(
        s.complete("a", &l.lease_token, &nan).await.unwrap(),
        CompleteOutcome::Accepted
    );
    let c = s.get_case("a").await.unwrap();
    assert_eq!(
        (c.state.as_str(), c.error_kind.as_deref()),
        ("failed", Some("non_finite"))
    );
    // A physical failure is not retried by a new job.
    s.create_job(&job("j2", &["a"], 3)).await.unwrap();
    assert_eq!(
        s.get_case("a").await.unwrap().state,
        wire::CaseState::Failed
    );
}

#[sqlx::test(migrations = false)]
async fn cancelled_jobs_are_not_leased_and_delete_keeps_cases(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j", &["a"], 3)).await.unwrap();
    s.cancel_job("j").await.unwrap();
    assert!(s.lease("w", 60.0).await.unwrap().is_none());
    assert_eq!(s.job_counts("j").await.unwrap().cancelled, 1);
    s.delete_job("j").await.unwrap();
    assert!(s.get_job("j").await.is_err());
    assert!(s.get_case("a").await.is_ok());
    assert!(matches!(
        s.delete_job("j").await,
        Err(store::Error::NotFound(_))
    ));
}

/// A result must carry the lease token of one of the case's own attempts (issue 16): a
/// forged token, or another case's, changes nothing.
#[sqlx::test(migrations = false)]
async fn results_without_a_lease_of_the_case_are_refused_and_change_nothing(
    pool: sqlx::SqlitePool,
) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j", &["a", "b"], 3)).await.unwrap();
    let la = s.lease("w1", 60.0).await.unwrap().unwrap();
    let lb = s.lease("w2", 60.0).await.unwrap().unwrap();
    assert_eq!((la.case_id.as_str(), lb.case_id.as_str()), ("a", "b"));
    let before = s.fingerprint().await.unwrap();
    let fail = Outcome::Failed {
        kind: "io".into(),
        error: "forged".into(),
        permanent: true,
    };
    for (token, outcome) in [
        ("0123456789abcdef0123456789abcdef", &done()),
        ("", &done()),
        (lb.lease_token.as_str(), &done()),
        (lb.lease_token.as_str(), &fail),
    ] {
        assert_eq!(
            s.complete("a", token, outcome).await.unwrap(),
            CompleteOutcome::Refused,
            "{token:?}"
        );
    }
    assert_eq!(s.fingerprint().await.unwrap(), before);
    assert_eq!(
        s.get_case("a").await.unwrap().state,
        wire::CaseState::Running
    );
}

/// A stale attempt's failure cannot requeue or fail the case another worker now runs; its
/// `done` is a real result and is taken; the live worker's later one is a duplicate.
#[sqlx::test(migrations = false)]
async fn a_stale_attempt_cannot_disturb_the_live_one(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j", &["a"], 3)).await.unwrap();
    let l1 = s.lease("w1", -1.0).await.unwrap().unwrap();
    let l2 = s.lease("w2", 60.0).await.unwrap().unwrap();
    assert_eq!(l2.attempt, 2);
    let io = Outcome::Failed {
        kind: "io".into(),
        error: "late".into(),
        permanent: false,
    };
    let before = s.fingerprint().await.unwrap();
    assert_eq!(
        s.complete("a", &l1.lease_token, &io).await.unwrap(),
        CompleteOutcome::Stale
    );
    assert_eq!(
        s.fingerprint().await.unwrap(),
        before,
        "a stale failure changed the case"
    );
    let c = s.get_case("a").await.unwrap();
    assert_eq!((c.state.as_str(), c.attempts), ("running", 2));
    assert_eq!(
        s.heartbeat("a", &l2.lease_token, 60.0, None, None)
            .await
            .unwrap(),
        HeartbeatOutcome::Renewed
    );
    // The slow first worker finishes after all: its result counts.
    assert_eq!(
        s.complete("a", &l1.lease_token, &done()).await.unwrap(),
        CompleteOutcome::Accepted
    );
    assert_eq!(
        s.complete("a", &l2.lease_token, &done()).await.unwrap(),
        CompleteOutcome::Duplicate
    );
    assert_eq!(s.get_case("a").await.unwrap().state, wire::CaseState::Done);
}

/// The last lease a case may lose expires and the reaper fails the case; its result,
/// arriving late, is still accepted because the case has no result.
#[sqlx::test(migrations = false)]
async fn a_late_result_of_the_last_attempt_is_accepted(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j", &["a"], 1)).await.unwrap();
    let mut last = None;
    for _ in 0..store::LOST_LEASES_PER_ATTEMPT {
        last = Some(s.lease("w1", -1.0).await.unwrap().unwrap());
        s.reap(store::now() + 1.0).await.unwrap();
    }
    let l = last.unwrap();
    let c = s.get_case("a").await.unwrap();
    assert_eq!(
        (c.state.as_str(), c.error_kind.as_deref()),
        ("failed", Some("lease_expired"))
    );
    assert_eq!(
        s.complete("a", &l.lease_token, &done()).await.unwrap(),
        CompleteOutcome::Accepted
    );
    let c = s.get_case("a").await.unwrap();
    assert_eq!((c.state.as_str(), c.error_kind), ("done", None));
    // A physical failure is a result: a late done after it is a duplicate.
    s.create_job(&job("k", &["b"], 1)).await.unwrap();
    let l = s.lease("w1", 60.0).await.unwrap().unwrap();
    let nan = Outcome::Failed {
        kind: "non_finite".into(),
        error: "NaN".into(),
        permanent: true,
    };
    s.complete("b", &l.lease_token, &nan).await.unwrap();
    assert_eq!(
        s.complete("b", &l.lease_token, &done()).await.unwrap(),
        CompleteOutcome::Duplicate
    );
}
