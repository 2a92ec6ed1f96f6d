//! Low-discrepancy points in the unit cube: where the acquisition and the posterior look
//! first, the same points on every run (no randomness to seed).

const PRIMES: [u64; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];

fn radical_inverse(mut i: u64, base: u64) -> f64 {
    let (mut f, mut out) = (1.0, 0.0);
    while i > 0 {
        f /= base as f64;
        out += f * (i % base) as f64;
        i /= base;
    }
    out
}

/// The first `n` points of the Halton sequence in `dim` dimensions (index 0, the origin,
/// skipped). Past 16 axes the bases repeat with an offset, which is still space-filling
/// enough for a candidate set.
pub fn halton(n: usize, dim: usize) -> Vec<Vec<f64>> {
    (1..=n as u64)
        .map(|i| {
            (0..dim)
                .map(|d| radical_inverse(i + 97 * (d / PRIMES.len()) as u64, PRIMES[d % 16]))
                .collect()
        })
        .collect()
}
