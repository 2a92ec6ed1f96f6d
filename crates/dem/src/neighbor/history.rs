//! The contact histories a rebuild carries over: the old list's tangential (and rolling)
//! springs looked up by pair and filed into the new rows, permuted with the particles.

use super::*;

/// Old contact history re-indexed by the new particle order: row `a` holds `(b, shear, roll)`
/// for the pairs (a, b), a < b, whose history was non-zero.
pub(super) struct OldHistory {
    pub(super) offsets: Vec<u32>,
    pub(super) b: Vec<u32>,
    pub(super) shear: Vec<Vec3>,
    pub(super) roll: Vec<Vec3>,
}

impl OldHistory {
    pub(super) fn collect(
        old: &NeighborList,
        n: usize,
        inv_perm: Option<&[u32]>,
        has_roll: bool,
    ) -> Self {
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
    pub(super) fn find(&self, a: usize, b: u32) -> Option<usize> {
        let (s, e) = (self.offsets[a] as usize, self.offsets[a + 1] as usize);
        self.b[s..e].binary_search(&b).ok().map(|k| s + k)
    }
}

/// Where a rebuild finds the history of the pairs it lists.
pub(super) enum History<'a> {
    /// The particles kept their numbers and which of them are fixed: every pair is listed
    /// in the same row as at the last build (a mobile–mobile pair from the lower index, a
    /// mobile–fixed one from the mobile side), ascending, so old row `i` is itself the
    /// history of row `i`, merged in one walk.
    Same(&'a NeighborList),
    /// Renumbered by a sort, the same particles fixed: a pair's old row is that of its
    /// lower old number (mobile–mobile) or of its mobile particle, found through
    /// `new_to_old` while the scan runs, in parallel, with no re-filing first.
    Moved {
        old: &'a NeighborList,
        new_to_old: &'a [u32],
        /// Per particle (new numbers), zero for a fixed one.
        inv_mass: &'a [f64],
    },
    /// Anything else (the fixed particles changed): re-filed by the new numbers first.
    Refiled(OldHistory),
}

impl History<'_> {
    /// Appends the history of row `i`'s pairs `row` (ascending) to `shear` (and `roll`), zero
    /// for a new pair; returns how many have some.
    #[inline]
    pub(super) fn carry(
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
            History::Moved {
                old,
                new_to_old,
                inv_mass,
            } => {
                let oi = new_to_old[i];
                let has_old_roll = has_roll && !old.roll.is_empty();
                for &j in row {
                    let oj = new_to_old[j as usize];
                    // Filed under the lower old number, or the mobile side; the other row's
                    // view of the pair is the opposite displacement.
                    let (owner, other, flip) = if oi < oj || inv_mass[j as usize] == 0.0 {
                        (oi, oj, false)
                    } else {
                        (oj, oi, true)
                    };
                    let (s, e) = (
                        old.offsets[owner as usize] as usize,
                        old.offsets[owner as usize + 1] as usize,
                    );
                    let found = old.j[s..e].binary_search(&other).ok().map(|k| s + k);
                    let (mut h, mut r) = found.map_or((Vec3::zeros(), Vec3::zeros()), |k| {
                        let r = if has_old_roll {
                            old.roll[k]
                        } else {
                            Vec3::zeros()
                        };
                        (old.shear[k], r)
                    });
                    // As `Refiled` gives it: an all-zero history as +0, a flipped one negated.
                    if h == Vec3::zeros() && r == Vec3::zeros() {
                        (h, r) = (Vec3::zeros(), Vec3::zeros());
                    } else if flip {
                        (h, r) = (-h, -r);
                    }
                    touching += u32::from(h != Vec3::zeros());
                    shear.push(h);
                    if has_roll {
                        roll.push(r);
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
