//! Pages and aggregates for the dashboard: jobs and cases in pages, per-job sums in one query,
//! a profile without its result, and a read-only store that reads but cannot write.
#![allow(clippy::unwrap_used)]

use crate::common;

use store::{DoneResult, Outcome, Store};

fn job(id: &str, cases: &[&str]) -> store::NewJob {
    common::job(id, cases, 3)
}

fn done(wall: f64) -> Outcome {
    Outcome::Done(DoneResult {
        result_json: "{}".into(),
        profile_csv: "r_cm,theta_deg,vr_cm_s\n4,1,50\n".into(),
        mass_flow_g_s: 200.0,
        wall_time_s: wall,
        ..Default::default()
    })
}

#[sqlx::test(migrations = false)]
async fn aggregates_pages_and_profiles(pool: sqlx::SqlitePool) {
    let s = Store::from_pool(pool).await.unwrap();
    s.create_job(&job("j1", &["a", "b", "c"])).await.unwrap();
    s.create_job(&job("j2", &["c", "d"])).await.unwrap();
    s.create_job(&job("j3", &[])).await.unwrap();
    // a done in 10 s, b running at 40 %, c and d queued.
    let la = s.lease("w", 60.0).await.unwrap().unwrap();
    assert_eq!(la.case_id, "a");
    s.complete("a", &la.lease_token, &done(10.0)).await.unwrap();
    let lb = s.lease("w", 60.0).await.unwrap().unwrap();
    s.heartbeat("b", &lb.lease_token, 60.0, Some(0.4), None)
        .await
        .unwrap();

    let ids: Vec<String> = ["j1", "j2", "j3"].map(String::from).into();
    let agg = s.job_aggregates(&ids).await.unwrap();
    let j1 = agg["j1"];
    assert_eq!(
        (j1.counts.done, j1.counts.running, j1.counts.queued),
        (1, 1, 1)
    );
    assert!((j1.running_progress - 0.4).abs() < 1e-12);
    assert_eq!((j1.done_wall_sum_s, j1.done_wall_n), (10.0, 1));
    assert_eq!(agg["j2"].counts.queued, 2);
    assert_eq!(agg["j3"].counts.total(), 0, "a job without cases is listed");
    // The same counts as the per-job query.
    assert_eq!(j1.counts, s.job_counts("j1").await.unwrap());

    let first = s.list_jobs_page(2, 0).await.unwrap();
    let rest = s.list_jobs_page(2, 2).await.unwrap();
    assert_eq!((first.len(), rest.len()), (2, 1));
    assert!(first.iter().all(|j| j.id != rest[0].id));

    let page = s.job_cases_page("j1", 2, 1).await.unwrap();
    let ords: Vec<i64> = page.iter().map(|r| r.ord).collect();
    assert_eq!(ords, [1, 2]);

    assert!(s
        .case_profile_csv("a")
        .await
        .unwrap()
        .unwrap()
        .starts_with("r_cm"));
    assert_eq!(s.case_profile_csv("b").await.unwrap(), None);
    assert!(matches!(
        s.case_profile_csv("zz").await,
        Err(store::Error::NotFound(_))
    ));
}

#[tokio::test]
async fn read_only_store_reads_and_refuses_writes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.db");
    let s = Store::open(&path).await.unwrap();
    s.create_job(&job("j1", &["a"])).await.unwrap();
    s.close().await;
    let ro = Store::open_read_only(&path).await.unwrap();
    assert_eq!(ro.job_counts("j1").await.unwrap().queued, 1);
    assert!(ro.create_job(&job("j2", &["b"])).await.is_err());
    assert_eq!(ro.job_total().await.unwrap(), 1);
}
