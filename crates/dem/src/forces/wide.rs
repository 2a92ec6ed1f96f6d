//! The listing of plain pairs in AVX-512 registers: the test "do these two touch?" for eight
//! listed pairs at once, and the touching ones compressed into the queue of the batched
//! kernel ([`super::batched`]).
//!
//! Why. The profile of the pair pass (perf, the quick bench case, one thread) put half of its
//! time in the scalar listing loop — one listed pair at a time: load `j`'s sphere, form the
//! difference, wrap it, compare, store it into the queue slot — against a sixth in eq 3.1's
//! arithmetic itself. A dense bed lists about 2.8 pairs per contact, so the listing, not the
//! contact law, is the loop to widen. Here eight consecutive entries (of one row or several:
//! rows are four to five entries long) are read at once: their spheres whole and transposed
//! into lanes (hardware gathers measured slower on this project's AMD host), one vector
//! compare, and register compresses stored whole at the queue's end (compress-to-memory is
//! slow on some cores). The motion of a full batch of touching pairs is read the same way
//! ([`motion_across`]): after the listing was widened, the scalar gather of the bodies was the
//! hottest loop left in the pass, and reading them whole took 7 % off the pair stage (timed in
//! one process against the scalar gather, alternating 500 steps at a time).
//!
//! Same numbers. Every lane does the scalar loop's arithmetic in the scalar loop's order (the
//! difference, [`MinImage::wrap`]'s two selects, (x² + y²) + z² against (r_i + r_j)²), nothing
//! fused; the queue holds the touching pairs in list order, and [`scatter`] adds them in that
//! order, so where the batches of eight are cut does not matter. The forces are bit-identical
//! to the portable path's, which the test `wide_and_portable_listings_agree_bitwise` checks.

#![allow(unsafe_code)]

use super::*;
use std::arch::x86_64::*;

pub(super) use crate::simd::available;
use crate::simd::wrap;

// The listing reads a sphere as four doubles x, y, z, r (one aligned 32-byte load) and a
// history as three.
const _: () = assert!(
    std::mem::size_of::<Sphere>() == 32
        && std::mem::offset_of!(Sphere, r) == 24
        && std::mem::size_of::<Vec3>() == 24
);

/// The permutes that turn eight histories (x, y, z) in a row into x, y and z across the
/// lanes: per component, the indices into (h0, h1) and then into (that, h2).
const HISTORY: [([i64; 8], [i64; 8]); 3] = {
    let mut t = [([0i64; 8], [0i64; 8]); 3];
    let mut a = 0;
    while a < 3 {
        let mut l = 0;
        while l < 8 {
            // Word w of the 24. First permute: words 0..16 of (h0, h1) land in their lane;
            // the others keep l.
            let w = 3 * l + a;
            t[a].0[l] = if w < 16 { w as i64 } else { l as i64 };
            // Second: lanes from h2 take word w − 16 of it (index 8 + w − 16).
            t[a].1[l] = if w < 16 { l as i64 } else { (w - 8) as i64 };
            l += 1;
        }
        a += 1;
    }
    t
};

/// Touching pairs waiting for the kernel: a group of eight appends up to eight at slot
/// `n < LANES`, so twice the lanes always hold them.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Staged {
    d: [[f64; 2 * LANES]; 3],
    rsum: [f64; 2 * LANES],
    shear: [[f64; 2 * LANES]; 3],
    queued: [u64; 2 * LANES],
}

impl Staged {
    /// The first `n` staged pairs into `lanes` (their geometry and history).
    #[inline(always)]
    fn take(&self, n: usize, lanes: &mut Lanes) {
        for l in 0..n {
            for a in 0..3 {
                lanes.d[a][l] = self.d[a][l];
                lanes.shear[a][l] = self.shear[a][l];
            }
            lanes.rsum[l] = self.rsum[l];
        }
    }

    /// Moves the pairs staged after the first [`LANES`] to the front.
    #[inline(always)]
    fn shift(&mut self) {
        for a in 0..3 {
            self.d[a].copy_within(LANES.., 0);
            self.shear[a].copy_within(LANES.., 0);
        }
        self.rsum.copy_within(LANES.., 0);
        self.queued.copy_within(LANES.., 0);
    }
}

