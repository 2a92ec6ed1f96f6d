//! Cell grid and Verlet half lists with a skin; tangential history lives with the list
//! entries and is carried over each rebuild (and over the spatial reordering).

use rayon::prelude::*;

use crate::forces::split_ranges;
use crate::Vec3;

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

/// A uniform grid over the particles' bounding box, cells at least one cutoff wide; a
/// periodic axis spans exactly one period and wraps.
pub(crate) struct CellGrid {
    origin: Vec3,
    inv_h: [f64; 3],
    dims: [usize; 3],
    periods: Periods,
    /// Particle indices sorted by cell, and where each cell's run starts.
    pub order: Vec<u32>,
    pub start: Vec<u32>,
    pub cell_of: Vec<u32>,
    /// `order` is the identity: the particles were just renumbered along the grid, so each
    /// cell's run is a range of consecutive indices, ascending with the cell.
    pub sorted: bool,
}

impl CellGrid {
    /// Bins `pos` into cells of width ≥ `h`. A periodic axis must be at least 3h long (the
    /// caller checks), so that the 27 neighbouring cells are distinct.
    pub fn build(pos: &[Vec3], h: f64, periods: Periods) -> Self {
        let (mut lo, mut hi) = pos
            .par_iter()
            .with_min_len(CHUNK)
            .filter(|p| p.iter().all(|c| c.is_finite()))
            .fold(
                || (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)),
                |(lo, hi), p| (lo.inf(p), hi.sup(p)),
            )
            .reduce(
                || (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)),
                |a, b| (a.0.inf(&b.0), a.1.sup(&b.1)),
            );
        if !lo.x.is_finite() {
            lo = Vec3::zeros();
            hi = Vec3::zeros();
        }
        for a in 0..3 {
            if let Some((o, l)) = periods[a] {
                lo[a] = o;
                hi[a] = o + l;
            }
        }
        let mut h = h;
        // A particle that has flown far away must not blow the grid up: widen the cells.
        let n_max = (8 * pos.len()).max(1 << 16) as f64;
        loop {
            let cells = ((hi - lo) / h).map(|e| e.floor() + 1.0);
            if cells.x * cells.y * cells.z <= n_max {
                break;
            }
            h *= 1.5;
        }
        let mut dims = [0usize; 3];
        let mut inv_h = [0.0; 3];
        for a in 0..3 {
            if let Some((_, l)) = periods[a] {
                let n = ((l / h).floor() as usize).max(1);
                dims[a] = n;
                inv_h[a] = n as f64 / l;
            } else {
                dims[a] = (((hi[a] - lo[a]) / h).floor() as usize + 1).max(1);
                inv_h[a] = 1.0 / h;
            }
        }
        let mut grid = CellGrid {
            origin: lo,
            inv_h,
            dims,
            periods,
            order: Vec::new(),
            start: Vec::new(),
            cell_of: Vec::new(),
            sorted: false,
        };
        let ncell = dims[0] * dims[1] * dims[2];
        // The binning in parallel (the caller runs this inside its pool), the counting sort
        // after it in order.
        let g = &grid;
        let cell_of: Vec<u32> = pos
            .par_iter()
            .with_min_len(CHUNK)
            .map(|p| g.cell_index(p) as u32)
            .collect();
        grid.cell_of = cell_of;
        let mut count = vec![0u32; ncell + 1];
        for &c in &grid.cell_of {
            count[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            count[c + 1] += count[c];
        }
        let mut fill = count.clone();
        let mut order = vec![0u32; pos.len()];
        for (i, &c) in grid.cell_of.iter().enumerate() {
            let slot = &mut fill[c as usize];
            order[*slot as usize] = i as u32;
            *slot += 1;
        }
        grid.order = order;
        grid.start = count;
        grid
    }

    #[inline]
    fn coords(&self, p: &Vec3) -> [usize; 3] {
        let mut c = [0usize; 3];
        // `as usize` truncates, which is the floor of a non-negative value, and saturates
        // (NaN → 0, so a non-finite particle lands in cell 0): no libm call per particle.
        for a in 0..3 {
            c[a] = match self.periods[a] {
                Some((o, l)) => {
                    let x = p[a] - o;
                    let x = if (0.0..l).contains(&x) {
                        x
                    } else {
                        x.rem_euclid(l)
                    };
                    ((x * self.inv_h[a]) as usize).min(self.dims[a] - 1)
                }
                None => {
                    let f = (p[a] - self.origin[a]) * self.inv_h[a];
                    let k = if f < 0.0 { 0 } else { f as usize };
                    k.min(self.dims[a] - 1)
                }
            };
        }
        c
    }

    /// Cells are numbered with y (the hopper's long axis) slowest, then z, then x, so that
    /// after a sort along the grid a particle's neighbours lie within about one horizontal
    /// slab of it in index: the pair pass reads nearby memory and can be cut into blocks.
    #[inline]
    fn cell_index(&self, p: &Vec3) -> usize {
        let [x, y, z] = self.coords(p);
        (y * self.dims[2] + z) * self.dims[0] + x
    }

    /// The (up to 3) neighbouring cell coordinates along one axis.
    #[inline]
    fn around(&self, a: usize, c: usize) -> [Option<usize>; 3] {
        let n = self.dims[a];
        if self.periods[a].is_some() {
            if n >= 3 {
                [Some((c + n - 1) % n), Some(c), Some((c + 1) % n)]
            } else {
                [Some(c), (n == 2).then_some(1 - c), None]
            }
        } else {
            [c.checked_sub(1), Some(c), (c + 1 < n).then_some(c + 1)]
        }
    }

    /// For a grid whose particles are [`CellGrid::sorted`]: calls `f(range)` with the index
    /// ranges of the particles `j > i` in the cells around particle `i` at `p` that come
    /// after its own cell — every neighbouring pair exactly once, from its lower index.
    ///
    /// Why this suffices. The neighbourhood is symmetric (cell a is among b's neighbours iff
    /// b is among a's, periodic axes included), so a pair of distinct cells is scanned once,
    /// from the one with the lower number, where every particle has the higher index; within
    /// a cell, the `j > i`. The cells of a row (y, z) are consecutive in x, so the scan is at
    /// most 5 ranges of consecutive particles, with no per-candidate index test — half the
    /// candidates of [`CellGrid::for_each_near`].
    #[inline]
    pub fn for_each_forward(&self, i: usize, p: &Vec3, mut f: impl FnMut(std::ops::Range<usize>)) {
        let [cx, cy, cz] = self.coords(p);
        let [nx, _, nz] = self.dims;
        let own = cy * nz + cz;
        let x_hi = (cx + 1).min(nx - 1);
        for y in self.around(1, cy).into_iter().flatten() {
            for z in self.around(2, cz).into_iter().flatten() {
                let row = y * nz + z;
                if row < own {
                    continue;
                }
                let x_lo = if row == own { cx } else { cx.saturating_sub(1) };
                let (mut s, e) = (
                    self.start[row * nx + x_lo] as usize,
                    self.start[row * nx + x_hi + 1] as usize,
                );
                if row == own {
                    s = s.max(i + 1);
                }
                if s < e {
                    f(s..e);
                }
            }
        }
    }

    /// Calls `f(range)` with the ranges of [`CellGrid::order`] that hold the particles of
    /// the 27 cells around `p` (a row of three cells is one range).
    #[inline]
    pub fn for_each_near(&self, p: &Vec3, mut f: impl FnMut(std::ops::Range<usize>)) {
        let [cx, cy, cz] = self.coords(p);
        let [nx, _, nz] = self.dims;
        let x_lo = cx.saturating_sub(1);
        let x_hi = (cx + 1).min(nx - 1);
        for y in self.around(1, cy).into_iter().flatten() {
            for z in self.around(2, cz).into_iter().flatten() {
                let row = (y * nz + z) * nx;
                let (s, e) = (
                    self.start[row + x_lo] as usize,
                    self.start[row + x_hi + 1] as usize,
                );
                if s < e {
                    f(s..e);
                }
            }
        }
    }
}

