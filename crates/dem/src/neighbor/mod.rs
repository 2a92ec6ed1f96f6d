//! Cell grid and Verlet half lists with a skin; tangential history lives with the list
//! entries and is carried over each rebuild (and over the spatial reordering).

mod grid;
mod history;
mod scan;
#[cfg(target_arch = "x86_64")]
mod wide;

use rayon::prelude::*;

use crate::slices::split_ranges;
use crate::Vec3;
pub(crate) use grid::CellGrid;
use history::*;
use scan::*;

/// Rows of particles processed together. Fixed, so that the work split — and therefore
/// every floating-point result — does not depend on the number of threads.
pub(crate) const CHUNK: usize = 256;
/// Neighbour list in compressed-row form: row `i` of a mobile particle lists the `j > i`, and
/// every fixed `j`, within the cutoff `r_i + r_j + skin` at the last build, with the contact
/// history of each pair. History is i's tangential displacement relative to j.
#[derive(Default)]
pub(crate) struct NeighborList {
    pub offsets: Vec<u32>,
    pub j: Vec<u32>,
    /// The row of each entry (the `i` of the pair), so that a kernel can take the entries of
    /// consecutive rows eight at a time without walking `offsets`.
    pub row_of: Vec<u32>,
    pub shear: Vec<Vec3>,
    /// Rolling-spring history, empty unless the rolling model keeps one.
    pub roll: Vec<Vec3>,
    /// Per row, where its far entries start: `j > i + reach cap` (pairs across the periodic
    /// boundary). Entries before it are near; they may be processed block-parallel.
    pub split: Vec<u32>,
    /// Rows that have far entries, ascending.
    pub far_rows: Vec<u32>,
    /// Boundaries of the blocks of rows for the pair pass (see `forces`): every near entry
    /// of a row in block b has its `j` below the end of block b + 1.
    pub blocks: Vec<usize>,
    /// Per block, its expected cost for splitting the pair pass between threads: rows, listed
    /// pairs, and [`CONTACT_COST`] per pair in contact at the build.
    pub block_weight: Vec<usize>,
    /// Positions at the last build, for the half-skin rebuild criterion.
    pub x_ref: Vec<Vec3>,
    /// The fixed particles (`inv_mass == 0`) at the last build, ascending: while they and the
    /// numbering stay as they were, every pair is listed in the same row as before, so the
    /// old rows carry the history over as they stand ([`History::Same`]).
    pub fixed: Vec<u32>,
}

/// Periods of the domain per axis (x, y, z): `Some((origin, length))` where periodic.
pub(crate) type Periods = [Option<(f64, f64)>; 3];
/// Shifts `d` to its nearest periodic image. Positions stay within about one period of the
/// box (z is wrapped at each rebuild, y re-enters from below), so one correction suffices;
/// comparisons instead of `round` keep this free of a libm call in the pair loop.
#[inline(always)]
pub(crate) fn min_image(d: &mut Vec3, periods: &Periods) {
    for a in 1..3 {
        if let Some((_, l)) = periods[a] {
            let half = 0.5 * l;
            if d[a] > half {
                d[a] -= l;
            } else if d[a] < -half {
                d[a] += l;
            }
        }
    }
}
/// [`min_image`] for the hot loops: the half-period and period of y and z, infinite and zero
/// on an open axis, so that each axis is two comparisons that (almost) never pass instead of
/// a test of which axes are periodic. Same arithmetic, same results.
#[derive(Clone, Copy, Debug)]
pub(crate) struct MinImage {
    half: [f64; 2],
    len: [f64; 2],
}
impl MinImage {
    pub fn new(periods: &Periods) -> Self {
        let mut m = MinImage {
            half: [f64::INFINITY; 2],
            len: [0.0; 2],
        };
        for a in 0..2 {
            if let Some((_, l)) = periods[a + 1] {
                m.half[a] = 0.5 * l;
                m.len[a] = l;
            }
        }
        m
    }

    /// The period along y (`axis` 0) or z (1); 0 on an open axis.
    pub fn len(&self, axis: usize) -> f64 {
        self.len[axis]
    }

