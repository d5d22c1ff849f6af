//! Updates whose Jacobian rows all lie in a few states, held as one low-rank block.
//!
//! A GNSS epoch brings two scalars per satellite, and every one of them depends on the same
//! handful of states (horizontal position, velocity, receiver clock). Each scalar update
//! subtracts `a a^T / s` with `a = P h^T`; since `h` lives on those states `B`, `a` is a
//! combination of the columns `C = P[:, B]` of the covariance as it was before the epoch:
//! `a = C v`. So however many scalars the epoch has, together they subtract `C W C^T` with `W`
//! of size `|B| x |B|`, and everything an update needs (its innovation variance, its gain
//! along `B`) follows from `C[B, :]` and `W` in `|B|`-dimensional arithmetic:
//!
//! - `P h^T = C (h_B - W A h_B)` with `A = C[B, :]`, the covariance of `B` at the start;
//! - `h P h^T = (A h_B) . (h_B - W A h_B)`.
//!
//! Sixteen scalars over six states then cost six rank-one passes over P instead of sixteen.
//! The state step is held the same way: the state is `x + C u`, `u` of size `|B|`, so an
//! update does not touch the `N` states either.
//! The block is exact: it is the same sequence of gated scalar updates, only the covariance
//! step is written in the basis `C`. Any other update, a predict or a slot operation closes
//! the block first ([`Pending`] does it): into ordinary held terms when it has at most `|B|`
//! components, else by one pass that subtracts `C W C^T`. Readers see it
//! ([`Pending::entry`]). It holds at most `K` components, the held terms' own bound, and a
//! strong update applies it at once, as it does them.

use super::avx2::{dispatch, Kernel};
use super::{
    all_finite, correct_by_terms, gate_then_sequence, gated_update, same_columns,
    scaled_innovations, subtract_from_triangle, subtract_terms, unpack_column, Pending,
    ScalarMeasurement, SparseRow,
};
use crate::filter::{FilterError, Outcome};
use crate::math::Real;

/// The open block of grouped updates (see the module documentation). A closed block's
/// contents are scratch space (the next block's columns are unpacked into them before its
/// first update is judged), so closed blocks compare equal whatever they hold.
#[derive(Clone, Debug)]
pub(super) struct Group<T, const N: usize, const G: usize> {
    /// `true` while the block holds updates.
    open: bool,
    /// The states the block was opened on, ascending.
    basis: [u16; G],
    /// `c[a]`: column `basis[a]` of the covariance when the block was opened.
    c: [[T; N]; G],
    /// The block subtracts `C W C^T` (`W` symmetric).
    w: [[T; G]; G],
    /// The first `G` accepted components' `v_k` (`P h_k^T = C v_k`) and `1 / s_k`: with at
    /// most `G` of them the block closes into those rank-one terms.
    v: [[T; G]; G],
    /// See `v`.
    inv_s: [T; G],
    /// Components accepted into the block.
    count: usize,
    /// The block's state step in basis coordinates: while the block is open the state is
    /// `x + C u`, `x` as stored ([`Group::settle`] adds `C u` to it). Every gain of the block
    /// is `C v_k`, so its updates add to `u` (`|B|` values) instead of to `x` (`N` values).
    u: [T; G],
}

impl<T: PartialEq, const N: usize, const G: usize> PartialEq for Group<T, N, G> {
    fn eq(&self, other: &Self) -> bool {
        self.open == other.open
            && (!self.open
                || (self.basis == other.basis
                    && self.c == other.c
                    && self.w == other.w
                    && self.v == other.v
                    && self.inv_s == other.inv_s
                    && self.count == other.count
                    && self.u == other.u))
    }
}

impl<T: Real, const N: usize, const G: usize> Group<T, N, G> {
    /// A closed block.
    pub(super) const fn new() -> Self {
        Self {
            open: false,
            basis: [0; G],
            c: [[T::ZERO; N]; G],
            w: [[T::ZERO; G]; G],
            v: [[T::ZERO; G]; G],
            inv_s: [T::ZERO; G],
            count: 0,
            u: [T::ZERO; G],
        }
    }

    /// `true` while the block holds updates.
    pub(super) const fn is_open(&self) -> bool {
        self.open
    }

