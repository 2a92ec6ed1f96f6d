//! The pair-force pass: every listed pair evaluated once (a half list), its force added to
//! both particles straight away, in parallel, with no locks and no per-pair buffer.
//!
//! Why this shape. A half list halves the contact arithmetic, but the force on the second
//! particle `j` must be written by whoever evaluates the pair. After the spatial sort the
//! particles are numbered along the grid, y slowest, so a row's `j` lie within about one
//! horizontal slab of `i` in index. The rows are cut into blocks at least that reach long
//! ([`crate::neighbor::block_bounds`]): a row of block b writes only into blocks b and b + 1.
//! The even blocks then write disjoint memory and run in parallel, then the odd ones, each as
//! soon as the two even blocks beside it are done (one parallel section, no barrier between
//! the phases); the few pairs that reach further (across the periodic boundary) are evaluated
//! last, in order. The
//! same blocks run in the same order on any number of threads — a thread only decides *who*
//! runs a block — so every sum is taken in one fixed order and trajectories are bit-identical
//! on 1 and on N threads.

mod batched;
mod scalar;
mod walls;
#[cfg(target_arch = "x86_64")]
mod wide;

use crate::config::SystemConfig;
use crate::contact::{eq31, hooke_history, ContactInput, Eq31, Law, Touch};
use crate::neighbor::{MinImage, NeighborList, Periods};
use crate::params::Friction;
use crate::Vec3;
use batched::*;
use scalar::*;
use std::sync::atomic::{AtomicBool, Ordering};
pub(crate) use walls::{walls_batched, WallChunk};

