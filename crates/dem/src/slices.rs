//! Disjoint mutable pieces of one slice, for the passes that hand each thread its own.

/// The disjoint, ascending pieces `ranges` of `data`.
pub(crate) fn split_ranges<'a, T>(
    mut data: &'a mut [T],
    ranges: &[(usize, usize)],
) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(ranges.len());
    let mut at = 0;
    for &(s, e) in ranges {
        let (_, rest) = data.split_at_mut(s - at);
        let (piece, rest) = rest.split_at_mut(e - s);
        out.push(piece);
        data = rest;
        at = e;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_ranges_gives_the_pieces_asked_for() {
        let mut v: Vec<u32> = (0..10).collect();
        let parts = split_ranges(&mut v, &[(1, 3), (3, 4), (7, 10)]);
        let got: Vec<Vec<u32>> = parts.into_iter().map(|p| p.to_vec()).collect();
        assert_eq!(got, vec![vec![1, 2], vec![3], vec![7, 8, 9]]);
    }
}
