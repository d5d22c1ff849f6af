//! Loops over a packed symmetric covariance: the kernels of the compact filters navsynth
//! generates for small-flash targets.
//!
//! A compact filter keeps the model-specific arithmetic (the entries of Phi, Qd, H, the
//! initialisation Jacobian) as generated straight-line code and leaves the covariance algebra,
//! which is the same for every model, to these loops. That trades a little speed for a filter
//! whose size grows with the number of distinct measurement kinds instead of with
//! `n^2 x measurements`.
//!
//! Layout: the full upper triangle of an `N x N` symmetric matrix, row by row, columns
//! ascending (`N (N + 1) / 2` entries), as [`packed_index`] gives. Every function is panic-free:
//! out-of-range indices read as zero and are never written (the generated tables are in range by
//! construction, and the generated crates' tests check the results against a dense EKF).

use crate::filter::{FilterError, Outcome};
use crate::math::Real;

/// Packed index of entry `(i, j)` (either order) of an `n x n` symmetric matrix stored as its
/// full upper triangle, row by row.
#[inline]
pub const fn packed_index(n: usize, i: usize, j: usize) -> usize {
    let (i, j) = if i <= j { (i, j) } else { (j, i) };
    // Row i starts after rows 0..i, which hold n, n-1, ..., n-i+1 entries.
    i * (2 * n + 1 - i) / 2 + (j - i)
}

/// Number of stored entries of an `n x n` packed symmetric matrix.
#[inline]
pub const fn packed_len(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Row `l` of the symmetric matrix, `out[c] = P(l, c)`: the entries left of the diagonal are
/// column `l` of the rows above (stride shrinking by one per row), the rest is row `l` itself
/// (contiguous). Out-of-range entries read as zero.
#[inline]
fn row_of<T: Real, const N: usize>(p: &[T], l: usize, out: &mut [T; N]) {
    let mut start = 0usize; // packed index of row c's first entry
    for (c, o) in out.iter_mut().enumerate().take(l) {
        *o = p.get(start + (l - c)).copied().unwrap_or(T::ZERO);
        start += N - c;
    }
    let mut row = p.iter().skip(start);
    for o in out.iter_mut().skip(l) {
        *o = row.next().copied().unwrap_or(T::ZERO);
    }
}

/// `acc += f * v`, elementwise.
#[inline]
fn axpy<T: Real, const N: usize>(acc: &mut [T; N], f: T, v: &[T; N]) {
    for (a, &x) in acc.iter_mut().zip(v.iter()) {
        *a += f * x;
    }
}

/// One sparse row vector: nonzero columns and their values.
#[derive(Clone, Copy, Debug)]
pub struct SparseRow<'a, T> {
    /// Columns of the structural nonzeros, ascending.
    pub cols: &'a [u16],
    /// Their values (same length as `cols`).
    pub vals: &'a [T],
}

impl<T: Real> SparseRow<'_, T> {
    /// `self . v`.
    #[inline]
    pub fn dot(&self, v: &[T]) -> T {
        let mut s = T::ZERO;
        for (&c, &h) in self.cols.iter().zip(self.vals) {
            s += h * v.get(usize::from(c)).copied().unwrap_or(T::ZERO);
        }
        s
    }

    /// `true` when every value is finite.
    pub fn is_finite(&self) -> bool {
        self.vals.iter().all(|v| v.is_finite())
    }

    /// `a = P h^T` for this row `h`: a sum of the rows of P the nonzeros of `h` pick.
    fn covariance_times<const N: usize>(&self, p: &[T], a: &mut [T; N]) {
        *a = [T::ZERO; N];
        let mut row = [T::ZERO; N];
        for (&c, &h) in self.cols.iter().zip(self.vals) {
            row_of(p, usize::from(c), &mut row);
            axpy(a, h, &row);
        }
    }
}