/// The near entries of `rows`, as [`rows_batched`] evaluates them, with the listing in
/// AVX-512 registers.
///
/// Rows are short (four to five entries in a dense bed), so the lanes are filled across rows:
/// the near entries of consecutive rows are contiguous but for the far entries of the few
/// rows across the periodic boundary, which end one run and start the next.
///
/// # Safety
/// The CPU must have AVX-512 F, VL and DQ ([`available`]). The raw reads and writes stay
/// within slices taken (bounds-checked) for the entries at hand.
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma,popcnt")]
pub(super) unsafe fn near_rows(
    k: &Kernel<'_>,
    rows: std::ops::Range<usize>,
    out: &mut Out<'_>,
    s: &mut PassStats,
) {
    let c = Consts {
        law: Law::new(&k.cfg.law, k.cfg.dt),
        friction: k.cfg.friction,
    };
    // Locals, not fields of a struct: so the compiler sees that the lanes and the results
    // do not alias, and keeps eq 3.1 in vector registers.
    let mut st = Staged {
        d: [[0.0; 2 * LANES]; 3],
        rsum: [0.0; 2 * LANES],
        shear: [[0.0; 2 * LANES]; 3],
        queued: [0; 2 * LANES],
    };
    let mut lanes = Lanes::default();
    let mut res = LanesOut::default();
    let mut n = 0;
    let periodic = [0, 1].map(|a| (k.image.len(a) != 0.0).then(|| k.image.half_len(a)));
    let lane = _mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0);
    let zero = _mm512_setzero_pd();
    let end = k.offsets[rows.end] as usize;
    let mut start = k.offsets[rows.start] as usize;
    let mut rows = rows;
    loop {
        // The next row with far entries ends this run of near entries.
        let stop = rows.find(|&i| k.split[i] != k.offsets[i + 1]);
        let seg = start..stop.map_or(end, |i| k.split[i] as usize);
        let mut e = seg.start;
        while e < seg.end {
            let cnt = (seg.end - e).min(LANES);
            let m = ((1u32 << cnt) - 1) as __mmask8;
            let (js, is) = (&k.js[e..e + cnt], &k.row_of[e..e + cnt]);
            let [xi, yi, zi, ri] = spheres_across(k.spheres, is, cnt);
            let [xj, yj, zj, rj] = spheres_across(k.spheres, js, cnt);
            let mut dx = [
                _mm512_sub_pd(xi, xj),
                _mm512_sub_pd(yi, yj),
                _mm512_sub_pd(zi, zj),
            ];
            for (a, p) in periodic.iter().enumerate() {
                if let Some((half, len)) = *p {
                    dx[a + 1] = wrap(dx[a + 1], half, len);
                }
            }
            let rsum = _mm512_add_pd(ri, rj);
            let d2 = _mm512_add_pd(
                _mm512_add_pd(_mm512_mul_pd(dx[0], dx[0]), _mm512_mul_pd(dx[1], dx[1])),
                _mm512_mul_pd(dx[2], dx[2]),
            );
            let touch = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(m, d2, _mm512_mul_pd(rsum, rsum));
            // The histories of all eight into the lanes, and cleared in the list: a pair
            // apart keeps the zero, a touching one gets its new history from `scatter`.
            let local = e - out.entry_base;
            let sh = &mut out.shear[local..local + cnt];
            let shp = sh.as_mut_ptr() as *mut f64;
            let words = (1u32 << (3 * cnt)) - 1;
            let part = |q: usize| (words >> (8 * q)) as __mmask8;
            let (h0, h1, h2) = (
                _mm512_maskz_loadu_pd(part(0), shp),
                _mm512_maskz_loadu_pd(part(1), shp.add(8)),
                _mm512_maskz_loadu_pd(part(2), shp.add(16)),
            );
            // Eight (x, y, z) in a row into x, y and z across the lanes: lane l's component a
            // is word 3l + a of the 24; the first permute takes the words of h0 and h1, the
            // second those of h2 (indices 8.. pick from the second operand).
            let hist = HISTORY.map(|(lo, hi)| {
                let t = _mm512_permutex2var_pd(h0, _mm512_loadu_epi64(lo.as_ptr()), h1);
                _mm512_permutex2var_pd(t, _mm512_loadu_epi64(hi.as_ptr()), h2)
            });
            for q in 0..3 {
                _mm512_mask_storeu_pd(shp.add(8 * q), part(q), zero);
            }
            // Queue tags: the row in the high word, the entry (relative to the block) low.
            let rows =
                _mm512_cvtepu32_epi64(_mm256_maskz_loadu_epi32(m, is.as_ptr() as *const i32));
            let tags = _mm512_or_si512(
                _mm512_slli_epi64::<32>(rows),
                _mm512_add_epi64(_mm512_set1_epi64(local as i64), lane),
            );
            let st = &mut st;
            for a in 0..3 {
                let packed = _mm512_maskz_compress_pd(touch, dx[a]);
                _mm512_storeu_pd(st.d[a].as_mut_ptr().add(n), packed);
                let packed = _mm512_maskz_compress_pd(touch, hist[a]);
                _mm512_storeu_pd(st.shear[a].as_mut_ptr().add(n), packed);
            }
            _mm512_storeu_pd(
                st.rsum.as_mut_ptr().add(n),
                _mm512_maskz_compress_pd(touch, rsum),
            );
            _mm512_storeu_si512(
                st.queued.as_mut_ptr().add(n) as *mut __m512i,
                _mm512_maskz_compress_epi64(touch, tags),
            );
            n += touch.count_ones() as usize;
            if n >= LANES {
                st.take(LANES, &mut lanes);
                let queued = &st.queued[..LANES];
                motion_across(k, &st.queued, out.entry_base, &mut lanes);
                contact_lanes(&c, &lanes, &mut res);
                scatter(k, queued, &res, out, s);
                st.shift();
                n -= LANES;
            }
            e += cnt;
        }
        match stop {
            Some(i) => start = k.offsets[i + 1] as usize,
            None => break,
        }
    }
    if n > 0 {
        st.take(n, &mut lanes);
        let queued = &st.queued[..n];
        gather_motion(k, queued, out.entry_base, &mut lanes);
        pad_lanes(&mut lanes, n);
        contact_lanes(&c, &lanes, &mut res);
        scatter(k, queued, &res, out, s);
    }
}

