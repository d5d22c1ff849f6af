//! The packed covariance layout: which entries of the symmetric P the generated filter stores,
//! and where.
//!
//! Only the structural nonzeros on or above the diagonal are stored, row by row, columns
//! ascending. The generated crate carries the same map as two tables (`COV_ROW_START`,
//! `COV_COLS`), so runtime code can find any entry without a dense matrix.

use nav_synth::structure::Pattern;

/// Where each stored covariance entry lives in the packed array.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CovLayout {
    n: usize,
    /// `(row, column)` of each packed entry, `row <= column`, in storage order.
    entries: Vec<(usize, usize)>,
    /// Packed index of row `i`'s first entry; `row_start[n]` is the total.
    row_start: Vec<usize>,
}

impl CovLayout {
    /// The layout of the upper triangle of `pattern` (an n x n symmetric pattern).
    pub fn from_pattern(pattern: &Pattern) -> Self {
        let n = pattern.rows().min(pattern.cols());
        let mut entries = Vec::new();
        let mut row_start = Vec::with_capacity(n + 1);
        for i in 0..n {
            row_start.push(entries.len());
            // A symmetric pattern may be given with either triangle set; take the union.
            entries.extend(
                (i..n)
                    .filter(|&j| pattern.get(i, j) || pattern.get(j, i))
                    .map(|j| (i, j)),
            );
        }
        row_start.push(entries.len());
        Self {
            n,
            entries,
            row_start,
        }
    }

    /// Number of states.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of stored entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// `true` when nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// `(row, column)` of each stored entry, in storage order.
    pub fn entries(&self) -> &[(usize, usize)] {
        &self.entries
    }

    /// Packed index of row `i`'s first entry, for `i` in `0..=n`.
    pub fn row_start(&self) -> &[usize] {
        &self.row_start
    }

    /// Packed index of entry (i, j) in either order, or `None` when it is structurally zero
    /// or out of range.
    pub fn index(&self, i: usize, j: usize) -> Option<usize> {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        let start = *self.row_start.get(i)?;
        let end = *self.row_start.get(i + 1)?;
        let row = self.entries.get(start..end)?;
        row.binary_search_by_key(&j, |&(_, c)| c)
            .ok()
            .map(|k| start + k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packs_the_upper_triangle_row_by_row() {
        let mut p = Pattern::identity(4);
        p.set(0, 2);
        p.set(2, 0);
        p.set(3, 1); // lower triangle only: still stored once, as (1, 3)
        let layout = CovLayout::from_pattern(&p);
        assert_eq!(
            layout.entries(),
            &[(0, 0), (0, 2), (1, 1), (1, 3), (2, 2), (3, 3)]
        );
        assert_eq!(layout.row_start(), &[0, 2, 4, 5, 6]);
        assert_eq!(layout.len(), 6);
        assert_eq!(layout.index(2, 0), Some(1));
        assert_eq!(layout.index(3, 1), Some(3));
        assert_eq!(layout.index(0, 1), None);
        assert_eq!(layout.index(9, 9), None);
        // Every entry's index is its position.
        for (k, &(i, j)) in layout.entries().iter().enumerate() {
            assert_eq!(layout.index(i, j), Some(k));
            assert_eq!(layout.index(j, i), Some(k));
        }
    }
}