/// Old contact history re-indexed by the new particle order: row `a` holds `(b, shear, roll)`
/// for the pairs (a, b), a < b, whose history was non-zero.
struct OldHistory {
    offsets: Vec<u32>,
    b: Vec<u32>,
    shear: Vec<Vec3>,
    roll: Vec<Vec3>,
}

impl OldHistory {
    fn collect(old: &NeighborList, n: usize, inv_perm: Option<&[u32]>, has_roll: bool) -> Self {
        let map = |i: u32| inv_perm.map_or(i, |p| p[i as usize]);
        let mut entries: Vec<(u32, u32, Vec3, Vec3)> = Vec::new();
        let rows = old.offsets.len().saturating_sub(1);
        for i in 0..rows {
            for k in old.offsets[i] as usize..old.offsets[i + 1] as usize {
                let s = old.shear[k];
                let r = if has_roll { old.roll[k] } else { Vec3::zeros() };
                if s == Vec3::zeros() && r == Vec3::zeros() {
                    continue;
                }
                let (a, b) = (map(i as u32), map(old.j[k]));
                // History is i's displacement relative to j; swapping the pair flips its sign.
                if a < b {
                    entries.push((a, b, s, r));
                } else {
                    entries.push((b, a, -s, -r));
                }
            }
        }
        let mut offsets = vec![0u32; n + 1];
        for e in &entries {
            offsets[e.0 as usize + 1] += 1;
        }
        for a in 0..n {
            offsets[a + 1] += offsets[a];
        }
        // Without reordering the rows come out sorted already (each row's j ascend). After
        // it, the entries are bucketed by row (a counting sort: the particles are renumbered
        // at every rebuild, and a comparison sort of all entries cost a fifth of the
        // rebuild) and each short row is sorted by its `b`.
        let mut sorted: Vec<(u32, Vec3, Vec3)> = Vec::with_capacity(entries.len());
        if entries.is_sorted_by_key(|e| (e.0, e.1)) {
            sorted.extend(entries.iter().map(|e| (e.1, e.2, e.3)));
        } else {
            sorted.resize(entries.len(), (0, Vec3::zeros(), Vec3::zeros()));
            let mut fill: Vec<u32> = offsets[..n].to_vec();
            for e in &entries {
                let slot = &mut fill[e.0 as usize];
                sorted[*slot as usize] = (e.1, e.2, e.3);
                *slot += 1;
            }
            for a in 0..n {
                let row = &mut sorted[offsets[a] as usize..offsets[a + 1] as usize];
                if !row.is_sorted_by_key(|e| e.0) {
                    row.sort_unstable_by_key(|e| e.0);
                }
            }
        }
        OldHistory {
            offsets,
            b: sorted.iter().map(|e| e.0).collect(),
            shear: sorted.iter().map(|e| e.1).collect(),
            roll: sorted.iter().map(|e| e.2).collect(),
        }
    }

