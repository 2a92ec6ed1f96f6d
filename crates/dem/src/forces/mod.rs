//! The pair-force pass: every listed pair evaluated once (a half list), its force added to
//! both particles straight away, in parallel, with no locks and no per-pair buffer.
//!
//! Why this shape. A half list halves the contact arithmetic, but the force on the second
//! particle `j` must be written by whoever evaluates the pair. After the spatial sort the
//! particles are numbered along the grid, y slowest, so a row's `j` lie within about one
//! horizontal slab of `i` in index. The rows are cut into blocks at least that reach long
//! ([`crate::neighbor::block_bounds`]): a row of block b writes only into blocks b and b + 1.
//! The even blocks then write disjoint memory and run in parallel, then the odd ones; the few
//! pairs that reach further (across the periodic boundary) are evaluated last, in order. The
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
use crate::slices::split_ranges;
use crate::Vec3;
use batched::*;
use scalar::*;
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
    let mut stats = PassStats::default();
    let mut home_rows = vec![0, blocks.last().copied().unwrap_or(0)];
    for phase in 0..2 {
        let tasks: Vec<usize> = (phase..m).step_by(2).collect();
        if tasks.is_empty() {
            continue;
        }
        // Block b writes bodies [start(b), end(b + 1)) and owns the entries of its rows.
        let acc_ranges: Vec<(usize, usize)> = tasks
            .iter()
            .map(|&b| (blocks[b], blocks[(b + 2).min(m)]))
            .collect();
        let entry_ranges: Vec<(usize, usize)> = tasks
            .iter()
            .map(|&b| (offsets[blocks[b]] as usize, offsets[blocks[b + 1]] as usize))
            .collect();
        let acc_parts = split_ranges(acc, &acc_ranges);
        let shear_parts = split_ranges(shear, &entry_ranges);
        let roll_parts = if k.has_roll_hist {
            split_ranges(roll, &entry_ranges)
        } else {
            tasks.iter().map(|_| <&mut [Vec3]>::default()).collect()
        };
        let kr = &k;
        let mut work: Vec<Task<'_>> = tasks
            .iter()
            .zip(acc_parts)
            .zip(shear_parts)
            .zip(roll_parts)
            .zip(acc_ranges.iter().zip(&entry_ranges))
            .map(
                |((((&b, acc), shear), roll), (&(acc_base, _), &(entry_base, _)))| Task {
                    rows: blocks[b]..blocks[b + 1],
                    weight: block_weight[b],
                    out: Out {
                        acc,
                        acc_base,
                        shear,
                        roll,
                        entry_base,
                    },
                },
            )
            .collect();
        let threads = rayon::current_num_threads();
        let home = home_split(&work, threads);
        if phase == 0 {
            // Where each thread's rows start, for the per-particle pass after this one.
            home_rows = home
                .iter()
                .map(|&h| work.get(h).map_or(home_rows[1], |t| t.rows.start))
                .collect();
        }
        // Each thread takes its own blocks from the front and others' from the back: the
        // costliest first, so that what is left to run when a thread runs dry is a cheap
        // block. The blocks of a phase write disjoint memory, so their order changes nothing.
        // (On one thread there is no end to even out.)
        for w in home.windows(2).filter(|_| home.len() > 2) {
            work[w[0]..w[1]].sort_by_key(|t| std::cmp::Reverse(t.weight));
        }
        let part = run_split(&mut work, &home, &|t: &mut Task<'_>| {
            let mut s = PassStats::default();
            if ext {
                for i in t.rows.clone() {
                    let range = kr.offsets[i] as usize..kr.split[i] as usize;
                    row(kr, i, range, &mut t.out, &mut s);
                }
            } else {
                rows_batched(kr, Rows::Near(t.rows.clone()), &mut t.out, &mut s);
            }
            s
        });
        stats = stats.merge(part);
    }
    // The far entries, in row order, on one thread.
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
/// One block of a phase: its rows and what it may write.
struct Task<'s> {
    rows: std::ops::Range<usize>,
    /// Its expected cost, for splitting a phase between threads.
    weight: usize,
    out: Out<'s>,
}
/// Where each of up to `threads` threads starts on `tasks` (ascending blocks): contiguous
/// home runs of about equal expected cost (`NeighborList::block_weight`), as the `home`
/// bounds of [`crate::team::run_homes`]. Contiguous runs keep a thread on the same particles
/// in both phases, and on the same ones in the per-particle pass after them, which is cut
/// at the same rows.
fn home_split(tasks: &[Task<'_>], threads: usize) -> Vec<usize> {
    if threads <= 1 || tasks.len() <= 1 {
        return vec![0, tasks.len()];
    }
    home_runs(
        &tasks.iter().map(|t| t.weight).collect::<Vec<_>>(),
        threads.min(tasks.len()),
    )
}
/// Runs `tasks` from the `home` runs of [`home_split`] (see [`crate::team::run_homes`]).
/// Which thread runs a block does not change any result, and the statistics are a sum and a
/// maximum, the same in any order.
fn run_split(
    tasks: &mut [Task<'_>],
    home: &[usize],
    f: &(impl Fn(&mut Task<'_>) -> PassStats + Sync),
) -> PassStats {
    crate::team::run_homes(tasks, home, &PassStats::default, &|s: &mut PassStats, t| {
        *s = s.merge(f(t));
    })
    .into_iter()
    .fold(PassStats::default(), PassStats::merge)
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
    /// threads steal from each other.
    #[test]
    fn run_split_runs_every_block_once() {
        let weights: Vec<usize> = (0..37).map(|b| 1 + (b * 31) % 17).collect();
        for threads in [1, 2, 3, 8] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let mut tasks: Vec<Task<'_>> = weights
                .iter()
                .enumerate()
                .map(|(b, &weight)| Task {
                    rows: b..b + 1,
                    weight,
                    out: Out {
                        acc: &mut [],
                        acc_base: 0,
                        shear: &mut [],
                        roll: &mut [],
                        entry_base: 0,
                    },
                })
                .collect();
            let ran = Mutex::new(Vec::new());
            let stats = pool.install(|| {
                let home = home_split(&tasks, threads);
                run_split(&mut tasks, &home, &|t: &mut Task<'_>| {
                    ran.lock().expect("lock").push(t.rows.start);
                    PassStats {
                        contacts: t.weight,
                        max_overlap_over_d: t.rows.start as f64,
                    }
                })
            });
            let mut ran = ran.into_inner().expect("lock");
            ran.sort_unstable();
            assert_eq!(
                ran,
                (0..weights.len()).collect::<Vec<_>>(),
                "{threads} threads"
            );
            assert_eq!(stats.contacts, weights.iter().sum::<usize>());
            assert_eq!(stats.max_overlap_over_d, (weights.len() - 1) as f64);
        }
    }
}