/// One scalar component of a measurement: its Jacobian row and noise variance.
#[derive(Clone, Copy, Debug)]
pub struct ScalarMeasurement<'a, T> {
    /// The Jacobian row `h` (nonzeros only).
    pub h: SparseRow<'a, T>,
    /// Noise variance `r`.
    pub r: T,
}

/// `P <- P - sum_k a_k a_k^T / s_k` over the packed upper triangle, in one pass (the covariance
/// step of `D` sequential scalar updates with their gain vectors `a_k = P_k h_k^T` and
/// variances `s_k`). Rows where every `a_k` is exactly zero are skipped: nothing in them can
/// change.
fn downdate<T: Real, const N: usize, const D: usize>(p: &mut [T], a: &[[T; N]; D], inv_s: &[T; D]) {
    // Interleaved copy, at[j][k] = a_k[j], so the inner loop reads one contiguous run.
    let mut at = [[T::ZERO; D]; N];
    for (j, v) in at.iter_mut().enumerate() {
        for (k, x) in v.iter_mut().enumerate() {
            *x = a[k][j];
        }
    }
    let mut rest: &mut [T] = p;
    for (i, ai) in at.iter().enumerate() {
        let len = N - i;
        let Some((row, tail)) = core::mem::take(&mut rest).split_at_mut_checked(len) else {
            return;
        };
        rest = tail;
        let mut g = [T::ZERO; D];
        for ((gk, &aik), &sk) in g.iter_mut().zip(ai).zip(inv_s) {
            *gk = aik * sk;
        }
        if g.iter().all(|&v| v == T::ZERO) {
            continue;
        }
        let Some(cols) = at.get(i..) else { return };
        for (pij, aj) in row.iter_mut().zip(cols) {
            let mut d = T::ZERO;
            for (&gk, &ajk) in g.iter().zip(aj) {
                d += gk * ajk;
            }
            *pij -= d;
        }
    }
}

/// `true` for a finite, strictly positive value (NaN is not).
#[inline]
fn positive<T: Real>(v: T) -> bool {
    v > T::ZERO && v.is_finite()
}

/// Joint normalised innovation squared `y^T S^-1 y` by Cholesky; `None` unless `S` is
/// symmetric positive definite (numerically).
// Index loops: the Cholesky recurrences read as written in the textbooks.
#[allow(clippy::needless_range_loop)]
pub fn joint_nis<T: Real, const D: usize>(s: &[[T; D]; D], y: &[T; D]) -> Option<T> {
    // Lower Cholesky factor L (S = L L^T), then forward substitution L w = y: nis = |w|^2.
    let mut l = [[T::ZERO; D]; D];
    for i in 0..D {
        for j in 0..=i {
            let mut sum = s[i][j];
            for k in 0..j {
                sum -= l[i][k] * l[j][k];
            }
            if i == j {
                if !positive(sum) {
                    return None;
                }
                l[i][i] = sum.sqrt();
            } else {
                l[i][j] = sum / l[j][j];
            }
        }
    }
    let mut nis = T::ZERO;
    let mut w = [T::ZERO; D];
    for i in 0..D {
        let mut sum = y[i];
        for k in 0..i {
            sum -= l[i][k] * w[k];
        }
        w[i] = sum / l[i][i];
        nis += w[i] * w[i];
    }
    nis.is_finite().then_some(nis)
}