    /// The half-period and the period along y (`axis` 0) or z (1).
    pub fn half_len(&self, axis: usize) -> (f64, f64) {
        (self.half[axis], self.len[axis])
    }

    /// The nearest image of one difference along y (`axis` 0) or z (1), with selects instead
    /// of branches, so that the neighbour scan's lanes vectorize: an open axis (infinite
    /// half-period) passes `x` through.
    #[inline(always)]
    pub fn wrap(&self, axis: usize, x: f64) -> f64 {
        let (half, len) = (self.half[axis], self.len[axis]);
        // Two selects in a row give the values of the `else if` of `apply`: after the first
        // shift x − len ≥ −half, so the second cannot fire.
        let x = if x > half { x - len } else { x };
        if x < -half {
            x + len
        } else {
            x
        }
    }

    #[inline(always)]
    pub fn apply(&self, d: &mut Vec3) {
        for a in 0..2 {
            // Loop-invariant: an open axis costs one predictable test.
            if self.len[a] == 0.0 {
                continue;
            }
            d[a + 1] = self.wrap(a, d[a + 1]);
        }
    }
}
/// Inputs of a rebuild that do not change with it.
pub(crate) struct BuildParams<'a> {
    pub pos: &'a [Vec3],
    pub radius: &'a [f64],
    pub inv_mass: &'a [f64],
    pub skin: f64,
    pub periods: Periods,
    pub has_roll: bool,
    /// Test the candidates in AVX-512 registers where the CPU has them (the same pairs as
    /// the portable test; false asks for the portable one, to compare the two).
    pub wide: bool,
}
/// How the particles were renumbered since the old list was built (a spatial sort), both
/// ways: `new_to_old[new] = old`, `old_to_new[old] = new`.
#[derive(Clone, Copy)]
pub(crate) struct Renumbering<'a> {
    pub new_to_old: &'a [u32],
    pub old_to_new: &'a [u32],
}

impl Renumbering<'_> {
    /// Whether the fixed particles at the old build (`old_fixed`, old numbers) are, renumbered,
    /// exactly the fixed ones now (`fixed`, new numbers, ascending).
    fn keeps_fixed(&self, old_fixed: &[u32], fixed: &[u32]) -> bool {
        if old_fixed.len() != fixed.len() {
            return false;
        }
        let mut moved: Vec<u32> = old_fixed
            .iter()
            .filter_map(|&o| self.old_to_new.get(o as usize).copied())
            .collect();
        moved.sort_unstable();
        moved == fixed
    }
}

