//! The API's life on one database file (issue 16): a second API on the same file is refused,
//! and a restart after more than a lease keeps the cases that ran on through the outage.
#![allow(clippy::unwrap_used)]

use std::net::SocketAddr;
use std::time::Duration;

fn config(lease_secs: f64) -> api::Config {
    api::Config {
        lease_secs,
        ..api::Config::default()
    }
}

fn loopback() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

#[tokio::test]
async fn a_second_api_on_the_same_database_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("one.db");
    let first = api::start(&db, loopback(), config(30.0), None)
        .await
        .unwrap();
    let second = api::start(&db, loopback(), config(30.0), None).await;
    let err = format!("{:#}", second.err().expect("a second API must be refused"));
    assert!(err.contains("another hopper API is serving"), "{err}");
    // Nothing the first one stored was touched, and once it stops the file is free again.
    assert_eq!(first.state.sched.store.job_total().await.unwrap(), 0);
    first.shutdown().await;
    let again = api::start(&db, loopback(), config(30.0), None)
        .await
        .unwrap();
    again.shutdown().await;
}

#[tokio::test]
async fn a_restart_after_more_than_a_lease_keeps_the_running_cases() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("restart.db");
    let lease = 1.0;
    let server = api::start(&db, loopback(), config(lease), None)
        .await
        .unwrap();
    let req: calib::JobRequest =
        serde_json::from_value(serde_json::json!({"preset": "smoke", "grid": {"mu_g": [0.1]}}))
            .unwrap();
    scheduler::submit(&server.state.sched, &req).await.unwrap();
    let l = server
        .state
        .sched
        .store
        .lease("w", lease)
        .await
        .unwrap()
        .unwrap();
    server.shutdown().await;
    // The API is away for 2.5 leases; the worker keeps computing and cannot heartbeat.
    tokio::time::sleep(Duration::from_secs_f64(2.5 * lease)).await;
    let server = api::start(&db, loopback(), config(lease), None)
        .await
        .unwrap();
    // Housekeeping runs every lease/3: give it two rounds before the worker's next heartbeat.
    tokio::time::sleep(Duration::from_secs_f64(0.8 * lease)).await;
    let hb = server
        .state
        .sched
        .store
        .heartbeat(
            &l.case_id,
            &l.lease_token,
            lease,
            Some(0.5),
            Some("measuring"),
        )
        .await
        .unwrap();
    assert_eq!(hb, store::HeartbeatOutcome::Renewed);
    let c = server.state.sched.store.get_case(&l.case_id).await.unwrap();
    assert_eq!((c.state.as_str(), c.attempts), ("running", 1));
    // A worker that never comes back loses the lease after the grace period, and its case is
    // queued again without spending an attempt.
    tokio::time::sleep(Duration::from_secs_f64(2.0 * lease)).await;
    server.state.sched.store.reap(store::now()).await.unwrap();
    let c = server.state.sched.store.get_case(&l.case_id).await.unwrap();
    assert_eq!(c.state, wire::CaseState::Queued);
    server.shutdown().await;
}

/// A client that opens a connection and never finishes its headers is cut off after the
/// header read timeout; connections past the cap wait until one closes.
#[tokio::test]
async fn slow_headers_are_cut_off_and_connections_are_capped() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let dir = tempfile::tempdir().unwrap();
    let config = api::Config {
        limits: api::serve::Limits {
            header_read_timeout: Duration::from_millis(500),
            max_connections: 2,
            ..api::serve::Limits::default()
        },
        ..config(30.0)
    };
    let server = api::start(&dir.path().join("limits.db"), loopback(), config, None)
        .await
        .unwrap();
    let addr = server.addr;
    let mut slow = tokio::net::TcpStream::connect(addr).await.unwrap();
    slow.write_all(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        .await
        .unwrap();
    let mut buf = Vec::new();
    let read = tokio::time::timeout(Duration::from_secs(5), slow.read_to_end(&mut buf)).await;
    assert!(
        read.is_ok(),
        "a connection with unfinished headers stayed open"
    );
    let text = String::from_utf8_lossy(&buf);
    assert!(!text.contains("200 OK"), "{text}");

    // Two idle connections hold the two slots; a third is served only once one closes.
    let a = tokio::net::TcpStream::connect(addr).await.unwrap();
    let b = tokio::net::TcpStream::connect(addr).await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    let mut third = tokio::net::TcpStream::connect(addr).await.unwrap();
    third
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut answer = Vec::new();
    let early =
        tokio::time::timeout(Duration::from_millis(300), third.read_to_end(&mut answer)).await;
    assert!(early.is_err(), "served past the connection cap: {answer:?}");
    drop(a);
    let late = tokio::time::timeout(Duration::from_secs(5), third.read_to_end(&mut answer)).await;
    assert!(late.is_ok(), "not served after a slot freed");
    assert!(String::from_utf8_lossy(&answer).contains("200 OK"));
    drop(b);
    server.shutdown().await;
}