/// A gated measurement update of `D` scalar components, applied as sequential scalar updates.
///
/// `innovation` is measured minus predicted at the prior state (`z - h(nominal) - H x`). The
/// prior innovation covariance `S = H P H^T + R` gives each component's variance and the joint
/// NIS; when the NIS exceeds `gate` the outcome is returned with `accepted: false` and nothing
/// changes. Otherwise the components are applied one after another (each with the innovation
/// corrected for the state change of the earlier ones), which equals the joint update.
///
/// Errors (nothing changes): `NonFinite` for a non-finite Jacobian, noise or innovation,
/// `NotPositive` when `S` is not positive definite, `Diverged` when a sequential variance is.
pub fn gated_update<T: Real, const N: usize, const D: usize>(
    p: &mut [T],
    x: &mut [T; N],
    rows: &[ScalarMeasurement<'_, T>; D],
    innovation: [T; D],
    gate: T,
) -> Result<Outcome<T, D>, FilterError> {
    if !rows.iter().all(|m| m.h.is_finite() && m.r.is_finite()) {
        return Err(FilterError::NonFinite);
    }
    if !innovation.iter().all(|y| y.is_finite()) {
        return Err(FilterError::NonFinite);
    }
    // Prior: a_k = P h_k^T, S_kl = h_k a_l + r_k delta_kl.
    let mut a = [[T::ZERO; N]; D];
    for (m, ak) in rows.iter().zip(a.iter_mut()) {
        m.h.covariance_times(p, ak);
    }
    let mut s = [[T::ZERO; D]; D];
    for k in 0..D {
        for l in 0..D {
            s[k][l] = rows[k].h.dot(&a[l]);
        }
        s[k][k] += rows[k].r;
    }
    let mut variance = [T::ZERO; D];
    for k in 0..D {
        variance[k] = s[k][k];
        if !positive(variance[k]) {
            return Err(FilterError::NotPositive);
        }
    }
    let nis = joint_nis(&s, &innovation).ok_or(FilterError::NotPositive)?;
    if nis > gate {
        return Ok(Outcome {
            innovation,
            variance,
            nis,
            accepted: false,
        });
    }
    // Sequential form, from the prior P alone: with a_m the gain vectors of the components
    // before k, P_k h_k^T = a_k - sum_m a_m (h_k a_m) / s_m. Everything is computed and checked
    // before anything is written.
    let mut inv_s = [T::ZERO; D];
    for k in 0..D {
        for m in 0..k {
            let c = rows[k].h.dot(&a[m]) * inv_s[m];
            let (done, rest) = a.split_at_mut(k);
            if let (Some(am), Some(ak)) = (done.get(m), rest.first_mut()) {
                for (v, &w) in ak.iter_mut().zip(am.iter()) {
                    *v -= w * c;
                }
            }
        }
        let sk = rows[k].h.dot(&a[k]) + rows[k].r;
        if !positive(sk) {
            return Err(FilterError::Diverged);
        }
        inv_s[k] = T::ONE / sk;
    }
    let mut x_new = *x;
    for (k, m) in rows.iter().enumerate() {
        // Innovation of component k at the current state.
        let mut dx_h = T::ZERO;
        for (&c, &h) in m.h.cols.iter().zip(m.h.vals) {
            let c = usize::from(c);
            if let (Some(&now), Some(&before)) = (x_new.get(c), x.get(c)) {
                dx_h += h * (now - before);
            }
        }
        let scaled = (innovation[k] - dx_h) * inv_s[k];
        for (xi, &ai) in x_new.iter_mut().zip(a[k].iter()) {
            *xi += ai * scaled;
        }
    }
    if !x_new.iter().all(|v| v.is_finite()) {
        return Err(FilterError::Diverged);
    }
    downdate(p, &a, &inv_s);
    *x = x_new;
    Ok(Outcome {
        innovation,
        variance,
        nis,
        accepted: true,
    })
}

/// The transition matrix of a predict step: the identity except the rows listed, which are
/// given as sparse rows (`R` of them, ascending row indices).
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a, T, const R: usize> {
    /// The rows that differ from the identity, ascending.
    pub rows: &'a [u16; R],
    /// Those rows' nonzeros.
    pub phi: [SparseRow<'a, T>; R],
}

impl<T: Real, const R: usize> Transition<'_, T, R> {
    /// `true` when every value is finite.
    pub fn is_finite(&self) -> bool {
        self.phi.iter().all(|r| r.is_finite())
    }

    /// `x <- Phi x`.
    pub fn propagate_state<const N: usize>(&self, x: &mut [T; N]) {
        let mut new = [T::ZERO; R];
        for (v, row) in new.iter_mut().zip(&self.phi) {
            *v = row.dot(x);
        }
        for (&i, v) in self.rows.iter().zip(new) {
            if let Some(xi) = x.get_mut(usize::from(i)) {
                *xi = v;
            }
        }
    }

    /// `P <- Phi P Phi^T` over the packed upper triangle. Entries with neither index among the
    /// non-identity rows are untouched (they cannot change).
    pub fn propagate_covariance<const N: usize>(&self, p: &mut [T]) {
        // A = Phi_R P (R x N), from the old P, so that P can then be overwritten in place.
        let mut a = [[T::ZERO; N]; R];
        for (ar, row) in a.iter_mut().zip(&self.phi) {
            row.covariance_times(p, ar);
        }
        // New P_ij = (A Phi^T)_ij: for j an identity row, that is A_ij itself.
        for (r, &i) in self.rows.iter().enumerate() {
            let i = usize::from(i);
            let Some(ar) = a.get(r) else { continue };
            let mut next_listed = 0;
            for j in 0..N {
                while self
                    .rows
                    .get(next_listed)
                    .is_some_and(|&k| usize::from(k) < j)
                {
                    next_listed += 1;
                }
                let listed = self
                    .rows
                    .get(next_listed)
                    .is_some_and(|&k| usize::from(k) == j);
                let value = if listed {
                    if j < i {
                        continue; // written when row j was processed
                    }
                    match self.phi.get(next_listed) {
                        Some(row) => row.dot(ar),
                        None => continue,
                    }
                } else {
                    ar[j]
                };
                if let Some(pij) = p.get_mut(packed_index(N, i, j)) {
                    *pij = value;
                }
            }
        }
    }
}

/// `P_ij += v` for each listed upper-triangle entry (the discrete process noise).
pub fn add_entries<T: Real, const N: usize>(p: &mut [T], entries: &[(u16, u16)], values: &[T]) {
    for (&(i, j), &v) in entries.iter().zip(values) {
        if let Some(pij) = p.get_mut(packed_index(N, usize::from(i), usize::from(j))) {
            *pij += v;
        }
    }
}

/// A landmark slot (or any block of states): states `first..first + M`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlotStates<const M: usize> {
    /// Index of the slot's first state.
    pub first: usize,
}

