//! Sparsity patterns: which entries of a matrix can be nonzero.

use std::fmt;

/// A rows x cols boolean pattern.
#[derive(Clone, PartialEq, Eq)]
pub struct Pattern {
    rows: usize,
    cols: usize,
    bits: Vec<bool>,
}

impl Pattern {
    /// All zero.
    pub fn empty(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            bits: vec![false; rows * cols],
        }
    }
    /// Every entry (a dense n x n matrix).
    pub fn full(n: usize) -> Self {
        Self {
            rows: n,
            cols: n,
            bits: vec![true; n * n],
        }
    }
    /// The identity pattern.
    pub fn identity(n: usize) -> Self {
        let mut p = Self::empty(n, n);
        for i in 0..n {
            p.set(i, i);
        }
        p
    }
    /// Rows.
    pub fn rows(&self) -> usize {
        self.rows
    }
    /// Columns.
    pub fn cols(&self) -> usize {
        self.cols
    }
    /// Whether (i, j) can be nonzero.
    pub fn get(&self, i: usize, j: usize) -> bool {
        i < self.rows && j < self.cols && self.bits[i * self.cols + j]
    }
    /// Mark (i, j) as possibly nonzero.
    pub fn set(&mut self, i: usize, j: usize) {
        if i < self.rows && j < self.cols {
            self.bits[i * self.cols + j] = true;
        }
    }
    /// Number of possibly nonzero entries.
    pub fn nnz(&self) -> usize {
        self.bits.iter().filter(|b| **b).count()
    }
    /// Possibly nonzero entries on or above the diagonal (for symmetric patterns).
    pub fn nnz_upper(&self) -> usize {
        (0..self.rows)
            .map(|i| (i..self.cols).filter(|&j| self.get(i, j)).count())
            .sum()
    }
    /// Columns of row `i` that can be nonzero.
    pub fn row(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.cols).filter(move |&j| self.get(i, j))
    }
    /// Union with another pattern of the same size.
    pub fn union(&self, o: &Self) -> Self {
        let mut p = self.clone();
        for (a, b) in p.bits.iter_mut().zip(&o.bits) {
            *a |= *b;
        }
        p
    }
    /// Boolean product: (A B)_ij possibly nonzero when some A_ik and B_kj are.
    pub fn product(&self, o: &Self) -> Self {
        let mut p = Self::empty(self.rows, o.cols);
        for i in 0..self.rows {
            for k in self.row(i).collect::<Vec<_>>() {
                for j in 0..o.cols {
                    if o.get(k, j) {
                        p.set(i, j);
                    }
                }
            }
        }
        p
    }
    /// Transpose.
    pub fn transpose(&self) -> Self {
        let mut p = Self::empty(self.cols, self.rows);
        for i in 0..self.rows {
            for j in self.row(i).collect::<Vec<_>>() {
                p.set(j, i);
            }
        }
        p
    }
    /// Make symmetric (union with the transpose).
    pub fn symmetrised(&self) -> Self {
        self.union(&self.transpose())
    }
    /// `true` when every entry of `self` is also in `o`.
    pub fn is_subset(&self, o: &Self) -> bool {
        self.bits.iter().zip(&o.bits).all(|(a, b)| !a || *b)
    }
}

impl fmt::Debug for Pattern {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Pattern {}x{} nnz {}", self.rows, self.cols, self.nnz())
    }
}

impl fmt::Display for Pattern {
    /// One text row per matrix row: `#` possibly nonzero, `.` structurally zero.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for i in 0..self.rows {
            let line: String = (0..self.cols)
                .map(|j| if self.get(i, j) { '#' } else { '.' })
                .collect();
            writeln!(f, "{line}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn product_and_transpose() {
        let mut a = Pattern::empty(2, 3);
        a.set(0, 1);
        a.set(1, 2);
        let mut b = Pattern::empty(3, 2);
        b.set(1, 0);
        let c = a.product(&b);
        assert!(c.get(0, 0) && !c.get(0, 1) && !c.get(1, 0));
        assert_eq!(a.transpose().transpose(), a);
        assert_eq!(c.nnz(), 1);
    }
}
