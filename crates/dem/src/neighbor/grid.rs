//! The cell grid: particles binned into cells at least a cutoff wide, the spatial sort that
//! numbers them along the grid (y slowest), and the periodic images.

use super::*;

/// A uniform grid over the particles' bounding box, cells at least one cutoff wide; a
/// periodic axis spans exactly one period and wraps.
pub(crate) struct CellGrid {
    pub(super) origin: Vec3,
    pub(super) inv_h: [f64; 3],
    pub(super) dims: [usize; 3],
    pub(super) periods: Periods,
    /// Particle indices sorted by cell, and where each cell's run starts.
    pub order: Vec<u32>,
    pub start: Vec<u32>,
    pub cell_of: Vec<u32>,
    /// Per cell, its highest particle index (0 if empty): the last of its run, since the
    /// counting sort fills each cell in ascending index.
    pub(super) top: Vec<u32>,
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
            top: Vec::new(),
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
        grid.fill_tops();
        grid
    }

    /// After the particles were renumbered along this grid (in the order `order` had, which
    /// the caller may have taken): `order` becomes the identity.
    pub fn renumbered(&mut self) {
        self.order = (0..self.cell_of.len() as u32).collect();
        self.sorted = true;
        self.fill_tops();
    }

    fn fill_tops(&mut self) {
        let (start, order) = (&self.start, &self.order);
        self.top = start
            .windows(2)
            .map(|w| {
                if w[0] < w[1] {
                    order[w[1] as usize - 1]
                } else {
                    0
                }
            })
            .collect();
    }

    #[inline(always)]
    pub(super) fn coords(&self, p: &Vec3) -> [usize; 3] {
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
    pub(super) fn cell_index(&self, p: &Vec3) -> usize {
        let [x, y, z] = self.coords(p);
        (y * self.dims[2] + z) * self.dims[0] + x
    }

    /// The (up to 3) neighbouring cell coordinates along one axis.
    #[inline]
    pub(super) fn around(&self, a: usize, c: usize) -> [Option<usize>; 3] {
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

    /// [`CellGrid::for_each_near`] for a scan that keeps only the `j > i`: the same ranges,
    /// less the cells at either end of a row of three whose particles all have `j ≤ i`, and
    /// less the `j ≤ i` that open the first cell left.
    ///
    /// Why this is exact. The counting sort fills each cell in ascending index, so a cell's
    /// last particle is its highest and its `j > i` are a suffix of its run. Between sorts the
    /// particles move a fraction of a cell, so most of the cells that come before `i`'s in
    /// the grid hold only lower indices, and about half the candidates of the full stencil
    /// are left out unseen; the ranges that remain still hold every `j > i` of the 27 cells.
    #[inline]
    pub fn for_each_near_above(
        &self,
        i: usize,
        p: &Vec3,
        mut f: impl FnMut(std::ops::Range<usize>),
    ) {
        let [cx, cy, cz] = self.coords(p);
        let [nx, _, nz] = self.dims;
        let i = i as u32;
        let top = &self.top;
        let (x_lo, x_hi) = (cx.saturating_sub(1), (cx + 1).min(nx - 1));
        for y in self.around(1, cy).into_iter().flatten() {
            for z in self.around(2, cz).into_iter().flatten() {
                let row = (y * nz + z) * nx;
                // (An empty cell's top is 0, never above i.)
                let (mut lo, mut hi) = (row + x_lo, row + x_hi);
                while lo <= hi && top[lo] <= i {
                    lo += 1;
                }
                while hi > lo && top[hi] <= i {
                    hi -= 1;
                }
                if lo > hi {
                    continue;
                }
                let (first_end, e) = (self.start[lo + 1] as usize, self.start[hi + 1] as usize);
                let mut s = self.start[lo] as usize;
                while s < first_end && self.order[s] <= i {
                    s += 1;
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