impl<const M: usize> SlotStates<M> {
    fn contains(&self, i: usize) -> bool {
        i >= self.first && i - self.first < M
    }

    /// Sets the slot's states to zero and its covariance rows to zero except its diagonal,
    /// which becomes `variance` (a map-based initialisation, or forgetting the slot).
    pub fn reset<T: Real, const N: usize>(&self, p: &mut [T], x: &mut [T; N], variance: [T; M]) {
        for (s, &var) in variance.iter().enumerate() {
            let i = self.first + s;
            if let Some(xi) = x.get_mut(i) {
                *xi = T::ZERO;
            }
            for j in 0..N {
                if let Some(pij) = p.get_mut(packed_index(N, i, j)) {
                    *pij = if j == i { var } else { T::ZERO };
                }
            }
        }
    }

    /// Map-building initialisation: the slot's states become `J x` and its covariance
    /// `P_sc = (J P)_sc` for states `c` outside the slot, `P_st = J P J^T + N N^T` inside, where
    /// `J` (one sparse row per slot state, over states outside the slot) is the initialisation
    /// Jacobian with respect to the filter states and `noise = N N^T` the contribution of the
    /// initialisation's own noise (upper triangle used).
    pub fn initialise<T: Real, const N: usize>(
        &self,
        p: &mut [T],
        x: &mut [T; N],
        j: &[SparseRow<'_, T>; M],
        noise: &[[T; M]; M],
    ) {
        let mut jp = [[T::ZERO; N]; M];
        for (row, out) in j.iter().zip(jp.iter_mut()) {
            row.covariance_times(p, out);
        }
        let mut xs = [T::ZERO; M];
        for (v, row) in xs.iter_mut().zip(j) {
            *v = row.dot(x);
        }
        for (a, jpa) in jp.iter().enumerate() {
            let i = self.first + a;
            for (c, &v) in jpa.iter().enumerate() {
                if !self.contains(c) {
                    if let Some(pic) = p.get_mut(packed_index(N, i, c)) {
                        *pic = v;
                    }
                }
            }
            for b in a..M {
                let v = j[b].dot(jpa) + noise[a][b];
                if let Some(pab) = p.get_mut(packed_index(N, i, self.first + b)) {
                    *pab = v;
                }
            }
            if let Some(xi) = x.get_mut(i) {
                *xi = xs[a];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const N: usize = 5;

    fn unpack(p: &[f64]) -> [[f64; N]; N] {
        let mut m = [[0.0; N]; N];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = p[packed_index(N, i, j)];
            }
        }
        m
    }

    fn pack(m: &[[f64; N]; N]) -> Vec<f64> {
        let mut p = vec![0.0; packed_len(N)];
        for i in 0..N {
            for j in i..N {
                p[packed_index(N, i, j)] = m[i][j];
            }
        }
        p
    }

    /// A symmetric positive definite test matrix: B B^T + I.
    fn spd() -> [[f64; N]; N] {
        let b = [
            [1.0, 0.2, -0.3, 0.0, 0.5],
            [0.1, 2.0, 0.4, -0.2, 0.0],
            [0.0, -0.5, 1.5, 0.3, 0.2],
            [0.3, 0.0, 0.1, 1.2, -0.4],
            [-0.2, 0.6, 0.0, 0.1, 0.9],
        ];
        let mut m = [[0.0; N]; N];
        for i in 0..N {
            for j in 0..N {
                m[i][j] = (0..N).map(|k| b[i][k] * b[j][k]).sum::<f64>();
            }
            m[i][i] += 1.0;
        }
        m
    }

    fn matmul(a: &[[f64; N]; N], b: &[[f64; N]; N]) -> [[f64; N]; N] {
        let mut m = [[0.0; N]; N];
        for i in 0..N {
            for j in 0..N {
                m[i][j] = (0..N).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        m
    }

    fn transpose(a: &[[f64; N]; N]) -> [[f64; N]; N] {
        let mut m = [[0.0; N]; N];
        for i in 0..N {
            for j in 0..N {
                m[i][j] = a[j][i];
            }
        }
        m
    }

    fn close(a: &[[f64; N]; N], b: &[[f64; N]; N]) {
        for i in 0..N {
            for j in 0..N {
                assert!(
                    (a[i][j] - b[i][j]).abs() < 1e-12 * (1.0 + b[i][j].abs()),
                    "({i},{j}): {} vs {}",
                    a[i][j],
                    b[i][j]
                );
            }
        }
    }

    #[test]
    fn packed_index_walks_the_upper_triangle_in_order() {
        let mut k = 0;
        for i in 0..N {
            for j in i..N {
                assert_eq!(packed_index(N, i, j), k);
                assert_eq!(packed_index(N, j, i), k);
                k += 1;
            }
        }
        assert_eq!(k, packed_len(N));
    }

    #[test]
    fn predict_equals_dense_phi_p_phi_t_plus_q() {
        let p0 = spd();
        // Phi = I except rows 1 and 3.
        let mut phi = [[0.0; N]; N];
        for (i, row) in phi.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        phi[1] = [0.1, 1.0, 0.0, 0.3, 0.0];
        phi[3] = [0.0, 0.0, -0.2, 0.9, 0.4];
        let rows = [1u16, 3];
        let t = Transition {
            rows: &rows,
            phi: [
                SparseRow {
                    cols: &[0, 1, 3],
                    vals: &[0.1, 1.0, 0.3],
                },
                SparseRow {
                    cols: &[2, 3, 4],
                    vals: &[-0.2, 0.9, 0.4],
                },
            ],
        };
        let mut p = pack(&p0);
        t.propagate_covariance::<N>(&mut p);
        add_entries::<f64, N>(&mut p, &[(1, 1), (1, 3), (4, 4)], &[0.5, 0.1, 0.2]);
        let mut expected = matmul(&matmul(&phi, &p0), &transpose(&phi));
        expected[1][1] += 0.5;
        expected[1][3] += 0.1;
        expected[3][1] += 0.1;
        expected[4][4] += 0.2;
        close(&unpack(&p), &expected);

        let mut x = [1.0, 2.0, 3.0, 4.0, 5.0];
        t.propagate_state(&mut x);
        let want: Vec<f64> = (0..N)
            .map(|i| {
                (0..N)
                    .map(|k| phi[i][k] * [1.0, 2.0, 3.0, 4.0, 5.0][k])
                    .sum()
            })
            .collect();
        for i in 0..N {
            assert!((x[i] - want[i]).abs() < 1e-14);
        }
    }

    /// Dense joint update: K = P H^T S^-1, x += K y, P -= K S K^T.
    fn dense_update(
        p: &[[f64; N]; N],
        x: &[f64; N],
        h: &[[f64; N]; 2],
        r: [f64; 2],
        y: [f64; 2],
    ) -> ([[f64; N]; N], [f64; N], f64) {
        let mut ph = [[0.0; 2]; N];
        for i in 0..N {
            for k in 0..2 {
                ph[i][k] = (0..N).map(|j| p[i][j] * h[k][j]).sum();
            }
        }
        let mut s = [[0.0; 2]; 2];
        for k in 0..2 {
            for l in 0..2 {
                s[k][l] = (0..N).map(|j| h[k][j] * ph[j][l]).sum();
            }
            s[k][k] += r[k];
        }
        let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
        let si = [
            [s[1][1] / det, -s[0][1] / det],
            [-s[1][0] / det, s[0][0] / det],
        ];
        let mut kg = [[0.0; 2]; N];
        for i in 0..N {
            for k in 0..2 {
                kg[i][k] = ph[i][0] * si[0][k] + ph[i][1] * si[1][k];
            }
        }
        let mut xn = *x;
        let mut pn = *p;
        for i in 0..N {
            xn[i] += kg[i][0] * y[0] + kg[i][1] * y[1];
            for j in 0..N {
                pn[i][j] -= kg[i][0] * ph[j][0] + kg[i][1] * ph[j][1];
            }
        }
        let nis =
            y[0] * (si[0][0] * y[0] + si[0][1] * y[1]) + y[1] * (si[1][0] * y[0] + si[1][1] * y[1]);
        (pn, xn, nis)
    }

    #[test]
    fn gated_update_equals_the_dense_joint_update() {
        let p0 = spd();
        let x0 = [0.1, -0.2, 0.3, 0.0, 0.05];
        let h = [[1.0, 0.0, 0.5, 0.0, 0.0], [0.0, 0.2, 0.0, -1.0, 0.3]];
        let r = [0.4, 0.9];
        let y = [0.7, -0.3];
        let rows = [
            ScalarMeasurement {
                h: SparseRow {
                    cols: &[0, 2],
                    vals: &[1.0, 0.5],
                },
                r: r[0],
            },
            ScalarMeasurement {
                h: SparseRow {
                    cols: &[1, 3, 4],
                    vals: &[0.2, -1.0, 0.3],
                },
                r: r[1],
            },
        ];
        let mut p = pack(&p0);
        let mut x = x0;
        let out = gated_update(&mut p, &mut x, &rows, y, 100.0).expect("update");
        let (pe, xe, nis) = dense_update(&p0, &x0, &h, r, y);
        assert!(out.accepted);
        assert!((out.nis - nis).abs() < 1e-12);
        close(&unpack(&p), &pe);
        for i in 0..N {
            assert!((x[i] - xe[i]).abs() < 1e-12, "x{i}");
        }
        // Variances are the prior H P H^T + R.
        let v0: f64 = (0..N)
            .map(|i| (0..N).map(|j| h[0][i] * p0[i][j] * h[0][j]).sum::<f64>())
            .sum::<f64>()
            + r[0];
        assert!((out.variance[0] - v0).abs() < 1e-12);
    }

    #[test]
    fn a_rejected_or_bad_update_changes_nothing() {
        let p0 = pack(&spd());
        let x0 = [0.0; N];
        let row = [ScalarMeasurement {
            h: SparseRow {
                cols: &[0],
                vals: &[1.0],
            },
            r: 1.0,
        }];
        let mut p = p0.clone();
        let mut x = x0;
        let out = gated_update(&mut p, &mut x, &row, [100.0], 9.0).expect("gated");
        assert!(!out.accepted);
        assert!(out.nis > 9.0);
        assert_eq!(p, p0);
        assert_eq!(x, x0);
        assert_eq!(
            gated_update(&mut p, &mut x, &row, [f64::NAN], 9.0),
            Err(FilterError::NonFinite)
        );
        let bad = [ScalarMeasurement {
            h: SparseRow {
                cols: &[0],
                vals: &[1.0],
            },
            r: -1e9,
        }];
        assert_eq!(
            gated_update(&mut p, &mut x, &bad, [0.0], 9.0),
            Err(FilterError::NotPositive)
        );
        assert_eq!(p, p0);
        assert_eq!(x, x0);
    }

    #[test]
    fn slot_initialise_and_reset_match_the_dense_augmentation() {
        // Slot = states 3, 4; J over states 0..3.
        let p0 = spd();
        let x0 = [0.5, -1.0, 2.0, 9.0, 9.0];
        let slot = SlotStates::<2> { first: 3 };
        let jrows = [
            SparseRow {
                cols: &[0, 2],
                vals: &[1.0, -0.5],
            },
            SparseRow {
                cols: &[1],
                vals: &[2.0],
            },
        ];
        let noise = [[0.3, 0.1], [0.1, 0.2]];
        let mut p = pack(&p0);
        let mut x = x0;
        slot.initialise::<f64, N>(&mut p, &mut x, &jrows, &noise);
        let jd = [[1.0, 0.0, -0.5], [0.0, 2.0, 0.0]];
        let got = unpack(&p);
        for a in 0..2 {
            for c in 0..3 {
                let want: f64 = (0..3).map(|l| jd[a][l] * p0[l][c]).sum();
                assert!((got[3 + a][c] - want).abs() < 1e-12);
            }
            for b in 0..2 {
                let want: f64 = (0..3)
                    .map(|l| (0..3).map(|m| jd[a][l] * p0[l][m] * jd[b][m]).sum::<f64>())
                    .sum::<f64>()
                    + noise[a][b];
                assert!((got[3 + a][3 + b] - want).abs() < 1e-12);
            }
            let want: f64 = (0..3).map(|l| jd[a][l] * x0[l]).sum();
            assert!((x[3 + a] - want).abs() < 1e-14);
        }
        // The rest is untouched.
        for i in 0..3 {
            for j in 0..3 {
                assert_eq!(got[i][j], p0[i][j]);
            }
        }
        slot.reset::<f64, N>(&mut p, &mut x, [4.0, 5.0]);
        let got = unpack(&p);
        assert_eq!(
            (got[3][3], got[4][4], got[3][4], got[0][3]),
            (4.0, 5.0, 0.0, 0.0)
        );
        assert_eq!((x[3], x[4]), (0.0, 0.0));
    }

    #[test]
    fn joint_nis_rejects_indefinite_s() {
        assert_eq!(joint_nis(&[[1.0, 2.0], [2.0, 1.0]], &[1.0, 1.0]), None);
        let nis = joint_nis(&[[4.0, 0.0], [0.0, 1.0]], &[2.0, 1.0]).expect("spd");
        assert!((nis - 2.0).abs() < 1e-15);
    }
}
