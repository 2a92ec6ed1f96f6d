//! What the CLI's tests share: `hopper serve` as a real process on a free port.
#![allow(clippy::unwrap_used)]

use std::io::BufRead;
use std::process::{Command, Stdio};

/// A child process killed (and reaped) when dropped.
pub struct Kill(pub std::process::Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `hopper serve` on port 0 over `db` with `workers` local worker processes (run in
/// `db`'s directory, so their bed cache is beside it); returns the process and its base URL,
/// read from the line it prints once listening.
pub fn serve(db: &std::path::Path, workers: usize) -> (Kill, String) {
    let mut serve = Command::new(env!("CARGO_BIN_EXE_hopper"))
        .args(["serve", "--bind", "127.0.0.1:0", "--workers"])
        .arg(workers.to_string())
        .arg("--db")
        .arg(db)
        .current_dir(db.parent().unwrap())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = serve.stdout.take().unwrap();
    let child = Kill(serve);
    let mut line = String::new();
    std::io::BufReader::new(stdout)
        .read_line(&mut line)
        .unwrap();
    let base = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("hopper serve said {line:?}"))
        .to_string();
    (child, base)
}
