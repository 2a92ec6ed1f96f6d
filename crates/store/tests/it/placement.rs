//! Store tests of where cases run: attempts with their placement (one lost to a dead worker),
//! leases bound to one job or to the worker's walltime, and the Slurm arrays of a job.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::job;
use store::{CompleteOutcome, DoneResult, LeaseQuery, Outcome, Placement, Store};

fn on(task: i64) -> Placement {
    Placement {
        host: Some("node1".into()),
        slurm_job_id: Some("42".into()),
        slurm_array_task_id: Some(task),
    }
}

fn done_in(wall_time_s: f64) -> Outcome {
    Outcome::Done(DoneResult {
        result_json: "{}".into(),
        profile_csv: "x".into(),
        mass_flow_g_s: 200.0,
        wall_time_s,
        ..Default::default()
    })
}

#[sqlx::test(migrations = false)]
async fn attempts_record_where_each_ran_and_a_lost_one(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j1", &["a"], 3)).await.unwrap();
    let p0 = on(0);
    // Task 0 leases the case and dies (its lease expires at once).
    let l1 = s
        .lease_with(&LeaseQuery {
            worker: "w0",
            lease_secs: -1.0,
            placement: &p0,
            ..Default::default()
        })
        .await
        .unwrap()
        .unwrap();
    let running = s.case_attempts("a").await.unwrap();
    assert_eq!(running.len(), 1);
    assert_eq!(running[0].outcome, "running");
    assert_eq!(running[0].slurm_array_task_id, Some(0));
    // Task 1 takes it over, heartbeats without a placement (kept), and finishes it.
    let p1 = on(1);
    let l2 = s
        .lease_with(&LeaseQuery {
            worker: "w1",
            lease_secs: 60.0,
            placement: &p1,
            ..Default::default()
        })
        .await
        .unwrap()
        .unwrap();
    assert_eq!(l2.attempt, 2);
    s.touch_attempt(&l2.lease_token, &Placement::default())
        .await
        .unwrap();
    assert_eq!(
        s.complete("a", &l2.lease_token, &done_in(5.0))
            .await
            .unwrap(),
        CompleteOutcome::Accepted
    );
    s.end_attempt(&l2.lease_token, "done", &p1).await.unwrap();
    // The dead worker's late result is a duplicate.
    s.end_attempt(&l1.lease_token, "duplicate", &p0)
        .await
        .unwrap();
    let runs = s.job_attempts("j1").await.unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(
        (runs[0].worker.as_str(), runs[0].outcome.as_str()),
        ("w0", "duplicate")
    );
    assert_eq!(runs[1].outcome, "done");
    assert_eq!(runs[1].host.as_deref(), Some("node1"));
    assert_eq!(runs[1].slurm_job_id.as_deref(), Some("42"));
    assert_eq!(runs[1].slurm_array_task_id, Some(1));
    assert!(runs[1].ended_at.is_some());

    // An attempt that never posted is lost once its lease is gone.
    s.create_job(&job("j2", &["b"], 3)).await.unwrap();
    s.lease("w2", -1.0).await.unwrap().unwrap();
    s.reap(store::now() + 1.0).await.unwrap();
    let lost = s.case_attempts("b").await.unwrap();
    assert_eq!(lost[0].outcome, "lost");
}

#[sqlx::test(migrations = false)]
async fn leases_keep_to_their_job_and_walltime(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j1", &["a", "b"], 3)).await.unwrap();
    s.create_job(&job("j2", &["c"], 3)).await.unwrap();
    // Bound to j2: the older job's cases are not taken.
    let l = s
        .lease_with(&LeaseQuery {
            worker: "w",
            job_id: Some("j2"),
            ..Default::default()
        })
        .await
        .unwrap()
        .unwrap();
    assert_eq!(l.case_id, "c");
    // j1's first case took 100 s.
    let l = s.lease("w", 60.0).await.unwrap().unwrap();
    assert_eq!(l.case_id, "a");
    s.complete("a", &l.lease_token, &done_in(100.0))
        .await
        .unwrap();
    let q = |left| LeaseQuery {
        worker: "w",
        job_id: Some("j1"),
        time_left_s: Some(left),
        ..Default::default()
    };
    assert!(s.lease_with(&q(50.0)).await.unwrap().is_none());
    assert_eq!(
        s.next_case_expected_secs(Some("j1")).await.unwrap(),
        Some(100.0)
    );
    assert_eq!(s.next_case_expected_secs(Some("j2")).await.unwrap(), None);
    assert_eq!(s.lease_with(&q(150.0)).await.unwrap().unwrap().case_id, "b");
}

#[sqlx::test(migrations = false)]
async fn slurm_arrays_and_open_cases(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j1", &["a", "b"], 3)).await.unwrap();
    s.add_slurm_array("j1", "42", 2).await.unwrap();
    let p = on(1);
    s.lease_with(&LeaseQuery {
        worker: "w",
        placement: &p,
        ..Default::default()
    })
    .await
    .unwrap()
    .unwrap();
    let open = s.open_cases().await.unwrap();
    assert_eq!(open.len(), 2);
    assert_eq!(open[0].state, wire::CaseState::Running);
    assert_eq!(open[0].slurm_job_id.as_deref(), Some("42"));
    assert_eq!(open[0].slurm_array_task_id, Some(1));
    assert_eq!(
        (open[1].state.as_str(), open[1].slurm_job_id.as_deref()),
        ("queued", None)
    );
    assert_eq!(s.attempts_on_slurm_job("42").await.unwrap(), 1);

    let active = s.active_slurm_arrays().await.unwrap();
    assert_eq!(active.len(), 1);
    s.update_slurm_array(active[0].id, 1, None).await.unwrap();
    assert_eq!(
        s.job_slurm_arrays("j1").await.unwrap()[0].live_tasks,
        Some(1)
    );
    s.update_slurm_array(active[0].id, 0, Some("cancelled"))
        .await
        .unwrap();
    assert!(s.active_slurm_arrays().await.unwrap().is_empty());
    let arrays = s.job_slurm_arrays("j1").await.unwrap();
    assert_eq!(arrays[0].state, "cancelled");
    assert!(arrays[0].ended_at.is_some());

    s.cancel_job("j1").await.unwrap();
    assert!(s.open_cases().await.unwrap().is_empty());
    assert_eq!(s.job_cancelled("j1").await.unwrap(), Some(true));
    s.delete_job("j1").await.unwrap();
    assert_eq!(s.job_cancelled("j1").await.unwrap(), None);
    // A deleted job's arrays stay until the launcher has dealt with them.
    assert_eq!(s.job_slurm_arrays("j1").await.unwrap().len(), 1);
}