/// The spheres `idx[..cnt]` as x, y, z and r across eight lanes (lanes past `cnt` repeat the
/// first; the caller masks them off): eight rows of four read whole, then transposed.
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma,popcnt")]
#[inline]
unsafe fn spheres_across(spheres: &[Sphere], idx: &[u32], cnt: usize) -> [__m512d; 4] {
    let row = |l: usize| {
        let sp: &Sphere = &spheres[idx[if l < cnt { l } else { 0 }] as usize];
        sp as *const Sphere as *const f64
    };
    let pair = |l: usize| {
        let lo = _mm512_castpd256_pd512(_mm256_load_pd(row(l)));
        _mm512_insertf64x4::<1>(lo, _mm256_load_pd(row(l + 1)))
    };
    let (p01, p23, p45, p67) = (pair(0), pair(2), pair(4), pair(6));
    // Per 128-bit lane: (x0 x2 | z0 z2 | x1 x3 | z1 z3) and (y0 y2 | r0 r2 | y1 y3 | r1 r3).
    let (xz03, yr03) = (_mm512_unpacklo_pd(p01, p23), _mm512_unpackhi_pd(p01, p23));
    let (xz47, yr47) = (_mm512_unpacklo_pd(p45, p67), _mm512_unpackhi_pd(p45, p67));
    let first = _mm512_set_epi64(13, 9, 12, 8, 5, 1, 4, 0);
    let second = _mm512_set_epi64(15, 11, 14, 10, 7, 3, 6, 2);
    [
        _mm512_permutex2var_pd(xz03, first, xz47),
        _mm512_permutex2var_pd(yr03, first, yr47),
        _mm512_permutex2var_pd(xz03, second, xz47),
        _mm512_permutex2var_pd(yr03, second, yr47),
    ]
}