/// Builds the new list from `grid` and carries the history of `old` (whose indices map to the
/// new ones through `renumbering`, when the particles were reordered). The new list reuses the
/// old one's memory: fresh pages for a megabyte of entries at every rebuild cost more than
/// filling them.
///
/// Everything per row — the scan, the history, the near/far split, how far a row writes —
/// is done in parallel chunks of rows; what is left is concatenation and prefix sums.
pub(crate) fn rebuild(
    bp: &BuildParams<'_>,
    grid: &CellGrid,
    old: NeighborList,
    renumbering: Option<Renumbering<'_>>,
    pool: &rayon::ThreadPool,
) -> NeighborList {
    let n = bp.pos.len();
    let fixed: Vec<u32> = (0..n as u32)
        .filter(|&i| bp.inv_mass[i as usize] == 0.0)
        .collect();
    let all_mobile = fixed.is_empty();
    let same_size = old.offsets.len() == n + 1;
    let hist = match renumbering {
        None if same_size && fixed == old.fixed => History::Same(&old),
        Some(r) if same_size && r.keeps_fixed(&old.fixed, &fixed) => History::Moved {
            old: &old,
            new_to_old: r.new_to_old,
            inv_mass: bp.inv_mass,
        },
        r => History::Refiled(OldHistory::collect(
            &old,
            n,
            r.map(|r| r.old_to_new),
            bp.has_roll,
        )),
    };
    let nchunks = n.div_ceil(CHUNK);
    let cap = reach_cap(n);
    let image = MinImage::new(&bp.periods);
    // The half-stencil scan needs consecutive cell runs, and a pair with fixed grit is
    // listed from its mobile side whatever the indices: with grit, the full scan.
    let forward = grid.sorted && all_mobile;
    // Positions and radii in cell order: a cell's candidates are then read as one stream
    // instead of through `order`, one dependent load each, and tested eight at a time.
    let cells = pool.install(|| CellOrdered::of(grid, bp));
    let scan = Scan {
        bp,
        grid,
        cells: &cells,
        hist: &hist,
        cap,
        image,
        forward,
        all_mobile,
    };
    // One chunk per task (a chunk's scan is a hundred microseconds or so): rayon would
    // otherwise hand each thread runs of several chunks, and one thread waits out the end of
    // the other's run at every rebuild.
    let chunks: Vec<ChunkRows> = pool.install(|| {
        (0..nchunks)
            .into_par_iter()
            .with_max_len(1)
            .map(|c| scan_chunk(&scan, c * CHUNK, ((c + 1) * CHUNK).min(n)))
            .collect()
    });
    let total: usize = chunks.iter().map(|c| c.js.len()).sum();
    drop(hist);
    let mut nl = old;
    // (The entries keep their length: every one is overwritten below, so only a change of
    // length is filled, not a megabyte of zeros on one thread first.)
    nl.offsets.clear();
    nl.split.clear();
    nl.far_rows.clear();
    nl.offsets.reserve_exact(n + 1);
    nl.split.reserve_exact(n);
    let mut writes_below = Vec::with_capacity(n);
    let mut touching = Vec::with_capacity(n);
    let mut at = 0u32;
    nl.offsets.push(0);
    for c in &chunks {
        for (&count, &near) in c.counts.iter().zip(&c.near) {
            nl.split.push(at + near);
            at += count;
            nl.offsets.push(at);
        }
        nl.far_rows.extend_from_slice(&c.far_rows);
        writes_below.extend_from_slice(&c.writes_below);
        touching.extend_from_slice(&c.touching);
    }
    // The entries (a megabyte or so) are copied into place in parallel.
    let pieces: Vec<(usize, usize)> = chunks
        .iter()
        .scan(0, |at, c| {
            let s = *at;
            *at += c.js.len();
            Some((s, *at))
        })
        .collect();
    pool.install(|| {
        resize_exact(&mut nl.j, total, 0);
        resize_exact(&mut nl.row_of, total, 0);
        resize_exact(&mut nl.shear, total, Vec3::zeros());
        resize_exact(
            &mut nl.roll,
            if bp.has_roll { total } else { 0 },
            Vec3::zeros(),
        );
        let roll_parts = if bp.has_roll {
            split_ranges(&mut nl.roll, &pieces)
        } else {
            pieces.iter().map(|_| <&mut [Vec3]>::default()).collect()
        };
        split_ranges(&mut nl.j, &pieces)
            .into_par_iter()
            .zip(split_ranges(&mut nl.row_of, &pieces))
            .zip(split_ranges(&mut nl.shear, &pieces))
            .zip(roll_parts)
            .zip(chunks.par_iter().enumerate())
            .for_each(|((((j, row_of), shear), roll), (ci, c))| {
                j.copy_from_slice(&c.js);
                shear.copy_from_slice(&c.shear);
                roll.copy_from_slice(&c.roll);
                let mut at = 0;
                for (r, &count) in c.counts.iter().enumerate() {
                    let count = count as usize;
                    row_of[at..at + count].fill((ci * CHUNK + r) as u32);
                    at += count;
                }
            });
    });
    nl.blocks = block_bounds(&writes_below, MIN_BLOCK);
    nl.block_weight = nl
        .blocks
        .windows(2)
        .map(|w| {
            let (s, e) = (nl.offsets[w[0]] as usize, nl.offsets[w[1]] as usize);
            let in_contact: usize = touching[w[0]..w[1]].iter().map(|&t| t as usize).sum();
            (w[1] - w[0]) + (e - s) + CONTACT_COST * in_contact
        })
        .collect();
    nl.x_ref.clear();
    nl.x_ref.extend_from_slice(bp.pos);
    nl.fixed = fixed;
    nl
}
/// Sets `v`'s length to `len`, growing it to exactly that (a doubling would keep twice the
/// entries' memory for good); the elements it keeps are left as they are.
fn resize_exact<T: Clone>(v: &mut Vec<T>, len: usize, fill: T) {
    if len > v.len() {
        v.reserve_exact(len - v.len());
    }
    v.resize(len, fill);
}
/// Entries with `j − i` beyond this are "far": after a sort along the grid only pairs across
/// the periodic boundary are, and they are few.
fn reach_cap(n: usize) -> usize {
    (n / 8).max(64)
}
/// What a pair in contact costs in the pair pass, in listed pairs that are only tested
/// (about 25 ns against 4 ns on the development machine): the dense bottom of a bed costs
/// more per row than its loose top.
const CONTACT_COST: usize = 6;
/// Rows per block at least (less work than that is not worth a task).
const MIN_BLOCK: usize = 64;
/// Cuts the rows `0..n` into blocks, each as short as allowed: a block must reach at least
/// as far as every row of the block before it writes (`writes_below[i]`: one past the
/// highest mobile `j` of row i's near entries), so that a row of block b writes only into
/// blocks b and b + 1.
pub(crate) fn block_bounds(writes_below: &[usize], min_len: usize) -> Vec<usize> {
    let n = writes_below.len();
    let mut bounds = vec![0];
    let mut need = 0;
    let mut start = 0;
    while start < n {
        let end = need.max(start + min_len.max(1)).min(n);
        need = writes_below[start..end]
            .iter()
            .copied()
            .max()
            .unwrap_or(end);
        bounds.push(end);
        start = end;
    }
    if n == 0 {
        bounds.push(0);
    }
    bounds
}
#[cfg(test)]
mod tests {
    use super::*;

