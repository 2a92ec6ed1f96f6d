//! Keeps a run's pool threads awake between its parallel sections.
//!
//! Why. A step has three short parallel sections (the two phases of the pair pass and the
//! per-particle pass), each tens of microseconds long, with serial work between them. A
//! rayon worker that finds no work for about twenty microseconds goes to sleep, and waking it
//! costs another 30–80 µs on a virtual machine: measured on the 2-core development machine,
//! a `join` of two 60 µs halves separated by 20 µs of serial work took 121 µs instead of 80.
//! That was a quarter of the two-thread pair pass. MPI codes avoid it by busy-polling; here,
//! for the length of one [`crate::System::run`] call, every other thread of the pool runs a
//! keep-alive job that takes any pending rayon job at once ([`rayon::yield_now`]) and
//! otherwise yields the core to the OS scheduler without ever sleeping.
//!
//! Which thread runs which job is all this changes: results do not depend on it.
//!
//! Deadlock-freedom. A keep-alive returns only when the run is over, so it must never sit
//! on a stack above a job that the run waits for. Every keep-alive therefore starts on an
//! idle thread before the run pushes any job: the run waits until all of them have started
//! (and if that has not happened within [`START_TIMEOUT`], cancels them and runs without).
//! One that starts late, or on the run's own thread, returns at once.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// How long a run waits for the pool's other threads to pick their keep-alive jobs up.
const START_TIMEOUT: Duration = Duration::from_millis(20);

/// Runs `body` on the current thread of a pool of `threads` threads (call it inside the
/// pool's `install`), with the other threads kept awake until it returns.
pub(crate) fn with_awake_pool<R>(threads: usize, body: impl FnOnce() -> R + Send) -> R
where
    R: Send,
{
    if threads < 2 {
        return body();
    }
    let started = AtomicUsize::new(0);
    let done = AtomicBool::new(false);
    let main = rayon::current_thread_index();
    rayon::scope(|s| {
        for _ in 1..threads {
            s.spawn(|_| keep_alive(&started, &done, main));
        }
        let t0 = Instant::now();
        while started.load(Ordering::Acquire) < threads - 1 {
            if t0.elapsed() > START_TIMEOUT {
                // Cancel: a keep-alive that starts from now on returns at once.
                done.store(true, Ordering::Release);
                break;
            }
            std::hint::spin_loop();
        }
        let out = body();
        done.store(true, Ordering::Release);
        out
    })
}

/// Takes pending jobs of the pool as soon as they appear, until `done`.
fn keep_alive(started: &AtomicUsize, done: &AtomicBool, main: Option<usize>) {
    if rayon::current_thread_index() == main || done.load(Ordering::Acquire) {
        return;
    }
    started.fetch_add(1, Ordering::AcqRel);
    while !done.load(Ordering::Acquire) {
        if rayon::yield_now() != Some(rayon::Yield::Executed) {
            std::thread::yield_now();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    /// Parallel work inside the body runs, on every thread of the pool, and the call
    /// returns (no keep-alive is left spinning on the stack of a job the body waits for).
    #[test]
    fn body_runs_parallel_work_and_returns() {
        for threads in [1, 2, 4] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let sum: u64 = pool.install(|| {
                with_awake_pool(threads, || {
                    (0..200)
                        .map(|_| (0..10_000u64).into_par_iter().map(|x| x % 7).sum::<u64>())
                        .sum()
                })
            });
            let one: u64 = (0..10_000u64).map(|x| x % 7).sum();
            assert_eq!(sum, 200 * one, "threads {threads}");
        }
    }
}