/// [`gather_motion`] for a full batch in AVX-512 registers: the sixteen bodies (one 64-byte
/// record each: v, 1/m, ω, 1/I) read whole and transposed into lanes, the radii with
/// [`spheres_across`], then the same arithmetic lane by lane (v_i − v_j, and r_i ω_i + r_j ω_j
/// as two products and a sum, nothing fused): the lanes are `gather_motion`'s to the bit.
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma,popcnt")]
#[inline]
unsafe fn motion_across(k: &Kernel<'_>, queued: &[u64; 2 * LANES], base: usize, lanes: &mut Lanes) {
    let (mut is, mut js) = ([0u32; LANES], [0u32; LANES]);
    for l in 0..LANES {
        let (i, local) = unpack(queued[l]);
        is[l] = i as u32;
        js[l] = k.js[local + base];
    }
    let body = |b: u32| {
        let b: &Body = &k.bodies[b as usize];
        _mm512_load_pd(b as *const Body as *const f64)
    };
    let (bi, bj) = (transpose(is.map(body)), transpose(js.map(body)));
    let [.., ri] = spheres_across(k.spheres, &is, LANES);
    let [.., rj] = spheres_across(k.spheres, &js, LANES);
    for a in 0..3 {
        let v = _mm512_sub_pd(bi[a], bj[a]);
        let arm = _mm512_add_pd(_mm512_mul_pd(ri, bi[4 + a]), _mm512_mul_pd(rj, bj[4 + a]));
        _mm512_storeu_pd(lanes.v[a].as_mut_ptr(), v);
        _mm512_storeu_pd(lanes.arm[a].as_mut_ptr(), arm);
    }
    _mm512_storeu_pd(lanes.im[0].as_mut_ptr(), bi[3]);
    _mm512_storeu_pd(lanes.im[1].as_mut_ptr(), bj[3]);
}

// A body is one 64-byte record of eight doubles: v (0..3), 1/m (3), ω (4..7), 1/I (7).
const _: () = assert!(
    std::mem::size_of::<Body>() == 64
        && std::mem::align_of::<Body>() == 64
        && std::mem::offset_of!(Body, im) == 24
        && std::mem::offset_of!(Body, w) == 32
);

/// Eight rows of eight doubles into eight columns: word c of row l becomes lane l of
/// column c (pairs of rows interleaved, then 128-bit blocks twice).
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma,popcnt")]
#[inline]
unsafe fn transpose(r: [__m512d; 8]) -> [__m512d; 8] {
    // t: per 128-bit block, (row 2m, row 2m + 1) of the even words (lo) and the odd (hi).
    let lo = |a: usize| _mm512_unpacklo_pd(r[a], r[a + 1]);
    let hi = |a: usize| _mm512_unpackhi_pd(r[a], r[a + 1]);
    let t = [lo(0), hi(0), lo(2), hi(2), lo(4), hi(4), lo(6), hi(6)];
    // u: blocks 0 and 2 (words 0, 4 or 1, 5) and 1 and 3 (words 2, 6 or 3, 7) of four rows.
    let u = |a: usize, b: usize| {
        (
            _mm512_shuffle_f64x2::<0x88>(t[a], t[b]),
            _mm512_shuffle_f64x2::<0xDD>(t[a], t[b]),
        )
    };
    let ((u04e, u26e), (u15e, u37e)) = (u(0, 2), u(1, 3));
    let ((u04o, u26o), (u15o, u37o)) = (u(4, 6), u(5, 7));
    let c = |a: __m512d, b: __m512d| {
        (
            _mm512_shuffle_f64x2::<0x88>(a, b),
            _mm512_shuffle_f64x2::<0xDD>(a, b),
        )
    };
    let ((c0, c4), (c2, c6)) = (c(u04e, u04o), c(u26e, u26o));
    let ((c1, c5), (c3, c7)) = (c(u15e, u15o), c(u37e, u37o));
    [c0, c1, c2, c3, c4, c5, c6, c7]
}