    fn is_open_on(&self, basis: &[u16; G]) -> bool {
        self.open && same_columns(&self.basis, basis)
    }

    /// `(C W C^T)_ij`: what the block subtracts from entry `(i, j)`.
    pub(super) fn correction(&self, i: usize, j: usize) -> T {
        if !self.open {
            return T::ZERO;
        }
        let ci = self
            .c
            .each_ref()
            .map(|ca| ca.get(i).copied().unwrap_or(T::ZERO));
        let cj = self
            .c
            .each_ref()
            .map(|ca| ca.get(j).copied().unwrap_or(T::ZERO));
        dot(&ci, &mat_vec(&self.w, &cj))
    }

    /// `a <- a - C W C^T h^T`: turns `a = P h^T` without the block into `P h^T` with it.
    pub(super) fn correct(&self, h: &SparseRow<'_, T>, a: &mut [T; N]) {
        if !self.open {
            return;
        }
        let cth = self.c.each_ref().map(|ca| h.dot(ca));
        subtract_columns(a, 0, &self.c, &mat_vec(&self.w, &cth));
    }

    /// `P <- P - C W C^T` in one pass over the packed upper triangle (row `i`'s weights are
    /// `W C[i, :]^T`); the block stays as it is.
    pub(super) fn apply(&self, p: &mut [T]) {
        if !self.open {
            return;
        }
        subtract_from_triangle(p, &self.c, |i| {
            let ci = self
                .c
                .each_ref()
                .map(|ca| ca.get(i).copied().unwrap_or(T::ZERO));
            mat_vec(&self.w, &ci)
        });
    }

    /// How many rank-one terms the block is, when it is at most `G` of them (then
    /// [`Group::term`] gives them); `None` when it took more components than that.
    pub(super) fn as_terms(&self) -> Option<usize> {
        (self.count <= G).then_some(self.count)
    }

    /// Rank-one term `k` (`k < count <= G`): `(C v_k, 1 / s_k)`.
    pub(super) fn term(&self, k: usize) -> ([T; N], T) {
        match (self.v.get(k), self.inv_s.get(k)) {
            (Some(vk), Some(&sk)) => (combine(&self.c, vk), sk),
            _ => ([T::ZERO; N], T::ZERO),
        }
    }

    /// Marks the block closed (its contents stay readable until the next block's columns are
    /// loaded, [`Pending::load_columns`]). Its state step must have been settled first
    /// ([`Group::settle`]), or dropped with the state ([`Group::clear_step`]).
    pub(super) fn forget(&mut self) {
        self.open = false;
    }

    /// `true` when the block holds a state step not yet in `x`.
    pub(super) fn holds_step(&self) -> bool {
        self.open && self.u.iter().any(|&v| v != T::ZERO)
    }

    /// `x <- x + C u`: the block's state step into the stored state.
    pub(super) fn settle(&mut self, x: &mut [T; N]) {
        self.add_step(x);
        self.u = [T::ZERO; G];
    }

    /// `x <- x + C u`, the step kept.
    pub(super) fn add_step(&self, x: &mut [T; N]) {
        if self.holds_step() {
            subtract_columns(x, 0, &self.c, &self.u.map(|v| -v));
        }
    }

    /// Forgets the block's state step (the state was reset: there is nothing to add it to).
    pub(super) fn clear_step(&mut self) {
        self.u = [T::ZERO; G];
    }

    /// `(C u)_i`: what the block's state step adds to state `i` (whether a step is held is
    /// the caller's to check: [`Group::holds_step`]).
    pub(super) fn step_at(&self, i: usize) -> T {
        if !self.open {
            return T::ZERO;
        }
        let ci = self
            .c
            .each_ref()
            .map(|ca| ca.get(i).copied().unwrap_or(T::ZERO));
        dot(&ci, &self.u)
    }

    /// `h . (C u)`, computed column by column (`h . c_a`): what the block's state step adds to
    /// `h . x`.
    pub(super) fn step_along(&self, h: &SparseRow<'_, T>) -> T {
        if !self.holds_step() {
            return T::ZERO;
        }
        let cth = self.c.each_ref().map(|ca| h.dot(ca));
        dot(&cth, &self.u)
    }

