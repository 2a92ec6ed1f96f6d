//! Keeps a run's pool threads awake between its parallel sections.
//!
//! Why. A step has two short parallel sections (the pair pass, both of its phases in one,
//! and the per-particle pass), each tens of microseconds long, with serial work between them. A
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

use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;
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

/// Runs `f` once on every task, on up to `home.len() − 1` threads of the current pool, and
/// returns each thread's accumulator (from `init`), in thread order. Thread k starts on its
/// home run `tasks[home[k]..home[k + 1]]` and takes from its front; a thread that runs out
/// takes the last task of the nearest run that still has some. Contiguous home runs keep a
/// thread on the same particles from one pass to the next, so that what it wrote stays in
/// its core's cache; taking one task at a time from the back evens out what the cut
/// mispredicts and a core that the host slows down, to within one task. Which thread runs
/// a task changes no result: a caller that needs a fixed order keeps per-task output in the
/// task and folds it afterwards.
pub(crate) fn run_homes<T: Send, A: Send>(
    tasks: &mut [T],
    home: &[usize],
    init: &(impl Fn() -> A + Sync),
    f: &(impl Fn(&mut A, &mut T) + Sync),
) -> Vec<A> {
    run_phases(&mut [tasks], &[home], init, f)
}

/// [`run_homes`] over several phases of tasks in one parallel section, each phase with its
/// own home runs: a thread goes on to its runs of the next phase as soon as it finds no task
/// of this one left to claim, without waiting for the others to finish theirs. So a task of
/// a later phase can start while tasks of an earlier one still run; one that must not (it
/// writes what a running one writes) waits inside `f` for what it needs. That wait always
/// ends: when a thread starts a phase, every task of the earlier phases has been claimed by
/// a thread that is running it or has run it.
pub(crate) fn run_phases<T: Send, A: Send>(
    phases: &mut [&mut [T]],
    homes: &[&[usize]],
    init: &(impl Fn() -> A + Sync),
    f: &(impl Fn(&mut A, &mut T) + Sync),
) -> Vec<A> {
    let parts = homes
        .iter()
        .map(|h| h.len().saturating_sub(1))
        .max()
        .unwrap_or(0);
    if parts <= 1 {
        let mut a = init();
        for tasks in phases.iter_mut() {
            tasks.iter_mut().for_each(|t| f(&mut a, t));
        }
        return vec![a];
    }
    // Per phase and home run, its next task from the front and one past its last from the
    // back.
    let runs: Vec<Vec<AtomicU64>> = homes
        .iter()
        .map(|home| {
            home.windows(2)
                .map(|w| AtomicU64::new(pack(w[0], w[1])))
                .collect()
        })
        .collect();
    let cells: Vec<Vec<Mutex<&mut T>>> = phases
        .iter_mut()
        .map(|tasks| tasks.iter_mut().map(Mutex::new).collect())
        .collect();
    (0..parts)
        .into_par_iter()
        .with_max_len(1)
        .map(|k| {
            let mut a = init();
            for (runs, cells) in runs.iter().zip(&cells) {
                let run_one = |a: &mut A, b: usize| {
                    // A task is claimed once, so its lock is never contended nor poisoned by
                    // another claim; a panic inside `f` propagates through rayon before this
                    // could be seen.
                    if let Some(Ok(mut t)) = cells.get(b).map(Mutex::lock) {
                        f(a, &mut t);
                    }
                };
                while let Some(b) = runs.get(k).and_then(|run| claim(run, true)) {
                    run_one(&mut a, b);
                }
                for dist in 1..parts {
                    for other in [k + dist, k.wrapping_sub(dist)] {
                        if let Some(run) = runs.get(other) {
                            while let Some(b) = claim(run, false) {
                                run_one(&mut a, b);
                            }
                        }
                    }
                }
            }
            a
        })
        .collect()
}

fn pack(front: usize, back: usize) -> u64 {
    ((front as u64) << 32) | back as u64
}

/// Takes the next task of a run from its front (or its back), if it has one left.
fn claim(run: &AtomicU64, front: bool) -> Option<usize> {
    let mut cur = run.load(Ordering::Acquire);
    loop {
        let (f, b) = ((cur >> 32) as usize, (cur & 0xffff_ffff) as usize);
        if f >= b {
            return None;
        }
        let (next, got) = if front {
            (pack(f + 1, b), f)
        } else {
            (pack(f, b - 1), b - 1)
        };
        match run.compare_exchange_weak(cur, next, Ordering::AcqRel, Ordering::Acquire) {
            Ok(_) => return Some(got),
            Err(seen) => cur = seen,
        }
    }
}

/// Home runs (for [`run_homes`]) over `n_chunks` chunks of `chunk` particles, for a pass
/// that follows one whose threads started at the rows `rows` (its `parts + 1` bounds): each
/// bound moved to the nearest chunk boundary, so that a thread finds in its own cache what
/// it wrote in the pass before.
pub(crate) fn chunk_homes(rows: &[usize], chunk: usize, n_chunks: usize) -> Vec<usize> {
    let mut h: Vec<usize> = rows
        .iter()
        .map(|&r| ((r + chunk / 2) / chunk.max(1)).min(n_chunks))
        .collect();
    if let Some(last) = h.last_mut() {
        *last = n_chunks;
    }
    if let Some(first) = h.first_mut() {
        *first = 0;
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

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

    /// Every task runs exactly once, from any cut into home runs (empty ones included) and on
    /// any number of threads, and each thread's accumulator holds what it ran.
    #[test]
    fn run_homes_runs_every_task_once() {
        for (threads, home) in [
            (1, vec![0, 37]),
            (2, vec![0, 30, 37]),
            (2, vec![0, 0, 37]),
            (3, vec![0, 5, 5, 37]),
            (8, vec![0, 1, 2, 3, 4, 5, 6, 7, 37]),
        ] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let mut tasks: Vec<(usize, u32)> = (0..37).map(|b| (b, 0)).collect();
            let parts = pool.install(|| {
                run_homes(&mut tasks, &home, &Vec::new, &|ran: &mut Vec<usize>, t| {
                    t.1 += 1;
                    ran.push(t.0);
                })
            });
            assert_eq!(parts.len(), home.len() - 1, "{home:?}");
            assert!(tasks.iter().all(|t| t.1 == 1), "{home:?}: {tasks:?}");
            let mut ran: Vec<usize> = parts.into_iter().flatten().collect();
            ran.sort_unstable();
            assert_eq!(ran, (0..37).collect::<Vec<_>>(), "{home:?}");
        }
    }

    /// The cut of a pass over chunks follows the rows where the pass before started its
    /// threads, to the nearest chunk, and always spans all chunks.
    #[test]
    fn chunk_homes_round_to_the_nearest_chunk() {
        assert_eq!(chunk_homes(&[0, 7808], 256, 31), vec![0, 31]);
        assert_eq!(chunk_homes(&[0, 3900, 7808], 256, 31), vec![0, 15, 31]);
        assert_eq!(chunk_homes(&[0, 3850, 7808], 256, 31), vec![0, 15, 31]);
        assert_eq!(chunk_homes(&[0, 3830, 7808], 256, 31), vec![0, 15, 31]);
        assert_eq!(chunk_homes(&[0, 3700, 7808], 256, 31), vec![0, 14, 31]);
        assert_eq!(chunk_homes(&[0, 0], 256, 0), vec![0, 0]);
    }
}
