//! The server's own workers never see the user token: a local launcher whose "worker" is a
//! shell that writes its environment to a file, started by a server whose own environment
//! holds HOPPER_USER_TOKEN and a credential. (A file of its own: it sets a variable of the
//! test process.)
#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn local_workers_get_a_scrubbed_environment_and_their_own_token() {
    const USER: &str = "user-secret-in-the-environment";
    // Set before any other thread of this test binary reads the environment.
    std::env::set_var("HOPPER_USER_TOKEN", USER);
    std::env::set_var("AWS_SECRET_ACCESS_KEY", "cloud-credential");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("env.txt");
    let launcher = api::Launcher::Local(api::LocalLauncher {
        workers: 1,
        threads: 1,
        program: "/bin/sh".into(),
        // `sh -c SCRIPT FILE --api URL …`: $0 is the file.
        args: vec![
            "-c".into(),
            "env > \"$0.tmp\" && mv \"$0.tmp\" \"$0\"; exec sleep 60".into(),
            out.display().to_string(),
        ],
        bed_dir: dir.path().join("beds"),
    });
    let cfg = api::Config {
        user_token: Some(USER.into()),
        ..Default::default()
    };
    let server = api::start(
        &dir.path().join("env.db"),
        "127.0.0.1:0".parse().unwrap(),
        cfg,
        Some(launcher),
    )
    .await
    .unwrap();
    let t0 = Instant::now();
    while !out.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the worker never started"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let env = std::fs::read_to_string(&out).unwrap();
    server.shutdown().await;
    assert!(
        !env.contains(USER),
        "the user token reached the worker:\n{env}"
    );
    assert!(!env.contains("HOPPER_USER_TOKEN"), "{env}");
    assert!(!env.contains("cloud-credential"), "{env}");
    let token = env
        .lines()
        .find_map(|l| l.strip_prefix("HOPPER_WORKER_TOKEN="))
        .unwrap_or_else(|| panic!("no worker token in\n{env}"));
    assert_eq!(token.len(), 64, "a fresh 256-bit token: {token}");
    assert!(env.lines().any(|l| l.starts_with("PATH=")), "{env}");
}