    /// Opens the block on `basis`, `c` holding the covariance's columns there
    /// ([`Pending::load_columns`]).
    fn begin(&mut self, basis: &[u16; G]) {
        self.open = true;
        self.basis = *basis;
        self.w = [[T::ZERO; G]; G];
        self.v = [[T::ZERO; G]; G];
        self.inv_s = [T::ZERO; G];
        self.count = 0;
        self.u = [T::ZERO; G];
    }

    /// Components the block holds.
    pub(super) const fn count(&self) -> usize {
        self.count
    }

    /// Holds one more accepted component: `W += v v^T / s`.
    fn add(&mut self, v: &[T; G], inv_s: T) {
        for (wa, &va) in self.w.iter_mut().zip(v) {
            let g = va * inv_s;
            for (wab, &vb) in wa.iter_mut().zip(v) {
                *wab += g * vb;
            }
        }
        if let (Some(slot), Some(s)) = (self.v.get_mut(self.count), self.inv_s.get_mut(self.count))
        {
            *slot = *v;
            *s = inv_s;
        }
        self.count += 1;
    }
}

#[inline(always)]
fn dot<T: Real, const G: usize>(a: &[T; G], b: &[T; G]) -> T {
    let mut s = T::ZERO;
    for (&x, &y) in a.iter().zip(b) {
        s += x * y;
    }
    s
}

#[inline(always)]
fn mat_vec<T: Real, const G: usize>(m: &[[T; G]; G], v: &[T; G]) -> [T; G] {
    // A loop: `each_ref().map` called out of line to an array builder on the host, which in
    // the block's pass over P (a product per row) ran without the kernel's AVX2 (host cycle
    // -2.5 % instructions). Cortex-M7: +295 instructions per filter cycle against the
    // combinator before the kernels became `Kernel`s; with them, the combinator costs 3,400.
    let mut out = [T::ZERO; G];
    for (o, row) in out.iter_mut().zip(m) {
        *o = dot(row, v);
    }
    out
}

/// `dst[j - from] -= sum_a w_a c_a[j]`: the flush kernel over the block's columns, compiled
/// once for every use (a row of P, a gain correction, a gain vector; and once more with AVX2
/// on x86-64 hosts with `std`, see `avx2`).
#[inline(never)]
fn subtract_columns<T: Real, const N: usize, const G: usize>(
    dst: &mut [T],
    from: usize,
    c: &[[T; N]; G],
    w: &[T; G],
) {
    dispatch(Columns { dst, from, c, w });
}

/// [`subtract_columns`] as a [`Kernel`].
pub(super) struct Columns<'a, T, const N: usize, const G: usize> {
    pub(super) dst: &'a mut [T],
    pub(super) from: usize,
    pub(super) c: &'a [[T; N]; G],
    pub(super) w: &'a [T; G],
}

impl<T: Real, const N: usize, const G: usize> Kernel for Columns<'_, T, N, G> {
    type Output = ();
    #[inline(always)]
    fn run(self) {
        subtract_terms(self.dst, self.from, self.c, self.w);
    }
}

/// `C v` (the columns `c[a]` weighted by `v[a]`).
fn combine<T: Real, const N: usize, const G: usize>(c: &[[T; N]; G], v: &[T; G]) -> [T; N] {
    let mut out = [T::ZERO; N];
    subtract_columns(&mut out, 0, c, &v.map(|x| -x));
    out
}

