//! The API as its own OS process for the end-to-end tests that kill it (`kill -9`) and
//! start it again on the same database and port: `api::start`, as `hopper serve` runs it,
//! without local workers (the test starts and kills those itself).
//!
//! `e2e-api DB ADDR LEASE_SECS` prints `listening on URL` once it serves.

use std::io::Write;

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let mut args = std::env::args().skip(1);
    let (Some(db), Some(addr), Some(lease)) = (args.next(), args.next(), args.next()) else {
        anyhow::bail!("usage: e2e-api DB ADDR LEASE_SECS");
    };
    let config = api::Config {
        lease_secs: lease.parse()?,
        ..api::Config::default()
    };
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        let server = api::start(db.as_ref(), addr.parse()?, config, None).await?;
        println!("listening on {}", server.url());
        std::io::stdout().flush()?;
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
        term.recv().await;
        server.shutdown().await;
        Ok(())
    })
}
