//! Cell grid and Verlet half lists with a skin; tangential history lives with the list
//! entries and is carried over each rebuild (and over the spatial reordering).

use rayon::prelude::*;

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

    #[inline(always)]
    pub fn apply(&self, d: &mut Vec3) {
        for a in 0..2 {
            // Loop-invariant: an open axis costs one predictable test.
            if self.len[a] == 0.0 {
                continue;
            }
            let x = d[a + 1];
            if x > self.half[a] {
                d[a + 1] = x - self.len[a];
            } else if x < -self.half[a] {
                d[a + 1] = x + self.len[a];
            }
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
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for p in pos {
            if p.iter().all(|c| c.is_finite()) {
                lo = lo.inf(p);
                hi = hi.sup(p);
            }
        }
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
            cell_of: Vec::with_capacity(pos.len()),
            sorted: false,
        };
        let ncell = dims[0] * dims[1] * dims[2];
        let mut count = vec![0u32; ncell + 1];
        for p in pos {
            let c = grid.cell_index(p);
            grid.cell_of.push(c as u32);
            count[c + 1] += 1;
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

    /// Calls `f(j)` for every particle in the 27 cells around `p`.
    #[inline]
    pub fn for_each_near(&self, p: &Vec3, mut f: impl FnMut(u32)) {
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
                for &j in &self.order[s..e] {
                    f(j);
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

/// Builds the new list from `grid` and carries the history of `old` (whose indices map to the
/// new ones through `inv_perm`, when the particles were reordered).
pub(crate) fn rebuild(
    bp: &BuildParams<'_>,
    grid: &CellGrid,
    old: &NeighborList,
    inv_perm: Option<&[u32]>,
    pool: &rayon::ThreadPool,
) -> NeighborList {
    let n = bp.pos.len();
    let hist = OldHistory::collect(old, n, inv_perm, bp.has_roll);
    let nchunks = n.div_ceil(CHUNK);
    let cap = reach_cap(n);
    let image = MinImage::new(&bp.periods);
    // The half-stencil scan needs consecutive cell runs, and a pair with fixed grit is
    // listed from its mobile side whatever the indices: with grit, the full scan.
    let forward = grid.sorted && bp.inv_mass.iter().all(|&m| m != 0.0);
    type Rows = (Vec<u32>, Vec<u32>, Vec<Vec3>, Vec<Vec3>);
    let chunks: Vec<Rows> = pool.install(|| {
        (0..nchunks)
            .into_par_iter()
            .map(|c| {
                let (i0, i1) = (c * CHUNK, ((c + 1) * CHUNK).min(n));
                let mut counts = Vec::with_capacity(i1 - i0);
                let mut js: Vec<u32> = Vec::with_capacity((i1 - i0) * 8);
                let mut shear = Vec::with_capacity((i1 - i0) * 8);
                let mut roll = Vec::new();
                for i in i0..i1 {
                    let row_start = js.len();
                    let pi = bp.pos[i];
                    let ri = bp.radius[i];
                    // Each pair once: mobile–mobile from the lower index, mobile–fixed from
                    // the mobile side (fixed grit has no rows, so it never scans its cells).
                    let fixed_i = bp.inv_mass[i] == 0.0;
                    // Within the cutoff at this build: the one test of both scans.
                    let within = |ju: usize| {
                        let mut d = pi - bp.pos[ju];
                        image.apply(&mut d);
                        let cut = ri + bp.radius[ju] + bp.skin;
                        d.norm_squared() < cut * cut
                    };
                    if forward {
                        grid.for_each_forward(i, &pi, |range| {
                            js.extend(range.filter(|&ju| within(ju)).map(|ju| ju as u32));
                        });
                    } else if !fixed_i {
                        grid.for_each_near(&pi, |j| {
                            let ju = j as usize;
                            if ju != i && (ju > i || bp.inv_mass[ju] == 0.0) && within(ju) {
                                js.push(j);
                            }
                        });
                    }
                    // (The forward ranges come in ascending order but across a periodic
                    // boundary.)
                    if !js[row_start..].is_sorted() {
                        js[row_start..].sort_unstable();
                    }
                    for &j in &js[row_start..] {
                        // Old history is filed under (min, max); a row owned by the larger
                        // index (mobile i, fixed j < i) sees it with the opposite sign.
                        let (a, b, sign) = if (i as u32) < j {
                            (i, j, 1.0)
                        } else {
                            (j as usize, i as u32, -1.0)
                        };
                        match hist.find(a, b) {
                            Some(k) => {
                                shear.push(sign * hist.shear[k]);
                                if bp.has_roll {
                                    roll.push(sign * hist.roll[k]);
                                }
                            }
                            None => {
                                shear.push(Vec3::zeros());
                                if bp.has_roll {
                                    roll.push(Vec3::zeros());
                                }
                            }
                        }
                    }
                    counts.push((js.len() - row_start) as u32);
                }
                (counts, js, shear, roll)
            })
            .collect()
    });
    let total: usize = chunks.iter().map(|c| c.1.len()).sum();
    let mut nl = NeighborList {
        offsets: Vec::with_capacity(n + 1),
        j: Vec::with_capacity(total),
        shear: Vec::with_capacity(total),
        roll: Vec::with_capacity(if bp.has_roll { total } else { 0 }),
        ..Default::default()
    };
    nl.offsets.push(0);
    let mut acc = 0u32;
    for (counts, js, shear, roll) in chunks {
        for c in counts {
            acc += c;
            nl.offsets.push(acc);
        }
        nl.j.extend_from_slice(&js);
        nl.shear.extend_from_slice(&shear);
        nl.roll.extend_from_slice(&roll);
    }
    // Near/far split of each (ascending) row, and how far each row's near entries write.
    nl.split = Vec::with_capacity(n);
    let mut writes_below = Vec::with_capacity(n);
    for i in 0..n {
        let (s, e) = (nl.offsets[i] as usize, nl.offsets[i + 1] as usize);
        let row = &nl.j[s..e];
        let near = row.partition_point(|&j| (j as usize) <= i + cap);
        nl.split.push((s + near) as u32);
        if near < row.len() {
            nl.far_rows.push(i as u32);
        }
        let top = row[..near]
            .iter()
            .rev()
            .map(|&j| j as usize)
            .find(|&j| j > i && bp.inv_mass[j] != 0.0)
            .unwrap_or(i);
        writes_below.push(top + 1);
    }
    nl.blocks = block_bounds(&writes_below, MIN_BLOCK);
    nl.block_weight = nl
        .blocks
        .windows(2)
        .map(|w| {
            let (s, e) = (nl.offsets[w[0]] as usize, nl.offsets[w[1]] as usize);
            let touching = nl.shear[s..e]
                .iter()
                .filter(|h| **h != Vec3::zeros())
                .count();
            (w[1] - w[0]) + (e - s) + CONTACT_COST * touching
        })
        .collect();
    nl.x_ref = bp.pos.to_vec();
    nl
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
            let old = NeighborList::default();
            let a = rebuild(&bp, &full, &old, None, &pool);
            let b = rebuild(&bp, &fwd, &old, None, &pool);
            assert!(a.j.len() > 3 * pos.len(), "{} pairs", a.j.len());
            assert_eq!(a.offsets, b.offsets, "{periods:?}");
            assert_eq!(a.j, b.j, "{periods:?}");
            assert_eq!(a.far_rows, b.far_rows, "{periods:?}");
        }
    }
}