/// Each row's Jacobian in basis coordinates, `None` when a row has a column outside the basis.
fn in_basis<T: Real, const D: usize, const G: usize>(
    rows: &[ScalarMeasurement<'_, T>; D],
    basis: &[u16; G],
) -> Option<[[T; G]; D]> {
    let mut out = [[T::ZERO; G]; D];
    for (hb, m) in out.iter_mut().zip(rows) {
        for (&c, &v) in m.h.cols.iter().zip(m.h.vals) {
            let at = basis.iter().position(|&b| b == c)?;
            *hb.get_mut(at)? = v;
        }
    }
    Some(out)
}

impl<T: Real, const N: usize, const K: usize, const G: usize> Pending<T, N, K, G> {
    /// Unpacks columns `basis` of the covariance (with the held terms) into the closed
    /// block's `c`, its scratch space, where a block that begins on them keeps them: nothing
    /// is moved (on a Cortex-M7 moving them cost some 4,000 instructions per block).
    fn load_columns(&mut self, p: &[T], basis: &[u16; G]) {
        for (column, &b) in self.group.c.iter_mut().zip(basis) {
            unpack_column(p, usize::from(b), column);
        }
        // Two columns at a time, as a landmark's two rows are corrected (one compiled form).
        fn unit<'a, T: Real>(b: &'a u16, one: &'a [T; 1]) -> ScalarMeasurement<'a, T> {
            ScalarMeasurement {
                h: SparseRow {
                    cols: core::slice::from_ref(b),
                    vals: one,
                },
                r: T::ZERO,
            }
        }
        let one = [T::ONE];
        let (at, inv_s, len) = (&self.at, &self.inv_s, self.len);
        for (columns, b) in self.group.c.chunks_mut(2).zip(basis.chunks(2)) {
            match (<&mut [[T; N]; 2]>::try_from(&mut *columns), b) {
                (Ok(pair), [b0, b1]) => {
                    let rows = [unit(b0, &one), unit(b1, &one)];
                    correct_by_terms(at, inv_s, len, &rows, pair);
                }
                (_, [b0]) => {
                    if let Ok(single) = <&mut [[T; N]; 1]>::try_from(columns) {
                        correct_by_terms(at, inv_s, len, &[unit(b0, &one)], single);
                    }
                }
                _ => {}
            }
        }
    }
}

/// [`gated_update`] for a measurement whose Jacobian rows lie in the states `basis`: the
/// same gate, outcome and sequential scalar updates, with the covariance step held in the
/// pending buffer's block over `basis` (see the module documentation). Updates over the same
/// basis that follow one another share the block, up to `K` components; any other update, a
/// predict or a slot operation closes it. A row with a column outside `basis`, or a block open
/// over other states, takes the ordinary path.
///
/// The state step is held in the block too: every gain is `C v_k`, so the block adds
/// `sum_k c_k v_k` to its `u` (`|B|` values) and the state is `x + C u` until something
/// settles it ([`Pending::settle`]: a flush, a predict, any other update, a slot operation, or
/// the caller before reading everything). `innovation` is taken at the state, as for
/// [`gated_update`] ([`Pending::dot_state`]).
///
/// Errors and rejections change nothing, as for [`gated_update`].
pub fn gated_update_grouped<
    T: Real,
    const N: usize,
    const D: usize,
    const K: usize,
    const G: usize,
>(
    p: &mut [T],
    pending: &mut Pending<T, N, K, G>,
    x: &mut [T; N],
    rows: &[ScalarMeasurement<'_, T>; D],
    innovation: [T; D],
    gate: T,
    basis: &[u16; G],
) -> Result<Outcome<T, D>, FilterError> {
    super::check_inputs(rows, &innovation)?;
    let Some(hb) = in_basis(rows, basis) else {
        return gated_update(p, pending, x, rows, innovation, gate);
    };
    if pending.group.is_open() && !pending.group.is_open_on(basis) {
        // A block over other states is open (one filter uses one basis; this keeps a second
        // one correct): the ordinary path, which closes it when accepted.
        return gated_update(p, pending, x, rows, innovation, gate);
    }
    // The block's columns and W, or the covariance's columns now for a block to begin
    // (into the closed block's scratch space: a rejection leaves the block closed).
    let fresh = !pending.group.is_open_on(basis);
    if fresh {
        pending.load_columns(p, basis);
    }
    let c = &pending.group.c;
    let w = if fresh {
        [[T::ZERO; G]; G]
    } else {
        pending.group.w
    };
    // A = P[B, B] at the start of the block; ah_k = A h_k, v_k = h_k - W ah_k (so that
    // P h_k^T = C v_k).
    let a = c
        .each_ref()
        .map(|ca| basis.map(|b| ca.get(usize::from(b)).copied().unwrap_or(T::ZERO)));
    let ah = hb.each_ref().map(|h| mat_vec(&a, h));
    let u = if fresh { [T::ZERO; G] } else { pending.group.u };
    let mut v = [[T::ZERO; G]; D];
    for ((vk, hk), ahk) in v.iter_mut().zip(&hb).zip(&ah) {
        let wah = mat_vec(&w, ahk);
        for ((x, &h), &d) in vk.iter_mut().zip(hk).zip(&wah) {
            *x = h - d;
        }
    }
    // h_k P h_l^T = (A h_k) . v_l.
    let products = ah.each_ref().map(|ahk| v.each_ref().map(|vl| dot(ahk, vl)));
    let accepted = match gate_then_sequence(rows, &innovation, gate, &mut v, products)? {
        Ok(accepted) => accepted,
        Err(rejected) => return Ok(rejected),
    };
    let inv_s = accepted.inv_s;
    if !v.iter().all(|vk| all_finite(vk)) {
        return Err(FilterError::Diverged);
    }
    // The state step: the gains are C v_k, so it is C (sum_k c_k v_k), held as u.
    let scaled = scaled_innovations(&accepted.products, &innovation, &inv_s);
    let mut new_u = u;
    for (vk, &ck) in v.iter().zip(&scaled) {
        for (ua, &va) in new_u.iter_mut().zip(vk) {
            *ua += va * ck;
        }
    }
    if !all_finite(&new_u) {
        return Err(FilterError::Diverged);
    }
    if fresh {
        pending.group.begin(basis);
    }
    for (vk, &sk) in v.iter().zip(&inv_s) {
        pending.group.add(vk, sk);
    }
    pending.group.u = new_u;
    // A strong update is applied at once, as in `gated_update`; so is a block of `K`
    // components, the most the held terms would take before a flush (each component
    // subtracts from the covariance the block began with, and its rounding grows with their
    // number as it does for the held terms).
    if accepted.any_strong(rows) || pending.group.count() >= K {
        pending.flush(p, x);
    }
    Ok(accepted.outcome(innovation))
}

#[cfg(test)]
mod tests {
    use super::super::tests::{close, pack, spd, unpack, N};
    use super::super::Transition;
    use super::*;

    /// The grouped states.
    const BASIS: [u16; 3] = [0, 1, 3];

    fn row<'a>(cols: &'a [u16], vals: &'a [f64], r: f64) -> ScalarMeasurement<'a, f64> {
        ScalarMeasurement {
            h: SparseRow { cols, vals },
            r,
        }
    }

    /// The innovations of measurements `z` (minus the nominal prediction) at the state, as a
    /// generated filter forms them: `z - H x`.
    fn innovations<const D: usize, const K: usize>(
        rows: &[ScalarMeasurement<'_, f64>; D],
        pending: &Pending<f64, N, K, 3>,
        x: &[f64; N],
        z: [f64; D],
    ) -> [f64; D] {
        core::array::from_fn(|k| z[k] - pending.dot_state(&rows[k].h, x))
    }

    /// What a run of [`sequence`] ends with: the covariance (flushed), the state, each
    /// update's (accepted, NIS), and entry (0, 3) and states 2, 4 and 1 read through the
    /// buffer after each step.
    type Run = (Vec<f64>, [f64; N], Vec<(bool, f64)>, Vec<f64>);

    /// The same sequence of updates over the basis (one- and two-component, one rejected),
    /// updates on other states, and a predict; `grouped` sends those over the basis through
    /// [`gated_update_grouped`], otherwise everything goes through [`gated_update`]. `every`
    /// is how many steps pass between the updates on other states (which close the block).
    fn sequence<const K: usize>(grouped: bool, every: usize) -> Run {
        let one = [row(&[0, 3], &[1.0, -0.4], 6.0)];
        let two = [
            row(&[1], &[0.8], 3.0),
            row(&[0, 1, 3], &[0.3, 1.0, 0.5], 4.0),
        ];
        let other = [row(&[2, 4], &[1.0, 0.6], 5.0)];
        let t = Transition {
            rows: &[0u16, 2],
            phi: [
                SparseRow {
                    cols: &[0, 1],
                    vals: &[1.0, 0.1],
                },
                SparseRow {
                    cols: &[2, 3],
                    vals: &[0.9, 0.2],
                },
            ],
        };
        let mut p = pack(&spd());
        let mut x = [0.0; N];
        let mut pending = Pending::<f64, N, K, 3>::new();
        let (mut outcomes, mut entries) = (Vec::new(), Vec::new());
        for step in 0..30 {
            let y = 0.07 * step as f64 - 0.5;
            let (p, pending, x) = (&mut p, &mut pending, &mut x);
            let out = if step % every == every - 1 {
                let y = innovations(&other, pending, x, [y]);
                let o = gated_update(p, pending, x, &other, y, 1e9).expect("other");
                (o.accepted, o.nis)
            } else if step == 13 {
                t.propagate(p, pending, x);
                assert!(pending.is_empty(), "predict applies everything held");
                (true, 0.0)
            } else if step % 5 == 3 {
                // Far outside its gate: rejected, nothing changes.
                let y = innovations(&one, pending, x, [1e4]);
                let o = if grouped {
                    gated_update_grouped(p, pending, x, &one, y, 9.0, &BASIS)
                } else {
                    gated_update(p, pending, x, &one, y, 9.0)
                }
                .expect("rejected");
                (o.accepted, o.nis)
            } else if step % 4 == 2 {
                let y = innovations(&two, pending, x, [y, 0.5 * y]);
                let o = if grouped {
                    gated_update_grouped(p, pending, x, &two, y, 1e9, &BASIS)
                } else {
                    gated_update(p, pending, x, &two, y, 1e9)
                }
                .expect("two");
                (o.accepted, o.nis)
            } else {
                let y = innovations(&one, pending, x, [y]);
                let o = if grouped {
                    gated_update_grouped(p, pending, x, &one, y, 1e9, &BASIS)
                } else {
                    gated_update(p, pending, x, &one, y, 1e9)
                }
                .expect("one");
                (o.accepted, o.nis)
            };
            outcomes.push(out);
            // Read through the buffer: a covariance entry, and states outside (2, 4) and
            // inside (1) the basis with the held state step.
            entries.push(pending.entry(p, 0, 3));
            entries.push(pending.state(x, 2));
            let settled = pending.settled(x);
            entries.extend([settled[4], settled[1]]);
        }
        let mut copy = p.clone();
        pending.apply(&mut copy);
        pending.flush(&mut p, &mut x);
        close(&unpack(&copy), &unpack(&p));
        (p, x, outcomes, entries)
    }

    fn same(a: &Run, b: &Run) {
        close(&unpack(&a.0), &unpack(&b.0));
        for i in 0..N {
            assert!(
                (a.1[i] - b.1[i]).abs() < 1e-12,
                "x{i}: {} vs {}",
                a.1[i],
                b.1[i]
            );
        }
        for (k, (&(acc_a, nis_a), &(acc_b, nis_b))) in a.2.iter().zip(&b.2).enumerate() {
            assert_eq!(acc_a, acc_b, "step {k}");
            assert!(
                (nis_a - nis_b).abs() < 1e-10 * (1.0 + nis_b),
                "step {k}: NIS"
            );
        }
        for (k, (&ea, &eb)) in a.3.iter().zip(&b.3).enumerate() {
            assert!(
                (ea - eb).abs() < 1e-12 * (1.0 + eb.abs()),
                "read {k}: P(0, 3) or a state"
            );
        }
    }

    #[test]
    fn grouped_updates_equal_the_ordinary_ones() {
        let reference = sequence::<16>(false, 6);
        assert!(reference.2.iter().any(|&(accepted, _)| !accepted));
        // Blocks of up to 5 steps (more components than the basis: closed by applying it)
        // and of 1-2 steps (at most 3 components: closed into held terms); buffers of one
        // term (every closing flushes) to 16.
        for every in [6, 3] {
            let reference = sequence::<16>(false, every);
            for run in [
                sequence::<1>(true, every),
                sequence::<4>(true, every),
                sequence::<16>(true, every),
            ] {
                same(&run, &reference);
            }
        }
        same(&sequence::<4>(false, 6), &reference);
    }

    /// A strong update over the basis (noise far below its innovation variance: `r / s` under
    /// `f64`'s `STRONG_UPDATE`) applies the open block at once, as the ordinary path applies
    /// its held terms: nothing is held afterwards (the block's state step is in `x`), and both
    /// paths give the same covariance and state.
    #[test]
    fn a_strong_grouped_update_applies_the_block_at_once() {
        let weak = [row(&[0, 3], &[1.0, -0.4], 6.0)];
        let strong = [row(&[0, 1, 3], &[0.3, 1.0, 0.5], 1e-6)];
        let run = |grouped: bool| {
            let mut p = pack(&spd());
            let mut x = [0.0; N];
            let mut pending = Pending::<f64, N, 16, 3>::new();
            for (rows, z) in [(&weak, 0.2), (&strong, -0.1)] {
                let y = innovations(rows, &pending, &x, [z]);
                let out = if grouped {
                    gated_update_grouped(&mut p, &mut pending, &mut x, rows, y, 1e9, &BASIS)
                } else {
                    gated_update(&mut p, &mut pending, &mut x, rows, y, 1e9)
                }
                .expect("accepted");
                assert!(out.accepted);
                if z > 0.0 {
                    // The weak update is held: in the block, or as a term.
                    assert_eq!(pending.holds_group(), grouped);
                    assert!(!pending.is_empty() || grouped);
                }
            }
            (p, x, pending)
        };
        let (p_grouped, x_grouped, held) = run(true);
        assert!(held.is_empty() && !held.holds_group() && !held.holds_state_step());
        let (p_ordinary, x_ordinary, held) = run(false);
        assert!(held.is_empty());
        close(&unpack(&p_grouped), &unpack(&p_ordinary));
        for i in 0..N {
            assert!(
                (x_grouped[i] - x_ordinary[i]).abs() < 1e-12,
                "x{i}: {} vs {}",
                x_grouped[i],
                x_ordinary[i]
            );
        }
    }

    #[test]
    fn a_rejected_or_bad_grouped_update_changes_nothing() {
        let one = [row(&[0, 3], &[1.0, -0.4], 6.0)];
        let mut p = pack(&spd());
        let mut x = [0.0; N];
        let mut pending = Pending::<f64, N, 4, 3>::new();
        for (fresh, y) in [(true, 0.3), (false, 0.2)] {
            let before = (p.clone(), x, pending.clone());
            assert_eq!(pending.holds_group(), !fresh);
            let out = gated_update_grouped(&mut p, &mut pending, &mut x, &one, [1e4], 9.0, &BASIS)
                .expect("gated");
            assert!(!out.accepted);
            let bad = [row(&[0, 3], &[f64::NAN, 1.0], 6.0)];
            assert_eq!(
                gated_update_grouped(&mut p, &mut pending, &mut x, &bad, [y], 9.0, &BASIS),
                Err(FilterError::NonFinite)
            );
            let indefinite = [row(&[0, 3], &[1.0, 1.0], -1e9)];
            assert_eq!(
                gated_update_grouped(&mut p, &mut pending, &mut x, &indefinite, [y], 9.0, &BASIS),
                Err(FilterError::NotPositive)
            );
            assert!(before == (p.clone(), x, pending.clone()), "nothing changed");
            let out = gated_update_grouped(&mut p, &mut pending, &mut x, &one, [y], 9.0, &BASIS)
                .expect("accepted");
            assert!(out.accepted && pending.holds_group());
        }
        // A rejected update on the ordinary path leaves the held state step held.
        let other = [row(&[2], &[1.0], 5.0)];
        assert!(pending.holds_state_step());
        let before = (p.clone(), x, pending.clone());
        let out = gated_update(&mut p, &mut pending, &mut x, &other, [1e4], 9.0).expect("gated");
        assert!(!out.accepted);
        assert!(before == (p.clone(), x, pending.clone()), "nothing changed");
        // A row outside the basis takes the ordinary path (which closes the block, its state
        // step settled into x).
        let out = gated_update_grouped(&mut p, &mut pending, &mut x, &other, [0.1], 9.0, &BASIS)
            .expect("other");
        assert!(out.accepted && !pending.holds_group());
        assert!(!pending.holds_state_step(), "the block's step is in x");
        assert_eq!(
            pending.len(),
            3,
            "two grouped components and the other update held"
        );
    }
}
