//! What the two AVX-512 kernels share — the pair listing (`forces::wide`) and the rebuild's
//! candidate test (`neighbor::wide`): the check that the CPU can run them, and the periodic
//! wrap of a difference with [`crate::neighbor::MinImage::wrap`]'s arithmetic.

#![allow(unsafe_code)]

use std::arch::x86_64::*;

/// Whether this CPU has what the AVX-512 kernels are compiled for (F, VL, DQ).
pub(crate) fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
}

/// One difference component through `MinImage::wrap`: the same two selects, lane by lane
/// (above half the period, subtract it; then below minus half, add it).
///
/// # Safety
/// The CPU must have AVX-512 F ([`available`]).
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma,popcnt")]
#[inline]
pub(crate) unsafe fn wrap(x: __m512d, half: f64, len: f64) -> __m512d {
    let (h, l) = (_mm512_set1_pd(half), _mm512_set1_pd(len));
    let x = _mm512_mask_sub_pd(x, _mm512_cmp_pd_mask::<_CMP_GT_OQ>(x, h), x, l);
    _mm512_mask_add_pd(
        x,
        _mm512_cmp_pd_mask::<_CMP_LT_OQ>(x, _mm512_set1_pd(-half)),
        x,
        l,
    )
}
