//! The candidate scan of a rebuild: for each particle the particles of its own and the
//! forward neighbouring cells, tested eight at a time by an exact comparison, so that the
//! list is the same on any vector width and thread count.

use super::*;

/// What the scan of one chunk of rows gives: the rows, and per row what the pair pass needs
/// to know of it, so that the rebuild's serial tail is only prefix sums.
#[derive(Default)]
pub(super) struct ChunkRows {
    pub(super) counts: Vec<u32>,
    /// Per row, its near entries (`j ≤ i + reach cap`, the first ones).
    pub(super) near: Vec<u32>,
    /// Per row, one past its highest mobile near `j` (or `i + 1`).
    pub(super) writes_below: Vec<usize>,
    /// Per row, its pairs with history (in contact at the build).
    pub(super) touching: Vec<u32>,
    pub(super) far_rows: Vec<u32>,
    pub(super) js: Vec<u32>,
    pub(super) shear: Vec<Vec3>,
    pub(super) roll: Vec<Vec3>,
}

/// A row's candidates are filtered into this buffer with no branch per candidate (whether a
/// candidate is within the cutoff is a coin toss), and flushed when it fills.
pub(super) const ROW_BUF: usize = 64;

/// Positions and radii of the particles in cell order ([`CellGrid::order`]), one array per
/// coordinate, so that the candidate test runs across vector lanes.
pub(super) struct CellOrdered {
    pub(super) x: Vec<f64>,
    pub(super) y: Vec<f64>,
    pub(super) z: Vec<f64>,
    pub(super) r: Vec<f64>,
}

impl CellOrdered {
    /// One parallel pass fills the four columns, allocated with their padding (one group of
    /// lanes, read past a range's end and never kept): four passes, and a growth copy of
    /// each column after them, took 4–5 µs a step on two threads (averaged over rebuilds),
    /// no less than on one.
    pub(super) fn of(grid: &CellGrid, bp: &BuildParams<'_>) -> Self {
        let n = grid.order.len() + SCAN_LANES;
        let mut c = CellOrdered {
            x: vec![0.0; n],
            y: vec![0.0; n],
            z: vec![0.0; n],
            r: vec![0.0; n],
        };
        c.x.par_chunks_mut(CHUNK)
            .zip(c.y.par_chunks_mut(CHUNK))
            .zip(c.z.par_chunks_mut(CHUNK))
            .zip(c.r.par_chunks_mut(CHUNK))
            .zip(grid.order.par_chunks(CHUNK))
            .for_each(|((((x, y), z), r), order)| {
                for (k, &j) in order.iter().enumerate() {
                    let j = j as usize;
                    let p = bp.pos[j];
                    (x[k], y[k], z[k], r[k]) = (p.x, p.y, p.z, bp.radius[j]);
                }
            });
        c
    }
}

/// What the scan of a chunk of rows reads.
pub(super) struct Scan<'a> {
    pub(super) bp: &'a BuildParams<'a>,
    pub(super) grid: &'a CellGrid,
    pub(super) cells: &'a CellOrdered,
    pub(super) hist: &'a History<'a>,
    pub(super) cap: usize,
    pub(super) image: MinImage,
    pub(super) forward: bool,
    pub(super) all_mobile: bool,
}

/// Candidates tested together by [`test_range`].
pub(super) const SCAN_LANES: usize = 8;