    #[inline]
    fn find(&self, a: usize, b: u32) -> Option<usize> {
        let (s, e) = (self.offsets[a] as usize, self.offsets[a + 1] as usize);
        self.b[s..e].binary_search(&b).ok().map(|k| s + k)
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
}

/// Where a rebuild finds the history of the pairs it lists.
enum History<'a> {
    /// The particles kept their numbers and every old row lists only `j > i` (no fixed
    /// grit), ascending: old row `i` is itself the history of row `i`, merged in one walk.
    Same(&'a NeighborList),
    /// Renumbered (or with grit): re-filed by the new numbers first.
    Refiled(OldHistory),
}

/// What the scan of one chunk of rows gives: the rows, and per row what the pair pass needs
/// to know of it, so that the rebuild's serial tail is only prefix sums.
#[derive(Default)]
struct ChunkRows {
    counts: Vec<u32>,
    /// Per row, its near entries (`j ≤ i + reach cap`, the first ones).
    near: Vec<u32>,
    /// Per row, one past its highest mobile near `j` (or `i + 1`).
    writes_below: Vec<usize>,
    /// Per row, its pairs with history (in contact at the build).
    touching: Vec<u32>,
    far_rows: Vec<u32>,
    js: Vec<u32>,
    shear: Vec<Vec3>,
    roll: Vec<Vec3>,
}

/// A row's candidates are filtered into this buffer with no branch per candidate (whether a
/// candidate is within the cutoff is a coin toss), and flushed when it fills.
const ROW_BUF: usize = 64;

/// Builds the new list from `grid` and carries the history of `old` (whose indices map to the
/// new ones through `inv_perm`, when the particles were reordered). The new list reuses the
/// old one's memory: fresh pages for a megabyte of entries at every rebuild cost more than
/// filling them.
///
/// Everything per row — the scan, the history, the near/far split, how far a row writes —
/// is done in parallel chunks of rows; what is left is concatenation and prefix sums.
pub(crate) fn rebuild(
    bp: &BuildParams<'_>,
    grid: &CellGrid,
    old: NeighborList,
    inv_perm: Option<&[u32]>,
    pool: &rayon::ThreadPool,
) -> NeighborList {
    let n = bp.pos.len();
    let all_mobile = bp.inv_mass.iter().all(|&m| m != 0.0);
    let hist = if inv_perm.is_none() && all_mobile && old.offsets.len() == n + 1 {
        History::Same(&old)
    } else {
        History::Refiled(OldHistory::collect(&old, n, inv_perm, bp.has_roll))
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
    let chunks: Vec<ChunkRows> = pool.install(|| {
        (0..nchunks)
            .into_par_iter()
            .map(|c| scan_rows(&scan, c * CHUNK, ((c + 1) * CHUNK).min(n)))
            .collect()
    });
    let total: usize = chunks.iter().map(|c| c.js.len()).sum();
    drop(hist);
    let mut nl = old;
    nl.offsets.clear();
    nl.j.clear();
    nl.shear.clear();
    nl.roll.clear();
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
        // (Exactly: a doubling would keep twice the entries' memory for good.)
        nl.j.reserve_exact(total);
        nl.shear.reserve_exact(total);
        nl.j.resize(total, 0);
        nl.shear.resize(total, Vec3::zeros());
        if bp.has_roll {
            nl.roll.reserve_exact(total);
            nl.roll.resize(total, Vec3::zeros());
        }
        let roll_parts = if bp.has_roll {
            split_ranges(&mut nl.roll, &pieces)
        } else {
            pieces.iter().map(|_| <&mut [Vec3]>::default()).collect()
        };
        split_ranges(&mut nl.j, &pieces)
            .into_par_iter()
            .zip(split_ranges(&mut nl.shear, &pieces))
            .zip(roll_parts)
            .zip(&chunks)
            .for_each(|(((j, shear), roll), c)| {
                j.copy_from_slice(&c.js);
                shear.copy_from_slice(&c.shear);
                roll.copy_from_slice(&c.roll);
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
    nl
}

/// Positions and radii of the particles in cell order ([`CellGrid::order`]), one array per
/// coordinate, so that the candidate test runs across vector lanes.
struct CellOrdered {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    r: Vec<f64>,
}

impl CellOrdered {
    fn of(grid: &CellGrid, bp: &BuildParams<'_>) -> Self {
        let col = |f: &(dyn Fn(usize) -> f64 + Sync)| -> Vec<f64> {
            grid.order
                .par_iter()
                .with_min_len(CHUNK)
                .map(|&j| f(j as usize))
                .collect()
        };
        // One group of lanes of padding, read past a range's end and never kept.
        let pad = |mut v: Vec<f64>| {
            v.resize(v.len() + SCAN_LANES, 0.0);
            v
        };
        CellOrdered {
            x: pad(col(&|j| bp.pos[j].x)),
            y: pad(col(&|j| bp.pos[j].y)),
            z: pad(col(&|j| bp.pos[j].z)),
            r: pad(col(&|j| bp.radius[j])),
        }
    }
}

/// What the scan of a chunk of rows reads.
struct Scan<'a> {
    bp: &'a BuildParams<'a>,
    grid: &'a CellGrid,
    cells: &'a CellOrdered,
    hist: &'a History<'a>,
    cap: usize,
    image: MinImage,
    forward: bool,
    all_mobile: bool,
}

/// Candidates tested together by [`test_range`].
const SCAN_LANES: usize = 8;

/// The squared distance between a particle at (x, y, z) of radius r and one at `p` of radius
/// `rp`, and the squared cutoff: the one test of both scans is `d² < cut²`. The same
/// arithmetic as `(p − x).norm_squared()` with [`MinImage::apply`] and `(rp + r + skin)²`,
/// written with selects so that lanes vectorize.
#[inline(always)]
fn separation(p: &Vec3, rp: f64, skin: f64, image: &MinImage, c: [f64; 4]) -> (f64, f64) {
    let [x, y, z, r] = c;
    let dx = p.x - x;
    let dy = image.wrap(0, p.y - y);
    let dz = image.wrap(1, p.z - z);
    let cut = rp + r + skin;
    (dx * dx + dy * dy + dz * dz, cut * cut)
}

/// Calls `keep(k)` for every `k` of `range` (cell order) within the cutoff, in order; the
/// tests run [`SCAN_LANES`] at a time.
#[inline(always)]
fn test_range(
    cells: &CellOrdered,
    range: std::ops::Range<usize>,
    p: &Vec3,
    rp: f64,
    skin: f64,
    image: &MinImage,
    mut keep: impl FnMut(usize),
) {
    let (mut k, e) = (range.start, range.end);
    // Whole groups of lanes, the last one partly past the range (the columns are padded):
    // no scalar remainder, whose per-range cost was most of the scan.
    while k < e {
        let (Some(x), Some(y), Some(z), Some(r)) = (
            cells.x[k..].first_chunk::<SCAN_LANES>(),
            cells.y[k..].first_chunk::<SCAN_LANES>(),
            cells.z[k..].first_chunk::<SCAN_LANES>(),
            cells.r[k..].first_chunk::<SCAN_LANES>(),
        ) else {
            break;
        };
        // Squared distance and squared cutoff per lane, as arrays (so that the loop is one
        // vector expression), compared in the scalar loop that keeps them.
        let (mut d2, mut c2) = ([0.0; SCAN_LANES], [0.0; SCAN_LANES]);
        for l in 0..SCAN_LANES {
            (d2[l], c2[l]) = separation(p, rp, skin, image, [x[l], y[l], z[l], r[l]]);
        }
        let mut hits = 0u32;
        for l in 0..SCAN_LANES {
            hits |= u32::from(d2[l] < c2[l]) << l;
        }
        // Only the lanes within the range; then one iteration per hit (about one candidate
        // in ten), not per lane.
        hits &= (1u32 << (e - k).min(SCAN_LANES)) - 1;
        while hits != 0 {
            keep(k + hits.trailing_zeros() as usize);
            hits &= hits - 1;
        }
        k += SCAN_LANES;
    }
}

/// The rows `i0..i1`: their neighbours, history, near/far split and reach.
///
/// Compiled for AVX-512, for AVX2 and for the baseline, chosen at run time; the candidate
/// tests are exact comparisons, so every width lists the same pairs.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx2+fma", "x86_64+avx2+fma",))]
fn scan_rows(sc: &Scan<'_>, i0: usize, i1: usize) -> ChunkRows {
    let (bp, grid) = (sc.bp, sc.grid);
    let rows = i1 - i0;
    let mut out = ChunkRows {
        counts: Vec::with_capacity(rows),
        near: Vec::with_capacity(rows),
        writes_below: Vec::with_capacity(rows),
        touching: Vec::with_capacity(rows),
        js: Vec::with_capacity(rows * 8),
        shear: Vec::with_capacity(rows * 8),
        ..Default::default()
    };
    let mut buf = [0u32; ROW_BUF];
    for i in i0..i1 {
        let row_start = out.js.len();
        let pi = bp.pos[i];
        let ri = bp.radius[i];
        let mut m = 0;
        // Every pair within the cutoff is written into slot `m`, and only one of this row
        // advances it.
        let mut keep = |j: u32, ok: bool, js: &mut Vec<u32>| {
            buf[m] = j;
            m += usize::from(ok);
            if m == ROW_BUF {
                js.extend_from_slice(&buf);
                m = 0;
            }
        };
        // Each pair once: mobile–mobile from the lower index, mobile–fixed from the mobile
        // side (fixed grit has no rows, so it never scans its cells).
        if sc.forward {
            grid.for_each_forward(i, &pi, |range| {
                test_range(sc.cells, range, &pi, ri, bp.skin, &sc.image, |k| {
                    keep(k as u32, true, &mut out.js);
                });
            });
        } else if bp.inv_mass[i] != 0.0 {
            grid.for_each_near(&pi, |range| {
                test_range(sc.cells, range, &pi, ri, bp.skin, &sc.image, |k| {
                    let j = grid.order[k];
                    let ju = j as usize;
                    // Half of them are the other row's: no branch on that either.
                    let mine = ju > i || (!sc.all_mobile && bp.inv_mass[ju] == 0.0 && ju != i);
                    keep(j, mine, &mut out.js);
                });
            });
        }
        out.js.extend_from_slice(&buf[..m]);
        let row = &mut out.js[row_start..];
        // (The full scan goes in cell order, the forward ranges across a periodic boundary
        // wrap.)
        if !row.is_sorted() {
            row.sort_unstable();
        }
        let row = &out.js[row_start..];
        let touching = sc
            .hist
            .carry(i, row, bp.has_roll, &mut out.shear, &mut out.roll);
        let near = row.partition_point(|&j| (j as usize) <= i + sc.cap);
        if near < row.len() {
            out.far_rows.push(i as u32);
        }
        let top = row[..near]
            .iter()
            .rev()
            .map(|&j| j as usize)
            .find(|&j| j > i && bp.inv_mass[j] != 0.0)
            .unwrap_or(i);
        out.counts.push(row.len() as u32);
        out.near.push(near as u32);
        out.writes_below.push(top + 1);
        out.touching.push(touching);
    }
    out
}

impl History<'_> {
    /// Appends the history of row `i`'s pairs `row` (ascending) to `shear` (and `roll`), zero
    /// for a new pair; returns how many have some.
    #[inline]
    fn carry(
        &self,
        i: usize,
        row: &[u32],
        has_roll: bool,
        shear: &mut Vec<Vec3>,
        roll: &mut Vec<Vec3>,
    ) -> u32 {
        let mut touching = 0;
        match self {
            History::Same(old) => {
                let (s, e) = (old.offsets[i] as usize, old.offsets[i + 1] as usize);
                let (old_j, old_shear) = (&old.j[s..e], &old.shear[s..e]);
                let old_roll = if has_roll && !old.roll.is_empty() {
                    &old.roll[s..e]
                } else {
                    &[]
                };
                let mut k = 0;
                for &j in row {
                    while k < old_j.len() && old_j[k] < j {
                        k += 1;
                    }
                    let hit = k < old_j.len() && old_j[k] == j;
                    let h = if hit { old_shear[k] } else { Vec3::zeros() };
                    touching += u32::from(h != Vec3::zeros());
                    shear.push(h);
                    if has_roll {
                        roll.push(old_roll.get(k).copied().filter(|_| hit).unwrap_or_default());
                    }
                }
            }
            History::Refiled(hist) => {
                for &j in row {
                    // Old history is filed under (min, max); a row owned by the larger
                    // index (mobile i, fixed j < i) sees it with the opposite sign.
                    let (a, b, sign) = if (i as u32) < j {
                        (i, j, 1.0)
                    } else {
                        (j as usize, i as u32, -1.0)
                    };
                    let (h, r) = match hist.find(a, b) {
                        Some(k) => (sign * hist.shear[k], sign * hist.roll[k]),
                        None => (Vec3::zeros(), Vec3::zeros()),
                    };
                    touching += u32::from(h != Vec3::zeros());
                    shear.push(h);
                    if has_roll {
                        roll.push(r);
                    }
                }
            }
        }
        touching
    }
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
}
