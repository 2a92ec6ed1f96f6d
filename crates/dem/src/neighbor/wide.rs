//! The candidate test of a rebuild in AVX-512 registers: eight candidates of a cell range per
//! group, their squared distance against their squared cutoff in one vector compare.
//!
//! Why. perf on the quick bench case (one thread) put a fifth of a step's samples in
//! [`scan_rows`](super::scan::scan_rows), three quarters of a rebuild, and its AVX-512 build
//! of [`test_range`](super::scan::test_range)'s lane arrays came out as loads of one double
//! into half registers and stack spills, not as whole-register arithmetic. Here a group is
//! four loads, the differences, the two wraps, the distance and the cutoff, and a compare.
//! Timed in one process against the portable test, the same steps alternating 500 at a time
//! (so the host's load falls on both alike), the neighbour stage took 30 % less.
//!
//! Same pairs. Each lane does [`separation`](super::scan::separation)'s arithmetic in its
//! order — `p − c` per axis, [`MinImage::wrap`]'s two selects, `(dx² + dy²) + dz²` against
//! `((r_p + r_c) + skin)²` — with nothing fused, and the hits are handed to `keep` in
//! ascending order: the list is the portable test's to the bit, which the test
//! `every_scan_lists_the_same_pairs` checks.

#![allow(unsafe_code)]

use super::scan::*;
use super::*;
use std::arch::x86_64::*;

pub(super) use crate::simd::available;
use crate::simd::wrap;

/// [`rows_with`] with the AVX-512 test.
///
/// # Safety
/// The CPU must have AVX-512 F, VL and DQ ([`available`]).
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma,popcnt")]
pub(super) unsafe fn scan_rows(sc: &Scan<'_>, i0: usize, i1: usize) -> ChunkRows {
    rows_with(sc, i0, i1, Wide)
}

/// The AVX-512 [`CandidateTest`]; only [`scan_rows`] (which has the features) uses it.
#[derive(Clone, Copy)]
struct Wide;

/// A row's particle in lanes, and the periods of y and z where periodic.
pub(super) struct WideRow {
    p: [__m512d; 3],
    rp: __m512d,
    skin: __m512d,
    periodic: [Option<(f64, f64)>; 2],
}

impl CandidateTest for Wide {
    type Row = WideRow;

    #[inline(always)]
    fn row(self, p: &Vec3, rp: f64, skin: f64, image: &MinImage) -> WideRow {
        // SAFETY: a `Wide` exists only inside `scan_rows`, which runs only where
        // `available()` said the CPU has the features.
        unsafe { row_512(p, rp, skin, image) }
    }

    #[inline(always)]
    fn test<F: FnMut(usize)>(
        self,
        row: &WideRow,
        cells: &CellOrdered,
        range: std::ops::Range<usize>,
        keep: F,
    ) {
        // SAFETY: as for `row`.
        unsafe { test_range_512(row, cells, range, keep) }
    }
}

#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma,popcnt")]
#[inline]
unsafe fn row_512(p: &Vec3, rp: f64, skin: f64, image: &MinImage) -> WideRow {
    WideRow {
        p: [
            _mm512_set1_pd(p.x),
            _mm512_set1_pd(p.y),
            _mm512_set1_pd(p.z),
        ],
        rp: _mm512_set1_pd(rp),
        skin: _mm512_set1_pd(skin),
        // An open axis passes its difference through `wrap` unchanged (its half-period is
        // infinite), so it is left out: the same values.
        periodic: [0, 1].map(|a| (image.len(a) != 0.0).then(|| image.half_len(a))),
    }
}

/// [`test_range`](super::scan::test_range) in AVX-512 registers: `keep(k)` for every `k` of
/// `range` within the cutoff of `row`'s particle, ascending.
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma,popcnt")]
#[inline]
unsafe fn test_range_512<F: FnMut(usize)>(
    row: &WideRow,
    cells: &CellOrdered,
    range: std::ops::Range<usize>,
    mut keep: F,
) {
    let (mut k, e) = (range.start, range.end);
    // Every group reads eight lanes from k < e: the columns must hold them (they are padded
    // by a group, [`CellOrdered::of`]); a range past that is a bug, not a case to test.
    let len = cells
        .x
        .len()
        .min(cells.y.len())
        .min(cells.z.len())
        .min(cells.r.len());
    assert!(e + SCAN_LANES <= len + 1, "cell columns not padded");
    let [px, py, pz] = row.p;
    let (xs, ys, zs, rs) = (
        cells.x.as_ptr(),
        cells.y.as_ptr(),
        cells.z.as_ptr(),
        cells.r.as_ptr(),
    );
    while k < e {
        let x = _mm512_loadu_pd(xs.add(k));
        let y = _mm512_loadu_pd(ys.add(k));
        let z = _mm512_loadu_pd(zs.add(k));
        let r = _mm512_loadu_pd(rs.add(k));
        let dx = _mm512_sub_pd(px, x);
        let mut dy = _mm512_sub_pd(py, y);
        let mut dz = _mm512_sub_pd(pz, z);
        if let Some((half, l)) = row.periodic[0] {
            dy = wrap(dy, half, l);
        }
        if let Some((half, l)) = row.periodic[1] {
            dz = wrap(dz, half, l);
        }
        let d2 = _mm512_add_pd(
            _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)),
            _mm512_mul_pd(dz, dz),
        );
        let cut = _mm512_add_pd(_mm512_add_pd(row.rp, r), row.skin);
        let in_range = ((1u32 << (e - k).min(SCAN_LANES)) - 1) as __mmask8;
        let mut hits = u32::from(_mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(
            in_range,
            d2,
            _mm512_mul_pd(cut, cut),
        ));
        while hits != 0 {
            keep(k + hits.trailing_zeros() as usize);
            hits &= hits - 1;
        }
        k += SCAN_LANES;
    }
}