/// The squared distance between a particle at (x, y, z) of radius r and one at `p` of radius
/// `rp`, and the squared cutoff: the one test of both scans is `d² < cut²`. The same
/// arithmetic as `(p − x).norm_squared()` with [`MinImage::apply`] and `(rp + r + skin)²`,
/// written with selects so that lanes vectorize.
#[inline(always)]
pub(super) fn separation(
    p: &Vec3,
    rp: f64,
    skin: f64,
    image: &MinImage,
    c: [f64; 4],
) -> (f64, f64) {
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
pub(super) fn test_range(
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

/// How the candidates of a range are tested: [`test_range`]'s lane arrays, which the compiler
/// vectorizes as it can, or AVX-512 registers ([`super::wide`]). Both do the same exact
/// comparisons, so both list the same pairs.
pub(super) trait CandidateTest: Copy {
    /// What a row's tests share (its particle, broadcast into lanes), made once per row
    /// rather than once per range.
    type Row;
    /// The particle at `p` of radius `rp` whose candidates are tested next.
    fn row(self, p: &Vec3, rp: f64, skin: f64, image: &MinImage) -> Self::Row;
    /// Calls `keep(k)` for every `k` of `range` (cell order) within the cutoff, in order.
    fn test<F: FnMut(usize)>(
        self,
        row: &Self::Row,
        cells: &CellOrdered,
        range: std::ops::Range<usize>,
        keep: F,
    );
}

/// [`test_range`]: every CPU.
#[derive(Clone, Copy)]
pub(super) struct Portable;

impl CandidateTest for Portable {
    type Row = (Vec3, f64, f64, MinImage);

    #[inline(always)]
    fn row(self, p: &Vec3, rp: f64, skin: f64, image: &MinImage) -> Self::Row {
        (*p, rp, skin, *image)
    }

    #[inline(always)]
    fn test<F: FnMut(usize)>(
        self,
        row: &Self::Row,
        cells: &CellOrdered,
        range: std::ops::Range<usize>,
        keep: F,
    ) {
        let (p, rp, skin, image) = row;
        test_range(cells, range, p, *rp, *skin, image, keep);
    }
}

/// Whether [`scan_chunk`] can test in AVX-512 registers on this CPU.
pub(super) fn wide_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        super::wide::available()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The rows `i0..i1` (a chunk): with the AVX-512 candidate test where the CPU has it and
/// the scan asks for it ([`BuildParams::wide`]), else the portable one.
pub(super) fn scan_chunk(sc: &Scan<'_>, i0: usize, i1: usize) -> ChunkRows {
    #[cfg(target_arch = "x86_64")]
    if sc.bp.wide && wide_available() {
        #[allow(unsafe_code)]
        // SAFETY: `available()` said the CPU has the features `scan_rows` is compiled for.
        return unsafe { super::wide::scan_rows(sc, i0, i1) };
    }
    scan_rows(sc, i0, i1)
}

/// [`rows_with`] and the portable test, compiled for AVX-512, for AVX2 and for the baseline,
/// chosen at run time; the candidate tests are exact comparisons, so every width lists the
/// same pairs.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx2+fma", "x86_64+avx2+fma",))]
pub(super) fn scan_rows(sc: &Scan<'_>, i0: usize, i1: usize) -> ChunkRows {
    rows_with(sc, i0, i1, Portable)
}

/// The rows `i0..i1`: their neighbours, history, near/far split and reach, the candidates
/// tested by `t`. Inlined into each caller, so that it is compiled with the caller's CPU
/// features.
#[inline(always)]
pub(super) fn rows_with<T: CandidateTest>(sc: &Scan<'_>, i0: usize, i1: usize, t: T) -> ChunkRows {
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
        let tr = t.row(&pi, ri, bp.skin, &sc.image);
        if sc.forward {
            grid.for_each_forward(i, &pi, |range| {
                t.test(&tr, sc.cells, range, |k| {
                    keep(k as u32, true, &mut out.js);
                });
            });
        } else if bp.inv_mass[i] != 0.0 {
            let mut scan = |range| {
                t.test(&tr, sc.cells, range, |k| {
                    let j = grid.order[k];
                    let ju = j as usize;
                    // Some of them are the other row's: no branch on that either.
                    let mine = ju > i || (!sc.all_mobile && bp.inv_mass[ju] == 0.0 && ju != i);
                    keep(j, mine, &mut out.js);
                });
            };
            // With fixed grit a row keeps its fixed `j` below i too: the whole stencil.
            if sc.all_mobile {
                grid.for_each_near_above(i, &pi, &mut scan);
            } else {
                grid.for_each_near(&pi, &mut scan);
            }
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