    /// Jittered positions filling a box 10 × 12 × 5 mm, some radii larger.
    fn cloud() -> (Vec<Vec3>, Vec<f64>) {
        let (mut pos, mut rad) = (Vec::new(), Vec::new());
        let mut s: u64 = 12345;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..1500 {
            pos.push(Vec3::new(0.010 * next(), 0.012 * next(), 0.005 * next()));
            rad.push(0.0004 * (1.0 + 0.3 * next()));
        }
        (pos, rad)
    }

    /// The half-stencil scan of sorted particles lists exactly the pairs of the full scan,
    /// across periodic boundaries too.
    #[test]
    fn forward_scan_lists_the_pairs_of_the_full_scan() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .expect("pool");
        let periodic: [Periods; 3] = [
            [None, None, None],
            [None, Some((0.0, 0.012)), None],
            [None, Some((0.0, 0.012)), Some((0.0, 0.005))],
        ];
        for periods in periodic {
            let (pos, rad) = cloud();
            let h = 2.0 * 0.0004 * 1.3 + 0.0003;
            // Renumber along the grid, as the engine's sort does.
            let order = CellGrid::build(&pos, h, periods).order;
            let pos: Vec<Vec3> = order.iter().map(|&o| pos[o as usize]).collect();
            let rad: Vec<f64> = order.iter().map(|&o| rad[o as usize]).collect();
            let inv_mass = vec![1.0; pos.len()];
            let bp = BuildParams {
                pos: &pos,
                radius: &rad,
                inv_mass: &inv_mass,
                skin: 0.0003,
                periods,
                has_roll: false,
                wide: false,
            };
            let full = CellGrid::build(&pos, h, periods);
            let mut fwd = CellGrid::build(&pos, h, periods);
            assert!(fwd.order.iter().enumerate().all(|(k, &o)| k == o as usize));
            fwd.sorted = true;
            let a = rebuild(&bp, &full, NeighborList::default(), None, &pool);
            let b = rebuild(&bp, &fwd, NeighborList::default(), None, &pool);
            assert!(a.j.len() > 3 * pos.len(), "{} pairs", a.j.len());
            assert_eq!(a.offsets, b.offsets, "{periods:?}");
            assert_eq!(a.j, b.j, "{periods:?}");
            assert_eq!(a.far_rows, b.far_rows, "{periods:?}");
        }
    }

    /// The pairs of a list as (lower, higher) ids through `id`, sorted: lists built on
    /// different numberings of the same particles compare as sets of pairs.
    fn pairs(nl: &NeighborList, id: &[u32]) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for i in 0..nl.offsets.len() - 1 {
            for &j in &nl.j[nl.offsets[i] as usize..nl.offsets[i + 1] as usize] {
                let (a, b) = (id[i], id[j as usize]);
                out.push((a.min(b), a.max(b)));
            }
        }
        out.sort_unstable();
        out
    }

    /// The scan of particles in no order (the 19 rebuilds of 20 between sorts, trimmed to
    /// the cells that hold a higher index) lists the pairs of the forward scan of the same
    /// particles sorted along the grid; and the AVX-512 candidate test lists, entry by
    /// entry, what the portable one lists, sorted or not, periodic or not.
    #[test]
    fn every_scan_lists_the_same_pairs() {
        if !scan::wide_available() {
            eprintln!("this CPU has no AVX-512: both candidate tests are the portable one here");
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .expect("pool");
        let periodic: [Periods; 2] = [
            [None, None, None],
            [None, Some((0.0, 0.012)), Some((0.0, 0.005))],
        ];
        for periods in periodic {
            let (pos, rad) = cloud();
            let h = 2.0 * 0.0004 * 1.3 + 0.0003;
            let n = pos.len();
            let inv_mass = vec![1.0; n];
            // Sorted along the grid: `sorted` holds the old id of each new index.
            let sorted = CellGrid::build(&pos, h, periods).order;
            let spos: Vec<Vec3> = sorted.iter().map(|&o| pos[o as usize]).collect();
            let srad: Vec<f64> = sorted.iter().map(|&o| rad[o as usize]).collect();
            let identity: Vec<u32> = (0..n as u32).collect();
            let list = |pos: &[Vec3], rad: &[f64], forward: bool, wide: bool| {
                let bp = BuildParams {
                    pos,
                    radius: rad,
                    inv_mass: &inv_mass,
                    skin: 0.0003,
                    periods,
                    has_roll: false,
                    wide,
                };
                let mut grid = CellGrid::build(pos, h, periods);
                if forward {
                    grid.renumbered();
                }
                rebuild(&bp, &grid, NeighborList::default(), None, &pool)
            };
            let fwd = list(&spos, &srad, true, false);
            assert!(fwd.j.len() > 3 * n, "{} pairs", fwd.j.len());
            // The cloud in its generated order is far from the grid's.
            let full = list(&pos, &rad, false, false);
            assert_eq!(pairs(&full, &identity), pairs(&fwd, &sorted), "{periods:?}");
            // Sorted but scanned in full, as after a sort with a grid moved since: the trim
            // leaves out whole cells here, and the list is the forward scan's entry by entry.
            let trimmed = list(&spos, &srad, false, false);
            assert_eq!(trimmed.offsets, fwd.offsets, "{periods:?}");
            assert_eq!(trimmed.j, fwd.j, "{periods:?}");
            let cases = [
                (&pos, &rad, false),
                (&spos, &srad, false),
                (&spos, &srad, true),
            ];
            for (p, r, forward) in cases {
                let (a, b) = (list(p, r, forward, false), list(p, r, forward, true));
                assert_eq!(a.offsets, b.offsets, "{periods:?} forward {forward}");
                assert_eq!(a.j, b.j, "{periods:?} forward {forward}");
                assert_eq!(a.split, b.split, "{periods:?} forward {forward}");
                assert_eq!(a.blocks, b.blocks, "{periods:?} forward {forward}");
            }
        }
    }

    /// A list of `pos` on a fresh grid, carrying the history of `old` through `renumbering`.
    fn relist(
        (pos, rad, inv_mass): (&[Vec3], &[f64], &[f64]),
        has_roll: bool,
        old: NeighborList,
        renumbering: Option<Renumbering<'_>>,
        pool: &rayon::ThreadPool,
    ) -> NeighborList {
        let periods: Periods = [None, Some((0.0, 0.012)), None];
        let bp = BuildParams {
            pos,
            radius: rad,
            inv_mass,
            skin: 0.0003,
            periods,
            has_roll,
            wide: false,
        };
        let h = 2.0 * 0.0004 * 1.3 + 0.0003;
        rebuild(
            &bp,
            &CellGrid::build(pos, h, periods),
            old,
            renumbering,
            pool,
        )
    }

    /// Every history a rebuild carries over, bit for bit, whichever way it finds them: old
    /// rows merged as they stand (the same numbers), looked up through the renumbering while
    /// the scan runs (a sort), or re-filed first (the fixed particles changed). Some particles
    /// fixed, histories with zero and negative-zero parts, rolling springs on and off.
    #[test]
    fn every_history_path_carries_the_same_bits() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .expect("pool");
        let (pos, rad) = cloud();
        let n = pos.len();
        let im: Vec<f64> = (0..n).map(|i| if i % 9 == 4 { 0.0 } else { 1.0 }).collect();
        let mut seed: u64 = 99;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        // A history per entry: a third none, some with a signed-zero part, the rest random.
        let mut history = |k: usize| -> Vec3 {
            match k % 3 {
                0 => Vec3::zeros(),
                1 => Vec3::new(-0.0, next() - 0.5, 0.0),
                _ => Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5),
            }
        };
        // The particles moved a little, and the same renumbered along the grid, as a sort does.
        let moved: Vec<Vec3> = pos
            .iter()
            .map(|p| p + Vec3::new(2e-5, -1e-5, 1e-5))
            .collect();
        let h = 2.0 * 0.0004 * 1.3 + 0.0003;
        let order = CellGrid::build(&moved, h, [None, Some((0.0, 0.012)), None]).order;
        let mut inv = vec![0u32; n];
        for (new, &o) in order.iter().enumerate() {
            inv[o as usize] = new as u32;
        }
        let gather = |v: &[f64]| -> Vec<f64> { order.iter().map(|&o| v[o as usize]).collect() };
        let sorted: Vec<Vec3> = order.iter().map(|&o| moved[o as usize]).collect();
        let (rad1, im1) = (gather(&rad), gather(&im));
        let r = Renumbering {
            new_to_old: &order,
            old_to_new: &inv,
        };
        let bits = |v: &[Vec3]| -> Vec<[u64; 3]> {
            v.iter()
                .map(|h| [h.x.to_bits(), h.y.to_bits(), h.z.to_bits()])
                .collect()
        };
        let carried = |nl: &NeighborList| nl.shear.iter().filter(|h| **h != Vec3::zeros()).count();
        for has_roll in [false, true] {
            let first = relist(
                (&pos, &rad, &im),
                has_roll,
                NeighborList::default(),
                None,
                &pool,
            );
            let shear: Vec<Vec3> = (0..first.j.len()).map(&mut history).collect();
            let roll: Vec<Vec3> = (0..first.j.len()).map(&mut history).collect();
            // The first list with histories, and the fixed set it records (`fix`) altered or not.
            let old = |fix: &dyn Fn(&mut Vec<u32>)| {
                let mut nl = relist(
                    (&pos, &rad, &im),
                    has_roll,
                    NeighborList::default(),
                    None,
                    &pool,
                );
                nl.shear.clone_from(&shear);
                nl.roll = if has_roll { roll.clone() } else { Vec::new() };
                fix(&mut nl.fixed);
                nl
            };
            let same = |_: &mut Vec<u32>| {};
            // A fixed set that does not map onto the new one: the re-filing path.
            let changed = |f: &mut Vec<u32>| f.push(u32::MAX);
            for (cloud, renumbering) in [
                ((&moved, &rad, &im), None),
                ((&sorted, &rad1, &im1), Some(r)),
            ] {
                let (c, rn) = (
                    (cloud.0.as_slice(), cloud.1.as_slice(), cloud.2.as_slice()),
                    renumbering,
                );
                let fast = relist(c, has_roll, old(&same), rn, &pool);
                let refiled = relist(c, has_roll, old(&changed), rn, &pool);
                let case = format!("roll {has_roll}, renumbered {}", rn.is_some());
                assert!(
                    carried(&fast) > n / 2,
                    "{case}: {} histories carried",
                    carried(&fast)
                );
                assert_eq!(fast.j, refiled.j, "{case}");
                assert_eq!(bits(&fast.shear), bits(&refiled.shear), "{case}");
                assert_eq!(bits(&fast.roll), bits(&refiled.roll), "{case}");
                assert_eq!(fast.block_weight, refiled.block_weight, "{case}");
            }
        }
    }
}