/// Where a body is and how big: all that the test "do these two touch?" reads, 32 bytes, so
/// that the neighbours of a slab of rows stay in the first-level cache while every listed
/// pair is tested. Refreshed from [`crate::Particles`] with [`Body`].
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(32))]
pub(crate) struct Sphere {
    pub x: Vec3,
    pub r: f64,
}
/// What a contact reads of one body besides its [`Sphere`], one 64-byte cache line, read only
/// for pairs that touch. Refreshed from [`crate::Particles`] before each force pass.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
pub(crate) struct Body {
    pub v: Vec3,
    /// Inverse mass; 0 for fixed grit.
    pub im: f64,
    pub w: Vec3,
    /// Inverse moment of inertia.
    pub ii: f64,
}
/// Force and torque summed on one body.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Acc {
    pub f: Vec3,
    pub t: Vec3,
}
/// Contacts touched and the largest overlap / d of a piece of the pass.
#[derive(Clone, Copy, Default)]
pub(crate) struct PassStats {
    pub contacts: usize,
    pub max_overlap_over_d: f64,
}
impl PassStats {
    fn merge(self, o: PassStats) -> PassStats {
        PassStats {
            contacts: self.contacts + o.contacts,
            max_overlap_over_d: self.max_overlap_over_d.max(o.max_overlap_over_d),
        }
    }
}
/// The read-only inputs of the pass.
struct Kernel<'a> {
    spheres: &'a [Sphere],
    bodies: &'a [Body],
    offsets: &'a [u32],
    split: &'a [u32],
    js: &'a [u32],
    /// The row of each entry.
    row_of: &'a [u32],
    cfg: &'a SystemConfig,
    image: MinImage,
    has_roll_hist: bool,
    /// List the near entries in AVX-512 registers ([`wide`]); set only where the CPU can.
    wide: bool,
}
/// A view of `acc`, `shear` and `roll` that starts at `acc_base` / `entry_base`.
struct Out<'s> {
    acc: &'s mut [Acc],
    acc_base: usize,
    shear: &'s mut [Vec3],
    roll: &'s mut [Vec3],
    entry_base: usize,
}
/// How the batched kernel lists the pairs: both ways give bit-identical forces.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Listing {
    /// The widest this CPU has (AVX-512 where present).
    #[default]
    Fastest,
    /// One pair at a time, on every CPU: the reference the wide listing is tested against.
    Portable,
}
impl Listing {
    /// Whether [`Listing::Fastest`] is the AVX-512 listing on this CPU.
    pub fn fastest_is_wide() -> bool {
        wide_available()
    }
    /// Whether a pass with this choice lists plain pairs in AVX-512 registers: the one rule
    /// that the pair pass follows and that [`crate::System::listing_in_use`] reports.
    pub(crate) fn runs_wide(self) -> bool {
        self == Listing::Fastest && wide_available()
    }
}
/// Whether the CPU runs the AVX-512 listing (detected once; cheap after).
fn wide_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        wide::available()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
/// Whether contacts carry more than eq 3.1 (rolling resistance or adhesion): such contacts go
/// through the scalar kernels with the extensions, plain ones through the batched kernels.
pub(crate) fn has_extensions(cfg: &SystemConfig) -> bool {
    cfg.rolling.is_on() || cfg.adhesion.surface_energy_j_m2 > 0.0
}
/// Pair forces of every listed pair into `acc` (zeroed by the caller), with the history in
/// `nl` updated. With rolling resistance or adhesion on, rows go through the scalar kernel
/// with the extensions ([`row`]); without them, through the batched plain eq 3.1.
pub(crate) fn pair_pass(
    spheres: &[Sphere],
    bodies: &[Body],
    acc: &mut [Acc],
    nl: &mut NeighborList,
    cfg: &SystemConfig,
    periods: Periods,
    listing: Listing,
) -> (PassStats, Vec<usize>) {
    // Extensions go through the scalar path; eq 3.1 alone through the batched one.
    let ext = has_extensions(cfg);
    let NeighborList {
        offsets,
        j: js,
        row_of,
        shear,
        roll,
        split,
        far_rows,
        blocks,
        block_weight,
        ..
    } = nl;
    let k = Kernel {
        spheres,
        bodies,
        offsets,
        split,
        js,
        row_of,
        cfg,
        image: MinImage::new(&periods),
        has_roll_hist: !roll.is_empty(),
        wide: listing.runs_wide(),
    };
    let m = blocks.len().saturating_sub(1);
    // The even blocks, then the odd ones, each phase cut into home runs per thread; within
    // a run the costliest first, so that what is left to run when a thread runs dry is a
    // cheap block (on one thread there is no end to even out, and the order is ascending).
    let threads = rayon::current_num_threads();
    let mut phases: [Vec<Block>; 2] = [0, 1].map(|phase| {
        (phase..m)
            .step_by(2)
            .map(|b| Block {
                b,
                rows: blocks[b]..blocks[b + 1],
                weight: block_weight[b],
            })
            .collect()
    });
    let homes = phases.each_ref().map(|p| home_split(p, threads));
    // Where each thread's rows start, for the per-particle pass after this one.
    let end = blocks.last().copied().unwrap_or(0);
    let home_rows: Vec<usize> = homes[0]
        .iter()
        .map(|&h| phases[0].get(h).map_or(end, |t| t.rows.start))
        .collect();
    for (tasks, home) in phases.iter_mut().zip(&homes) {
        for w in home.windows(2).filter(|_| home.len() > 2) {
            tasks[w[0]..w[1]].sort_by_key(|t| std::cmp::Reverse(t.weight));
        }
    }
    let shared = Shared::new(acc, shear, roll, k.has_roll_hist);
    let kr = &k;
    let [even, odd] = &mut phases;
    let mut stats = run_split([even, odd], &homes, m, &|t: &Block| {
        let mut s = PassStats::default();
        let acc_range = (blocks[t.b], blocks[(t.b + 2).min(m)]);
        let entry_range = (
            kr.offsets[blocks[t.b]] as usize,
            kr.offsets[blocks[t.b + 1]] as usize,
        );
        // SAFETY: block b writes only the bodies of blocks b and b + 1 (`block_bounds`) and
        // the entries of its own rows. The entries of two blocks never overlap. `run_split`
        // runs an odd block only once both even blocks beside it have finished, and the
        // blocks of one parity write disjoint bodies; so no two blocks that run at once
        // write the same body (proved in `Shared::out`'s comment, tested by
        // `run_split_runs_every_block_once_after_its_neighbours`).
        #[allow(unsafe_code)]
        let mut out = unsafe { shared.out(acc_range, entry_range) };
        if ext {
            for i in t.rows.clone() {
                let range = kr.offsets[i] as usize..kr.split[i] as usize;
                row(kr, i, range, &mut out, &mut s);
            }
        } else {
            rows_batched(kr, Rows::Near(t.rows.clone()), &mut out, &mut s);
        }
        s
    });
    // The far entries, in row order, on one thread.
    let (acc, shear, roll) = shared.into_inner();
    let mut out = Out {
        acc,
        acc_base: 0,
        shear,
        roll,
        entry_base: 0,
    };
    if ext {
        for &i in far_rows.iter() {
            let i = i as usize;
            let range = k.split[i] as usize..k.offsets[i + 1] as usize;
            row(&k, i, range, &mut out, &mut stats);
        }
    } else {
        rows_batched(&k, Rows::Far(far_rows), &mut out, &mut stats);
    }
    (stats, home_rows)
}
/// One block of rows of the pair pass.
struct Block {
    b: usize,
    rows: std::ops::Range<usize>,
    /// Its expected cost, for splitting a phase between threads.
    weight: usize,
}
/// Where each of up to `threads` threads starts on `tasks` (ascending blocks): contiguous
/// home runs of about equal expected cost (`NeighborList::block_weight`), as the `home`
/// bounds of [`crate::team::run_phases`]. Contiguous runs keep a thread on the same particles
/// in both phases, and on the same ones in the per-particle pass after them, which is cut
/// at the same rows.
fn home_split(tasks: &[Block], threads: usize) -> Vec<usize> {
    if threads <= 1 || tasks.len() <= 1 {
        return vec![0, tasks.len()];
    }
    home_runs(
        &tasks.iter().map(|t| t.weight).collect::<Vec<_>>(),
        threads.min(tasks.len()),
    )
}
/// Runs the even blocks and then the odd ones of `m` blocks from the `homes` runs of
/// [`home_split`], in one parallel section ([`crate::team::run_phases`]): a thread that finds
/// no even block left goes on to odd ones, each once both even blocks beside it (b − 1 and
/// b + 1) have finished, instead of every thread waiting for the last even block. The sums
/// of every body are so taken in the order of two separate phases: its block's and the
/// block before's, even first. Which thread runs a block does not change any result, and
/// the statistics are a sum and a maximum, the same in any order.
fn run_split(
    [even, odd]: [&mut [Block]; 2],
    homes: &[Vec<usize>; 2],
    m: usize,
    f: &(impl Fn(&Block) -> PassStats + Sync),
) -> PassStats {
    let done: Vec<AtomicBool> = (0..m).map(|_| AtomicBool::new(false)).collect();
    let wait = |b: usize| {
        if let Some(d) = done.get(b) {
            let mut spins = 0u32;
            while !d.load(Ordering::Acquire) {
                spins += 1;
                if spins < 1 << 12 {
                    std::hint::spin_loop();
                } else {
                    std::thread::yield_now();
                }
            }
        }
    };
    let homes = [homes[0].as_slice(), homes[1].as_slice()];
    crate::team::run_phases(
        &mut [even, odd],
        &homes,
        &PassStats::default,
        &|s: &mut PassStats, t: &mut Block| {
            if t.b % 2 == 1 {
                wait(t.b - 1);
                wait(t.b + 1);
            }
            *s = s.merge(f(t));
            done[t.b].store(true, Ordering::Release);
        },
    )
    .into_iter()
    .fold(PassStats::default(), PassStats::merge)
}
/// The arrays the blocks of the pair pass write, shared by the blocks that run at once:
/// each takes its own window with [`Shared::out`].
struct Shared<'s> {
    acc: *mut Acc,
    acc_len: usize,
    shear: *mut Vec3,
    roll: *mut Vec3,
    entries: usize,
    has_roll: bool,
    _arrays: std::marker::PhantomData<&'s mut [Acc]>,
}
// SAFETY: `Shared` hands out windows of arrays that are `Send` (plain numbers); which
// windows may be live at once is `Shared::out`'s contract.
#[allow(unsafe_code)]
unsafe impl Sync for Shared<'_> {}
impl<'s> Shared<'s> {
    fn new(
        acc: &'s mut [Acc],
        shear: &'s mut [Vec3],
        roll: &'s mut [Vec3],
        has_roll: bool,
    ) -> Self {
        debug_assert!(!has_roll || roll.len() == shear.len());
        Shared {
            acc_len: acc.len(),
            acc: acc.as_mut_ptr(),
            entries: shear.len(),
            shear: shear.as_mut_ptr(),
            roll: if has_roll {
                roll.as_mut_ptr()
            } else {
                std::ptr::null_mut()
            },
            has_roll,
            _arrays: std::marker::PhantomData,
        }
    }
    /// The window of bodies `acc` and of entries `entries` (half-open index ranges).
    ///
    /// # Safety
    /// While the returned `Out` lives, no other `Out` of this `Shared` may overlap it in
    /// bodies or in entries. The pair pass keeps this so: block b's windows are the bodies of
    /// blocks b and b + 1 and the entries of block b's rows, so two even blocks (or two odd
    /// ones) never overlap, an odd block b overlaps only the even blocks b − 1 and b + 1,
    /// and [`run_split`] starts it only after both have finished (their `Out`s dropped, the
    /// `Release` store of `done` after them, the `Acquire` load before it).
    #[allow(unsafe_code)]
    unsafe fn out(&self, acc: (usize, usize), entries: (usize, usize)) -> Out<'_> {
        assert!(acc.0 <= acc.1 && acc.1 <= self.acc_len, "bodies {acc:?}");
        assert!(
            entries.0 <= entries.1 && entries.1 <= self.entries,
            "entries {entries:?}"
        );
        let n = entries.1 - entries.0;
        // SAFETY: in bounds (asserted), from one live `&mut` each; not aliased by the
        // caller's contract above.
        unsafe {
            Out {
                acc: std::slice::from_raw_parts_mut(self.acc.add(acc.0), acc.1 - acc.0),
                acc_base: acc.0,
                shear: std::slice::from_raw_parts_mut(self.shear.add(entries.0), n),
                roll: if self.has_roll {
                    std::slice::from_raw_parts_mut(self.roll.add(entries.0), n)
                } else {
                    &mut []
                },
                entry_base: entries.0,
            }
        }
    }
    /// The whole arrays again, once no window is live.
    fn into_inner(self) -> (&'s mut [Acc], &'s mut [Vec3], &'s mut [Vec3]) {
        // SAFETY: `self` is consumed, so no window can be taken from it any more, and the
        // windows taken borrowed it, so none outlives this call; the pointers and lengths
        // came from these slices, which `'s` keeps alive.
        #[allow(unsafe_code)]
        unsafe {
            (
                std::slice::from_raw_parts_mut(self.acc, self.acc_len),
                std::slice::from_raw_parts_mut(self.shear, self.entries),
                if self.has_roll {
                    std::slice::from_raw_parts_mut(self.roll, self.entries)
                } else {
                    &mut []
                },
            )
        }
    }
}
/// Cuts blocks of cost `weights` into `parts` contiguous runs of about equal cost (each one
/// block at least): the `parts + 1` bounds.
fn home_runs(weights: &[usize], parts: usize) -> Vec<usize> {
    let total: usize = weights.iter().sum();
    let mut bounds = vec![0];
    let mut acc = 0;
    for (b, &w) in weights.iter().enumerate() {
        let k = bounds.len();
        if k == parts {
            break;
        }
        // Close run k − 1 before block b once its cost reaches its share, keeping a block
        // for each run still to come.
        let target = total * k / parts;
        let last = *bounds.last().unwrap_or(&0);
        if b > last && (acc + w / 2 >= target || weights.len() - b <= parts - k) {
            bounds.push(b);
        }
        acc += w;
    }
    while bounds.len() < parts {
        let next = bounds.last().map_or(0, |&l| l + 1);
        bounds.push(next.min(weights.len()));
    }
    bounds.push(weights.len());
    bounds
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbor::block_bounds;
    use std::sync::Mutex;

    /// A row of block b writes below the end of block b + 1.
    #[test]
    fn rows_write_no_further_than_the_next_block() {
        let cases: Vec<Vec<usize>> = vec![
            (0..1000)
                .map(|i| (i + 1 + (i * 37) % 300).min(1000))
                .collect(),
            (0..50).map(|i| i + 1).collect(),
            vec![5, 5, 5, 5, 5],
            vec![],
        ];
        for w in cases {
            let b = block_bounds(&w, 16);
            assert_eq!((b[0], *b.last().unwrap_or(&1)), (0, w.len()));
            assert!(b.windows(2).all(|p| p[1] > p[0] || w.is_empty()), "{b:?}");
            for k in 0..b.len() - 1 {
                let limit = b[(k + 2).min(b.len() - 1)];
                for i in b[k]..b[k + 1] {
                    assert!(w[i] <= limit, "row {i} of block {k} writes to {}", w[i]);
                }
            }
        }
    }

    #[test]
    fn home_runs_cut_contiguous_runs_of_about_equal_cost() {
        let weights: Vec<usize> = (0..40).map(|b| 10 + (b * 7919) % 50).collect();
        let total: usize = weights.iter().sum();
        for parts in [1, 2, 3, 7, 40] {
            let h = home_runs(&weights, parts);
            assert_eq!(h.len(), parts + 1, "{parts}: {h:?}");
            assert_eq!((h[0], h[parts]), (0, weights.len()));
            assert!(h.windows(2).all(|w| w[1] > w[0]), "{parts}: {h:?}");
            let widest = weights.iter().max().copied().unwrap_or(0);
            for w in h.windows(2) {
                let cost: usize = weights[w[0]..w[1]].iter().sum();
                assert!(cost.abs_diff(total / parts) <= widest, "{parts}: {h:?}");
            }
        }
        // More runs than blocks: the bounds stay within the blocks.
        assert_eq!(home_runs(&[5, 5], 2), vec![0, 1, 2]);
    }

    /// Every block is run exactly once, whatever the number of threads and however the
    /// threads steal from each other; and no odd block starts before both even blocks
    /// beside it have finished (what makes the blocks that run at once write disjoint
    /// memory).
    #[test]
    fn run_split_runs_every_block_once_after_its_neighbours() {
        let weights: Vec<usize> = (0..37).map(|b| 1 + (b * 31) % 17).collect();
        let m = weights.len();
        for threads in [1, 2, 3, 8] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let mut phases: [Vec<Block>; 2] = [0, 1].map(|phase| {
                (phase..m)
                    .step_by(2)
                    .map(|b| Block {
                        b,
                        rows: b..b + 1,
                        weight: weights[b],
                    })
                    .collect()
            });
            // Each block's start and end on one clock, a counter.
            let clock = std::sync::atomic::AtomicUsize::new(0);
            let spans = Mutex::new(vec![(usize::MAX, usize::MAX); m]);
            let stats = pool.install(|| {
                let homes = phases.each_ref().map(|p| home_split(p, threads));
                let [even, odd] = &mut phases;
                run_split([even, odd], &homes, m, &|t: &Block| {
                    let start = clock.fetch_add(1, Ordering::SeqCst);
                    // Long enough that a neighbour still running would be seen.
                    std::thread::sleep(std::time::Duration::from_micros(50 * t.weight as u64));
                    let end = clock.fetch_add(1, Ordering::SeqCst);
                    let mut s = spans.lock().expect("lock");
                    assert_eq!(s[t.b], (usize::MAX, usize::MAX), "block {} ran twice", t.b);
                    s[t.b] = (start, end);
                    PassStats {
                        contacts: t.weight,
                        max_overlap_over_d: t.rows.start as f64,
                    }
                })
            });
            let spans = spans.into_inner().expect("lock");
            assert!(
                spans.iter().all(|s| s.0 != usize::MAX),
                "{threads} threads: {spans:?}"
            );
            for b in (1..m).step_by(2) {
                for e in [b - 1, b + 1].into_iter().filter(|&e| e < m) {
                    assert!(
                        spans[e].1 < spans[b].0,
                        "{threads} threads: odd block {b} {:?} began before even block {e} {:?} ended",
                        spans[b],
                        spans[e]
                    );
                }
            }
            assert_eq!(stats.contacts, weights.iter().sum::<usize>());
            assert_eq!(stats.max_overlap_over_d, (m - 1) as f64);
        }
    }
}
