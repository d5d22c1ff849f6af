//! Loops over a packed symmetric covariance: the kernels of the compact filters navsynth
//! generates for small-flash targets.
//!
//! A compact filter keeps the model-specific arithmetic (the entries of Phi, Qd, H, the
//! initialisation Jacobian) as generated straight-line code and leaves the covariance algebra,
//! which is the same for every model, to these loops. That trades a little speed for a filter
//! whose size grows with the number of distinct measurement kinds instead of with
//! `n^2 x measurements`. (On targets with an FPU the generated predict writes `Phi P Phi^T`
//! out with Phi's nonzeros as literals and only flushes the held downdates through here;
//! [`Transition`] is the predict of the soft-float targets, where flash is scarcer.)
//!
//! Layout: the full upper triangle of an `N x N` symmetric matrix, row by row, columns
//! ascending (`N (N + 1) / 2` entries), as [`packed_index`] gives. Every function is panic-free:
//! out-of-range indices read as zero and are never written (the generated tables are in range by
//! construction, and the generated crates' tests check the results against a dense EKF).

use crate::filter::{FilterError, Outcome};
use crate::math::Real;
use avx2::{dispatch, Kernel};

mod avx2;
mod group;

pub use avx2::host_kernels_use_avx2;
pub use group::gated_update_grouped;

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
}

/// `out_r += P h_r^T` for each sparse row `h_r` (the callers pass zeros): sums of the columns of
/// P their nonzeros pick.
///
/// Rows that all use the same few columns (a measurement's components) take
/// [`shared_columns_at_once`]: those columns unpacked once, one pass per pair of rows.
/// Otherwise the columns the rows use are unpacked [`COLUMN_BATCH`] at a time, ascending, into one
/// contiguous block (column `c` of the symmetric P is, above the diagonal, the entries
/// `(j, c)`, `j < c`, of the rows above, stride shrinking by one per row, and from the diagonal
/// down packed row `c` itself, copied as one run). Each row then adds its nonzeros' columns in
/// runs that are consecutive in the block, up to [`TERM_GROUP`] columns per pass over its
/// output: on a scalar FPU a column value is one load and one multiply-add, and the output is
/// loaded and stored once per pass instead of once per column. Two consecutive rows with the
/// same columns in a batch (a measurement's components, the rows of Phi over the same
/// states) share each load. Nothing is computed for a column a row does not use. This
/// dispatcher is inlined; the forms it picks are not (their loops dwarf a call).
#[inline(always)]
fn rows_times_covariance<T: Real, const N: usize, const R: usize>(
    rows: &[SparseRow<'_, T>; R],
    p: &[T],
    out: &mut [[T; N]; R],
    scratch: Option<&mut ColumnBlock<T, N>>,
) {
    if let Some(cols) = shared_columns(rows) {
        match scratch {
            Some(block) => shared_columns_at_once(cols, rows, p, out, block),
            None => shared_columns_at_once(cols, rows, p, out, &mut [[T::ZERO; N]; SHARED_COLUMNS]),
        }
    } else if cfg!(target_arch = "arm") {
        columns_in_runs(rows, p, out);
    } else {
        column_by_column(rows, p, out);
    }
}

/// The columns every row uses, when they are the same for all rows and at most
/// [`SHARED_COLUMNS`] of them (a landmark's two image coordinates over its 8 states, say).
fn shared_columns<'a, T, const R: usize>(rows: &[SparseRow<'a, T>; R]) -> Option<&'a [u16]> {
    let (first, rest) = rows.split_first()?;
    let cols = first.cols;
    (!cols.is_empty()
        && cols.len() <= SHARED_COLUMNS
        && rest.iter().all(|row| same_columns(row.cols, cols)))
    .then_some(cols)
}

/// The most columns [`shared_columns_at_once`] takes: a landmark's (two position states, three
/// attitude states and its own three). Passes over them take [`TERM_GROUP`] at a time, with
/// weights from [`negated_weights`], which holds [`COLUMN_BATCH`] of them.
const SHARED_COLUMNS: usize = 8;
const _: () = assert!(
    SHARED_COLUMNS <= COLUMN_BATCH,
    "the add kernels' weights hold COLUMN_BATCH columns"
);

/// Room for [`SHARED_COLUMNS`] unpacked columns of P.
type ColumnBlock<T, const N: usize> = [[T; N]; SHARED_COLUMNS];

/// `a == b` for column lists, element by element: the slice comparison calls `memcmp`,
/// which compares byte by byte (some 120 instructions for a landmark's 8 columns on a
/// Cortex-M7, three times per update).
#[inline]
fn same_columns(a: &[u16], b: &[u16]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x == y)
}

/// [`rows_times_covariance`] for rows that share their columns `cols` ([`shared_columns`]):
/// those columns unpacked once into `block` (scratch space: whatever it holds is overwritten),
/// and each pair of rows one pass over it (no batches, no runs to find). Takes at most
/// [`SHARED_COLUMNS`] columns ([`shared_columns`] sees to it): with more, nothing is added.
#[inline(never)]
fn shared_columns_at_once<T: Real, const N: usize, const R: usize>(
    cols: &[u16],
    rows: &[SparseRow<'_, T>; R],
    p: &[T],
    out: &mut [[T; N]; R],
    block: &mut ColumnBlock<T, N>,
) {
    let mut k = 0;
    while let Some(&c) = cols.get(k) {
        let c = usize::from(c);
        // Consecutive columns (a landmark's three) are one run: above the run, each row of P
        // holds them side by side.
        let run = cols
            .get(k..)
            .unwrap_or(&[])
            .iter()
            .zip(c..N)
            .take(RUN)
            .take_while(|&(&ci, j)| usize::from(ci) == j)
            .count();
        let columns = block.get_mut(k..).unwrap_or(&mut []);
        match run {
            // A single column, or one past the matrix (zero, as everywhere here).
            0 | 1 => {
                if let Some(column) = columns.first_mut() {
                    unpack_column(p, c, column);
                }
            }
            2 => {
                if let Some(run) = columns.first_chunk_mut::<2>() {
                    unpack_run(p, c, run);
                }
            }
            _ => {
                if let Some(run) = columns.first_chunk_mut::<RUN>() {
                    unpack_run(p, c, run);
                }
            }
        }
        k += run.max(1);
    }
    // Only the columns unpacked (a soft-float target pays for every multiply, zero or not),
    // through the kernels `columns_in_runs` uses (compiled once for both).
    let block = block.get(..cols.len()).unwrap_or(&[]);
    for (o, r) in out.chunks_mut(2).zip(rows.chunks(2)) {
        match (o, r) {
            ([o0, o1], [r0, r1]) => add_columns_pair(o0, o1, block, r0.vals, r1.vals),
            ([o0], [r0]) => add_columns(o0, block, r0.vals),
            _ => {}
        }
    }
}

/// [`rows_times_covariance`] one column at a time: each column some row uses is unpacked once,
/// then added, scaled, into every output that uses it, in a loop of fixed length that
/// vectorises (the faster form on SIMD hosts).
#[inline(never)]
fn column_by_column<T: Real, const N: usize, const R: usize>(
    rows: &[SparseRow<'_, T>; R],
    p: &[T],
    out: &mut [[T; N]; R],
) {
    dispatch(ColumnByColumn { rows, p, out });
}

/// [`column_by_column`] as a [`Kernel`].
struct ColumnByColumn<'a, 'r, T, const N: usize, const R: usize> {
    rows: &'a [SparseRow<'r, T>; R],
    p: &'a [T],
    out: &'a mut [[T; N]; R],
}

impl<T: Real, const N: usize, const R: usize> Kernel for ColumnByColumn<'_, '_, T, N, R> {
    type Output = ();
    #[inline(always)]
    fn run(self) {
        let Self { rows, p, out } = self;
        let mut cursor = [0usize; R];
        let mut column = [T::ZERO; N];
        // Next column any row still has (ascending), until all are used.
        while let Some(c) = rows
            .iter()
            .zip(&cursor)
            .filter_map(|(row, &at)| row.cols.get(at).copied())
            .min()
        {
            let c = usize::from(c);
            unpack_column(p, c, &mut column);
            for ((o, row), at) in out.iter_mut().zip(rows).zip(cursor.iter_mut()) {
                if row.cols.get(*at).map(|&k| usize::from(k)) != Some(c) {
                    continue;
                }
                let f = row.vals.get(*at).copied().unwrap_or(T::ZERO);
                *at += 1;
                for (x, &v) in o.iter_mut().zip(&column) {
                    *x += f * v;
                }
            }
        }
    }
}

/// [`rows_times_covariance`] in runs of columns (the faster form on a scalar FPU).
#[inline(never)]
fn columns_in_runs<T: Real, const N: usize, const R: usize>(
    rows: &[SparseRow<'_, T>; R],
    p: &[T],
    out: &mut [[T; N]; R],
) {
    // The columns any row uses.
    let mut used = [false; N];
    for row in rows {
        for &c in row.cols {
            if let Some(u) = used.get_mut(usize::from(c)) {
                *u = true;
            }
        }
    }
    // position[c]: where column c sits in the block while its batch is unpacked.
    let mut position = [u8::MAX; N];
    let mut block = [[T::ZERO; N]; COLUMN_BATCH];
    let mut cursor = [0usize; R];
    let mut next = 0;
    while next < N {
        // Unpack the next batch of used columns (ascending), up to `last`.
        let mut len = 0;
        let mut last = 0;
        while next < N && len < COLUMN_BATCH {
            if used.get(next) == Some(&true) {
                if let (Some(column), Some(at)) = (block.get_mut(len), position.get_mut(next)) {
                    unpack_column(p, next, column);
                    *at = len as u8;
                }
                len += 1;
                last = next;
            }
            next += 1;
        }
        if len == 0 {
            break;
        }
        // Each row's entries in this batch are the next ones up to `last` (columns
        // ascending), cut into runs of consecutive block columns; two rows with the same
        // columns here (the components of one measurement, say) go through together.
        let mut r = 0;
        while let Some(row) = rows.get(r) {
            let at = cursor.get(r).copied().unwrap_or(0);
            let end = batch_end(row.cols, at, last);
            let pair = rows.get(r + 1).and_then(|next| {
                let at_next = cursor.get(r + 1).copied().unwrap_or(0);
                let end_next = batch_end(next.cols, at_next, last);
                let same = match (next.cols.get(at_next..end_next), row.cols.get(at..end)) {
                    (Some(a), Some(b)) => same_columns(a, b),
                    (a, b) => a.is_none() && b.is_none(),
                };
                same.then(|| next.vals.get(at_next..).unwrap_or(&[]))
            });
            // A value missing from a malformed row reads as zero, like an index out of range.
            let cols = row.cols.get(at..end).unwrap_or(&[]);
            let vals = row.vals.get(at..).unwrap_or(&[]);
            let Some((o, below)) = out.get_mut(r..).and_then(|o| o.split_first_mut()) else {
                break;
            };
            let mut k = 0;
            while let Some(&c) = cols.get(k) {
                let first = position.get(usize::from(c)).map_or(0, |&b| usize::from(b));
                let mut run = 1;
                while cols.get(k + run).is_some_and(|&n| {
                    position.get(usize::from(n)).map(|&b| usize::from(b)) == Some(first + run)
                }) {
                    run += 1;
                }
                let columns = block.get(first..first + run).unwrap_or(&[]);
                let weights = vals.get(k..).unwrap_or(&[]);
                match (pair, below.first_mut()) {
                    (Some(vals_next), Some(o_next)) => {
                        let weights_next = vals_next.get(k..).unwrap_or(&[]);
                        add_columns_pair(o, o_next, columns, weights, weights_next);
                    }
                    _ => add_columns(o, columns, weights),
                }
                k += run;
            }
            let done = if pair.is_some() { 2 } else { 1 };
            for c in cursor.iter_mut().skip(r).take(done) {
                *c += cols.len();
            }
            r += done;
        }
        for b in position.iter_mut().take(last + 1) {
            *b = u8::MAX;
        }
    }
}

/// Columns of P unpacked per batch in [`rows_times_covariance`] (at most 255: positions are
/// `u8`).
const COLUMN_BATCH: usize = 8;

/// `column <- P[:, c]` (zero for a column past the matrix): a run of one column.
#[inline]
fn unpack_column<T: Real, const N: usize>(p: &[T], c: usize, column: &mut [T; N]) {
    if c < N {
        unpack_run(p, c, core::array::from_mut(column));
    } else {
        column.fill(T::ZERO);
    }
}

/// The longest run of consecutive columns [`shared_columns_at_once`] unpacks together.
const RUN: usize = 3;

/// `columns[k] <- P[:, c + k]` for a run of `M` consecutive columns (`c + M <= N`): each row
/// above the run holds the run's entries side by side, one bounds check for all `M`.
#[inline]
fn unpack_run<T: Real, const N: usize, const M: usize>(
    p: &[T],
    c: usize,
    columns: &mut [[T; N]; M],
) {
    // (j, c..c + M) for j < c: packed index c at j = 0, then one row further, one column
    // closer.
    let mut index = c;
    for j in 0..c.min(N) {
        let values = p
            .get(index..)
            .and_then(|row| row.first_chunk::<M>())
            .copied()
            .unwrap_or([T::ZERO; M]);
        for (column, v) in columns.iter_mut().zip(values) {
            if let Some(e) = column.get_mut(j) {
                *e = v;
            }
        }
        index += N - j - 1;
    }
    // The run's own rows: column by column, as `unpack_column` does from row `c` on.
    for (k, column) in columns.iter_mut().enumerate() {
        let ck = (c + k).min(N);
        let mut index = packed_index(N, c.min(ck), ck);
        for j in c..ck {
            if let Some(e) = column.get_mut(j) {
                *e = p.get(index).copied().unwrap_or(T::ZERO);
            }
            index += N - j - 1;
        }
        let below = column.get_mut(ck..).unwrap_or(&mut []);
        let start = packed_index(N, ck, ck);
        match p.get(start..start + below.len()) {
            Some(run) => below.copy_from_slice(run),
            None => below.fill(T::ZERO),
        }
    }
}

/// Index of the first of `cols[at..]` past column `last`.
fn batch_end(cols: &[u16], at: usize, last: usize) -> usize {
    let rest = cols.get(at..).unwrap_or(&[]);
    at + rest
        .iter()
        .position(|&c| usize::from(c) > last)
        .unwrap_or(rest.len())
}

/// `out += sum_k w_k columns_k` (at most [`COLUMN_BATCH`] columns; weights past the columns
/// are ignored, missing ones read as zero). Not inlined, nor is [`add_columns_pair`]: inlined
/// into their two callers they cost the Cortex-M7 filter 17 KiB of flash for no speed.
#[inline(never)]
fn add_columns<T: Real, const N: usize>(out: &mut [T; N], columns: &[[T; N]], w: &[T]) {
    let negated = negated_weights(w);
    dispatch(AddColumns {
        out: [out],
        columns,
        w: [&negated],
    });
}

/// The pass of [`add_columns`] (`R = 1`) and [`add_columns_pair`] (`R = 2`) as a [`Kernel`]:
/// `out[r] -= sum_k w[r][k] columns[k]` (they hand it their weights negated).
struct AddColumns<'a, T, const N: usize, const R: usize> {
    out: [&'a mut [T; N]; R],
    columns: &'a [[T; N]],
    w: [&'a [T; COLUMN_BATCH]; R],
}

impl<T: Real, const N: usize, const R: usize> Kernel for AddColumns<'_, T, N, R> {
    type Output = ();
    #[inline(always)]
    fn run(self) {
        const { assert!(R == 1 || R == 2, "one output or a pair of them") };
        let Self {
            mut out,
            columns,
            w,
        } = self;
        match (out.as_mut_slice(), w.as_slice()) {
            ([dst], [w]) => run_passes(
                columns,
                &mut OneRow {
                    dst: &mut dst[..],
                    from: 0,
                    w: &w[..],
                },
            ),
            ([upper, lower], [wu, wl]) => run_passes(
                columns,
                &mut TwoRows {
                    upper: &mut upper[..],
                    lower: &mut lower[..],
                    from: 0,
                    w: [&wu[..], &wl[..]],
                },
            ),
            _ => {}
        }
    }
}

/// [`add_columns`] into two outputs with their own weights, each column value loaded once.
#[inline(never)]
fn add_columns_pair<T: Real, const N: usize>(
    out: &mut [T; N],
    out_next: &mut [T; N],
    columns: &[[T; N]],
    w: &[T],
    w_next: &[T],
) {
    let (negated, negated_next) = (negated_weights(w), negated_weights(w_next));
    dispatch(AddColumns {
        out: [out, out_next],
        columns,
        w: [&negated, &negated_next],
    });
}

/// `-w`, for the subtracting kernels to add.
#[inline(always)]
fn negated_weights<T: Real>(w: &[T]) -> [T; COLUMN_BATCH] {
    let mut out = [T::ZERO; COLUMN_BATCH];
    for (o, &v) in out.iter_mut().zip(w) {
        *o = -v;
    }
    out
}

/// One scalar component of a measurement: its Jacobian row and noise variance.
#[derive(Clone, Copy, Debug)]
pub struct ScalarMeasurement<'a, T> {
    /// The Jacobian row `h` (nonzeros only).
    pub h: SparseRow<'a, T>,
    /// Noise variance `r`.
    pub r: T,
}

/// Accepted covariance downdates not yet applied to the packed P.
///
/// A scalar update changes every entry of a structurally full P by a rank-one term
/// `a a^T / s` (`a = P h^T`). Applying each term as it comes rewrites all `N (N + 1) / 2`
/// entries per scalar; keeping up to `K` terms here and applying them in one pass
/// ([`Pending::flush`]) loads and stores each entry once per eight held scalars, two rows of P
/// at a time (see `subtract_from_triangle`), down contiguous rows of P and of the terms.
/// Nothing is approximated: the covariance is always `P - sum_k a_k a_k^T / s_k`, later
/// updates compute their gain from it ([`gated_update`]), and every reader either flushes
/// first or asks for the corrected entry ([`Pending::entry`]).
///
/// `G > 0` adds a block for updates over `G` states ([`gated_update_grouped`]): however many
/// such scalars come in a row, they are held as one rank-`G` term, and so is their state step
/// (the state is then the stored `x` plus that step: [`Pending::state`], [`Pending::settle`]).
#[derive(Clone, Debug)]
pub struct Pending<T, const N: usize, const K: usize, const G: usize = 0> {
    /// `at[k]`: term `k`'s vector `a_k` (term-major: the flush and the gain correction run
    /// down contiguous components, one SIMD lane per entry).
    at: [[T; N]; K],
    /// `1 / s_k` of each term.
    inv_s: [T; K],
    /// Number of terms held (the first `len` of `K`).
    len: usize,
    /// The block of grouped updates.
    group: group::Group<T, N, G>,
    /// Where a landmark update unpacks the columns of P it uses (kept here rather than on
    /// the stack, because a fresh block would have to be cleared first: on a Cortex-M7 that
    /// was 500 instructions per landmark). Scratch: equality ignores it.
    scratch: ColumnBlock<T, N>,
}

impl<T: PartialEq, const N: usize, const K: usize, const G: usize> PartialEq
    for Pending<T, N, K, G>
{
    fn eq(&self, other: &Self) -> bool {
        self.at == other.at
            && self.inv_s == other.inv_s
            && self.len == other.len
            && self.group == other.group
    }
}

impl<T: Real, const N: usize, const K: usize, const G: usize> Default for Pending<T, N, K, G> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real, const N: usize, const K: usize, const G: usize> Pending<T, N, K, G> {
    /// No pending terms.
    pub const fn new() -> Self {
        const { assert!(K >= 1, "a Pending buffer holds at least one term") };
        Self {
            at: [[T::ZERO; N]; K],
            inv_s: [T::ZERO; K],
            len: 0,
            group: group::Group::new(),
            scratch: [[T::ZERO; N]; SHARED_COLUMNS],
        }
    }

    /// Number of rank-one terms held (an open block of grouped updates aside).
    pub const fn len(&self) -> usize {
        self.len
    }

    /// `true` when P is exact as stored.
    pub const fn is_empty(&self) -> bool {
        self.len == 0 && !self.group.is_open()
    }

    /// `true` while a block of grouped updates is open ([`gated_update_grouped`]).
    pub const fn holds_group(&self) -> bool {
        self.group.is_open()
    }

    /// What the held terms and the block subtract from stored entry `(i, j)`.
    pub fn correction(&self, i: usize, j: usize) -> T {
        let mut d = self.group.correction(i, j);
        for (ak, &s) in self.at.iter().zip(&self.inv_s).take(self.len) {
            if let (Some(&x), Some(&y)) = (ak.get(i), ak.get(j)) {
                d += x * y * s;
            }
        }
        d
    }

    /// Entry `(i, j)` of the covariance: the stored value minus the held terms.
    pub fn entry(&self, p: &[T], i: usize, j: usize) -> T {
        if i >= N || j >= N {
            return T::ZERO;
        }
        p.get(packed_index(N, i, j)).copied().unwrap_or(T::ZERO) - self.correction(i, j)
    }

    /// Applies the held terms to `p` and forgets them; an open block's state step goes into
    /// `x` ([`Pending::settle`]).
    pub fn flush(&mut self, p: &mut [T], x: &mut [T; N]) {
        self.close_group(p, x);
        self.apply_terms(p);
        self.len = 0;
    }

    /// Adds the open block's held state step to `x` (the stored state): afterwards `x` is the
    /// state. A block of grouped updates ([`gated_update_grouped`]) holds its state step in
    /// its own basis until then; everything that takes `x` here settles it when it needs to.
    pub fn settle(&mut self, x: &mut [T; N]) {
        self.group.settle(x);
    }

    /// `true` when `x` as stored lacks a held state step ([`Pending::settle`]).
    pub fn holds_state_step(&self) -> bool {
        self.group.holds_step()
    }

    /// State `i`: the stored `x[i]` plus the held state step there (zero past the state).
    pub fn state(&self, x: &[T; N], i: usize) -> T {
        let [v] = self.states(x, [i]);
        v
    }

    /// States `indices` at once ([`Pending::state`] of each, the held step looked at once).
    pub fn states<const M: usize>(&self, x: &[T; N], indices: [usize; M]) -> [T; M] {
        let stored = indices.map(|i| x.get(i).copied().unwrap_or(T::ZERO));
        if !self.group.holds_step() {
            return stored;
        }
        let mut out = stored;
        for (v, &i) in out.iter_mut().zip(&indices) {
            if i < N {
                *v += self.group.step_at(i);
            }
        }
        out
    }

    /// `h . x` of the state (the stored `x` plus the held state step): the `H x` of an
    /// innovation `z - h(nominal) - H x`.
    pub fn dot_state(&self, h: &SparseRow<'_, T>, x: &[T; N]) -> T {
        h.dot(x) + self.group.step_along(h)
    }

    /// The state: the stored `x` with the held state step added.
    pub fn settled(&self, x: &[T; N]) -> [T; N] {
        let mut out = *x;
        self.group.add_step(&mut out);
        out
    }

    /// Forgets the held state step, for a state that is reset (set to zero) as a whole.
    pub fn clear_state_step(&mut self) {
        self.group.clear_step();
    }

    /// Applies the held terms to `p` (a copy of the stored covariance, say) and keeps them.
    pub fn apply(&self, p: &mut [T]) {
        self.group.apply(p);
        self.apply_terms(p);
    }

    /// Closes the block of grouped updates: its state step into `x`, its covariance step into
    /// held terms when it has at most `G` components, else applied to `p` at once.
    fn close_group(&mut self, p: &mut [T], x: &mut [T; N]) {
        if !self.group.is_open() {
            return;
        }
        self.group.settle(x);
        match self.group.as_terms() {
            Some(count) => {
                // Closed before pushing: `push` closes the block first, and finds it closed.
                self.group.forget();
                for k in 0..count {
                    let (ak, sk) = self.group.term(k);
                    self.push::<1>(p, x, &[ak], &[sk]);
                }
            }
            None => {
                self.group.apply(p);
                self.group.forget();
            }
        }
    }

    #[inline(never)]
    fn apply_terms(&self, p: &mut [T]) {
        // A fixed number of terms, so the inner loops have fixed lengths; a power of two, so
        // that few variants are compiled (each is a few KiB of flash).
        match self.len {
            0 => {}
            1 => self.flush_first::<1>(p),
            2 if K >= 2 => self.flush_first::<2>(p),
            3 | 4 if K >= 4 => self.flush_first::<4>(p),
            5..=8 if K >= 8 => self.flush_first::<8>(p),
            _ => self.flush_first::<K>(p),
        }
    }

    /// `P <- P - sum_{k < D} a_k a_k^T / s_k` in one pass over the packed upper triangle;
    /// terms `len..D` are zero-weighted. Rows where every weight is zero are skipped: nothing
    /// in them can change.
    fn flush_first<const D: usize>(&self, p: &mut [T]) {
        let Some(terms) = self.at.first_chunk::<D>() else {
            return;
        };
        let mut inv_s = [T::ZERO; D];
        for (v, &s) in inv_s.iter_mut().zip(&self.inv_s).take(self.len) {
            *v = s;
        }
        // g_k = a_k[i] / s_k: row i of the update is sum_k g_k a_k[j], j >= i.
        subtract_from_triangle(p, terms, |i| {
            let mut g = [T::ZERO; D];
            for ((gk, ak), &sk) in g.iter_mut().zip(terms).zip(&inv_s) {
                *gk = ak.get(i).copied().unwrap_or(T::ZERO) * sk;
            }
            g
        });
    }

    /// `a_r <- a_r - sum_k a_k (h_r . a_k) / s_k` for each row: turns `a_r = P_stored h_r^T`
    /// into `P h_r^T` of the covariance with the held terms (and the block).
    #[inline(never)]
    fn correct<const D: usize>(&self, rows: &[ScalarMeasurement<'_, T>; D], a: &mut [[T; N]; D]) {
        for (ar, m) in a.iter_mut().zip(rows) {
            self.group.correct(&m.h, ar);
        }
        correct_by_terms(&self.at, &self.inv_s, self.len, rows, a);
    }

    /// Holds `D` more terms (closing the block first), flushing first when they do not fit.
    fn push<const D: usize>(
        &mut self,
        p: &mut [T],
        x: &mut [T; N],
        a: &[[T; N]; D],
        inv_s: &[T; D],
    ) {
        self.close_group(p, x);
        if self.len + D > K {
            self.flush(p, x);
        }
        if self.len + D > K {
            // More components than the buffer holds (K < D): apply them now, K at a time.
            for (ak, &sk) in a.iter().zip(inv_s) {
                self.push::<1>(p, x, &[*ak], &[sk]);
            }
            return;
        }
        for (k, (ak, &sk)) in a.iter().zip(inv_s).enumerate() {
            let slot = self.len + k;
            if let Some(term) = self.at.get_mut(slot) {
                *term = *ak;
            }
            if let Some(s) = self.inv_s.get_mut(slot) {
                *s = sk;
            }
        }
        self.len += D;
    }
}

/// `a_r <- a_r - sum_k a_k (h_r . a_k) / s_k` over the first `len` held terms `at` (their
/// `1 / s_k` in `inv_s`): the held terms' part of [`Pending::correct`].
fn correct_by_terms<T: Real, const N: usize, const K: usize, const D: usize>(
    at: &[[T; N]; K],
    inv_s: &[T; K],
    len: usize,
    rows: &[ScalarMeasurement<'_, T>; D],
    a: &mut [[T; N]; D],
) {
    // As in `apply_terms`: a fixed number of terms, so the loops unroll and vectorise.
    match len {
        0 => {}
        1 => correct_first::<T, N, 1, D>(at, inv_s, len, rows, a),
        2 if K >= 2 => correct_first::<T, N, 2, D>(at, inv_s, len, rows, a),
        3 | 4 if K >= 4 => correct_first::<T, N, 4, D>(at, inv_s, len, rows, a),
        5..=8 if K >= 8 => correct_first::<T, N, 8, D>(at, inv_s, len, rows, a),
        _ => correct_first::<T, N, K, D>(at, inv_s, len, rows, a),
    }
}

/// [`correct_by_terms`] over the first `L` terms; terms `len..L` get weight zero (their
/// stored values are finite: zero or an earlier term's, as [`gated_update`] checks).
fn correct_first<T: Real, const N: usize, const L: usize, const D: usize>(
    at: &[[T; N]],
    inv_s: &[T],
    len: usize,
    rows: &[ScalarMeasurement<'_, T>; D],
    a: &mut [[T; N]; D],
) {
    let Some(terms) = at.first_chunk::<L>() else {
        return;
    };
    // c_rk = (h_r . a_k) / s_k.
    let mut c = row_products(rows, terms);
    for cr in &mut c {
        for (k, (ck, &sk)) in cr.iter_mut().zip(inv_s).enumerate() {
            *ck = if k < len { *ck * sk } else { T::ZERO };
        }
    }
    dispatch(Correct { a, c: &c, terms });
}

/// The subtraction of [`correct_first`] as a [`Kernel`].
struct Correct<'a, T, const N: usize, const L: usize, const D: usize> {
    a: &'a mut [[T; N]; D],
    c: &'a [[T; L]; D],
    terms: &'a [[T; N]; L],
}

impl<T: Real, const N: usize, const L: usize, const D: usize> Kernel for Correct<'_, T, N, L, D> {
    type Output = ();
    #[inline(always)]
    fn run(self) {
        // Two rows at a time (a landmark's two components): each term value loaded once.
        for (ap, cp) in self.a.chunks_mut(2).zip(self.c.chunks(2)) {
            match (ap, cp) {
                ([a0, a1], [c0, c1]) => subtract_terms_pair(a0, a1, 0, self.terms, c0, c1),
                ([a0], [c0]) => subtract_terms(a0, 0, self.terms, c0),
                _ => {}
            }
        }
    }
}

/// `out[r][k] = h_r . vectors[k]`, nonzero by nonzero: each nonzero's column is checked once
/// for all the vectors, and two rows on the same columns (a landmark's) load each value once
/// for both. The sums run in the order [`SparseRow::dot`] takes (the same values).
fn row_products<T: Real, const N: usize, const L: usize, const D: usize>(
    rows: &[ScalarMeasurement<'_, T>; D],
    vectors: &[[T; N]; L],
) -> [[T; L]; D] {
    let mut out = [[T::ZERO; L]; D];
    for (o, r) in out.chunks_mut(2).zip(rows.chunks(2)) {
        match (o, r) {
            // (Equal lengths of values too, so that the pair stops where each row's own
            // `dot` would.)
            ([o0, o1], [r0, r1])
                if same_columns(r0.h.cols, r1.h.cols) && r0.h.vals.len() == r1.h.vals.len() =>
            {
                for ((&c, &h0), &h1) in r0.h.cols.iter().zip(r0.h.vals).zip(r1.h.vals) {
                    let c = usize::from(c);
                    if c < N {
                        for ((p0, p1), v) in o0.iter_mut().zip(o1.iter_mut()).zip(vectors) {
                            let x = v.get(c).copied().unwrap_or(T::ZERO);
                            *p0 += h0 * x;
                            *p1 += h1 * x;
                        }
                    }
                }
            }
            (o, r) => {
                for (or, m) in o.iter_mut().zip(r) {
                    for (&c, &h) in m.h.cols.iter().zip(m.h.vals) {
                        let c = usize::from(c);
                        if c < N {
                            for (p, v) in or.iter_mut().zip(vectors) {
                                *p += h * v.get(c).copied().unwrap_or(T::ZERO);
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

/// `dst[j - from] -= sum_k w_k terms_k[j]` for `j` in `from..N`, `dst` being that run (a row
/// of the packed triangle, or a whole vector).
// Always inlined, so that it is compiled with its caller's AVX2 ([`Kernel`]; on the
// Cortex-M7 the filter cycle counts the same as with `inline`).
#[inline(always)]
fn subtract_terms<T: Real, const N: usize, const D: usize>(
    dst: &mut [T],
    from: usize,
    terms: &[[T; N]; D],
    w: &[T; D],
) {
    run_passes(terms, &mut OneRow { dst, from, w });
}

/// [`subtract_terms`] on two runs at once, `upper` with weights `w_upper` and `lower` with
/// `w_lower`, both over `j` in `from..N`: each term's value is loaded once for both (on a
/// scalar FPU that is a load per two multiply-adds instead of one).
// As for [`subtract_terms`].
#[inline(always)]
fn subtract_terms_pair<T: Real, const N: usize, const D: usize>(
    upper: &mut [T],
    lower: &mut [T],
    from: usize,
    terms: &[[T; N]; D],
    w_upper: &[T; D],
    w_lower: &[T; D],
) {
    let mut pass = TwoRows {
        upper,
        lower,
        from,
        w: [w_upper, w_lower],
    };
    run_passes(terms, &mut pass);
}

/// `P(i, j) -= sum_k weights(i)_k terms_k[j]` over the packed upper triangle (`j >= i`), two
/// rows per pass (rows `i` and `i + 1` share their columns `j > i`, so each term value serves
/// both); a row whose weights are all zero is skipped, nothing in it can change.
fn subtract_from_triangle<T: Real, const N: usize, const D: usize>(
    p: &mut [T],
    terms: &[[T; N]; D],
    weights: impl Fn(usize) -> [T; D],
) {
    dispatch(Triangle { p, terms, weights });
}

/// [`subtract_from_triangle`] as a [`Kernel`].
struct Triangle<'a, T, const N: usize, const D: usize, W> {
    p: &'a mut [T],
    terms: &'a [[T; N]; D],
    weights: W,
}

impl<T: Real, const N: usize, const D: usize, W: Fn(usize) -> [T; D]> Kernel
    for Triangle<'_, T, N, D, W>
{
    type Output = ();
    #[inline(always)]
    fn run(self) {
        triangle_pass(self.p, self.terms, self.weights);
    }
}

/// The pass of [`subtract_from_triangle`].
#[inline(always)]
fn triangle_pass<T: Real, const N: usize, const D: usize>(
    p: &mut [T],
    terms: &[[T; N]; D],
    weights: impl Fn(usize) -> [T; D],
) {
    let live = |g: &[T; D]| g.iter().any(|&v| v != T::ZERO);
    let mut rest: &mut [T] = p;
    let mut next = (N > 0).then(|| weights(0));
    let mut i = 0;
    while let Some(g) = next.take() {
        let Some((row, tail)) = core::mem::take(&mut rest).split_at_mut_checked(N - i) else {
            return;
        };
        rest = tail;
        let below = (i + 1 < N).then(|| weights(i + 1));
        match below {
            Some(g1) if live(&g) && live(&g1) => {
                let Some((row1, tail)) = core::mem::take(&mut rest).split_at_mut_checked(N - i - 1)
                else {
                    return;
                };
                rest = tail;
                if let Some((diagonal, right)) = row.split_first_mut() {
                    subtract_terms(core::slice::from_mut(diagonal), i, terms, &g);
                    subtract_terms_pair(right, row1, i + 1, terms, &g, &g1);
                }
                i += 2;
                next = (i < N).then(|| weights(i));
            }
            _ => {
                if live(&g) {
                    subtract_terms(row, i, terms, &g);
                }
                i += 1;
                next = below;
            }
        }
    }
}

/// One pass of a term kernel over a group of `G` consecutive terms, the first being term
/// `first` of all of them.
trait TermPass<T, const N: usize> {
    fn pass<const G: usize>(&mut self, terms: &[[T; N]; G], first: usize);
}

/// Runs `pass` over `terms` in groups of [`TERM_GROUP`] (and one group of the terms left when
/// their number is not a multiple of it): the loop over entries inside a pass is the vector
/// loop on SIMD hosts (one lane per entry), and on a scalar FPU (Cortex-M) a group's values
/// for one entry sit within a load's immediate offset of one pointer.
#[inline(always)]
fn run_passes<T, const N: usize, P: TermPass<T, N>>(terms: &[[T; N]], pass: &mut P) {
    const {
        assert!(
            TERM_GROUP <= 8,
            "the match below takes remainders of up to 7 terms"
        )
    };
    let groups = terms.chunks_exact(TERM_GROUP);
    let rest = groups.remainder();
    for (g, ts) in groups.enumerate() {
        if let Ok(ts) = <&[[T; N]; TERM_GROUP]>::try_from(ts) {
            pass.pass(ts, g * TERM_GROUP);
        }
    }
    let first = terms.len() - rest.len();
    match rest.len() {
        1 => rest_pass::<T, N, 1, P>(rest, first, pass),
        2 => rest_pass::<T, N, 2, P>(rest, first, pass),
        3 => rest_pass::<T, N, 3, P>(rest, first, pass),
        4 => rest_pass::<T, N, 4, P>(rest, first, pass),
        5 => rest_pass::<T, N, 5, P>(rest, first, pass),
        6 => rest_pass::<T, N, 6, P>(rest, first, pass),
        7 => rest_pass::<T, N, 7, P>(rest, first, pass),
        _ => {}
    }
}

/// The pass over the `G` terms left after the full groups.
#[inline(always)]
fn rest_pass<T, const N: usize, const G: usize, P: TermPass<T, N>>(
    rest: &[[T; N]],
    first: usize,
    pass: &mut P,
) {
    if let Ok(ts) = <&[[T; N]; G]>::try_from(rest) {
        pass.pass(ts, first);
    }
}

/// Terms per pass of [`run_passes`]. On a scalar FPU (32-bit ARM) eight rather than four
/// halves the loads and stores of the entries a flush of 16 held terms makes (measured on the
/// Cortex-M7: filter cycle 265,440 -> 261,457 instructions), while a group's values for one
/// entry stay within a few immediate offsets of one pointer. On SIMD hosts the two-row pass
/// then needs more vector registers than x86-64 has (16 weights and the sums): four.
#[cfg(target_arch = "arm")]
const TERM_GROUP: usize = 8;
/// See the ARM value.
#[cfg(not(target_arch = "arm"))]
const TERM_GROUP: usize = 4;

/// The weights of terms `first..first + G` (zero when out of range, which the callers'
/// constant sizes rule out).
#[inline(always)]
fn group_weights<T: Real, const G: usize>(w: &[T], first: usize) -> [T; G] {
    w.get(first..)
        .and_then(|w| w.first_chunk::<G>())
        .copied()
        .unwrap_or([T::ZERO; G])
}

/// For each entry `j` in `from..N`, the terms' values there as one window of the terms laid
/// end to end: term `k`'s value is at `k * N` ([`value_of_term`]). One pointer walks the
/// entries, the terms are constant offsets from it, and the window's constant length lets the
/// compiler drop the bounds checks (a surviving one fails the no-panic link proof).
#[inline(always)]
fn term_values<T, const N: usize, const G: usize>(
    terms: &[[T; N]; G],
    from: usize,
) -> core::slice::Windows<'_, T> {
    let span = G.saturating_sub(1) * N + 1;
    terms
        .as_flattened()
        .get(from..)
        .unwrap_or(&[])
        .windows(span)
}

/// Term `k`'s value in a window of [`term_values`] (zero past it, which `k < G` rules out).
#[inline(always)]
fn value_of_term<T: Real>(window: &[T], k: usize, n: usize) -> T {
    window.get(k * n).copied().unwrap_or(T::ZERO)
}

/// The kernel of [`subtract_terms`].
struct OneRow<'a, T> {
    dst: &'a mut [T],
    from: usize,
    w: &'a [T],
}

impl<T: Real, const N: usize> TermPass<T, N> for OneRow<'_, T> {
    #[inline(always)]
    fn pass<const G: usize>(&mut self, terms: &[[T; N]; G], first: usize) {
        let w: [T; G] = group_weights(self.w, first);
        // Subtracted from the entry as it goes: one multiply-subtract per term, no separate
        // sum to clear and subtract.
        for (d, at) in self.dst.iter_mut().zip(term_values(terms, self.from)) {
            let mut s = *d;
            for (k, &wk) in w.iter().enumerate() {
                s -= wk * value_of_term(at, k, N);
            }
            *d = s;
        }
    }
}

/// The kernel of [`subtract_terms_pair`].
struct TwoRows<'a, T> {
    upper: &'a mut [T],
    lower: &'a mut [T],
    from: usize,
    w: [&'a [T]; 2],
}

impl<T: Real, const N: usize> TermPass<T, N> for TwoRows<'_, T> {
    #[inline(always)]
    fn pass<const G: usize>(&mut self, terms: &[[T; N]; G], first: usize) {
        let wu: [T; G] = group_weights(self.w[0], first);
        let wl: [T; G] = group_weights(self.w[1], first);
        let entries = self.upper.iter_mut().zip(self.lower.iter_mut());
        for ((u, l), at) in entries.zip(term_values(terms, self.from)) {
            let (mut su, mut sl) = (*u, *l);
            for (k, (&a, &b)) in wu.iter().zip(&wl).enumerate() {
                let v = value_of_term(at, k, N);
                su -= a * v;
                sl -= b * v;
            }
            *u = su;
            *l = sl;
        }
    }
}

/// `true` for a finite, strictly positive value (NaN is not).
#[inline]
fn positive<T: Real>(v: T) -> bool {
    v > T::ZERO && v.is_finite()
}

/// `true` when every value is finite: `v * 0` is zero for a finite `v` and NaN otherwise, so
/// sums without early exit tell. Four interleaved sums, so that they are SIMD lanes (a
/// floating-point sum is never reordered by the compiler, and `iter().all(is_finite)` branches
/// per value).
#[inline]
fn all_finite<T: Real, const N: usize>(values: &[T; N]) -> bool {
    let mut sums = [T::ZERO; 4];
    for (k, &v) in values.iter().enumerate() {
        sums[k % 4] += v * T::ZERO;
    }
    sums.iter().all(|&s| s == T::ZERO)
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

/// The checks every update makes first: a finite Jacobian, noise and innovation.
fn check_inputs<T: Real, const D: usize>(
    rows: &[ScalarMeasurement<'_, T>; D],
    innovation: &[T; D],
) -> Result<(), FilterError> {
    if rows.iter().all(|m| m.h.is_finite() && m.r.is_finite())
        && innovation.iter().all(|y| y.is_finite())
    {
        Ok(())
    } else {
        Err(FilterError::NonFinite)
    }
}

/// Each component's prior innovation variance (`S_kk`) and the joint NIS; `NotPositive` when
/// `S` is not positive definite.
fn judge<T: Real, const D: usize>(
    s: &[[T; D]; D],
    innovation: &[T; D],
) -> Result<([T; D], T), FilterError> {
    let mut variance = [T::ZERO; D];
    for (k, (v, row)) in variance.iter_mut().zip(s).enumerate() {
        *v = row.get(k).copied().unwrap_or(T::ZERO);
        if !positive(*v) {
            return Err(FilterError::NotPositive);
        }
    }
    let nis = joint_nis(s, innovation).ok_or(FilterError::NotPositive)?;
    Ok((variance, nis))
}

/// The state step of `D` sequential scalar updates with gain vectors `gains` (`P_k h_k^T`,
/// each from the covariance after the components before it), `products[k][m] = h_k . gains_m`
/// and `1 / s_k`: `x <- x + sum_k c_k g_k`, `c_k = (y_k - sum_{m<k} c_m h_k . g_m) / s_k`
/// (component `k`'s innovation at the state the earlier ones left). `x` is written only when
/// every new value is finite (`Err(Diverged)` otherwise, `x` untouched).
fn step_state<T: Real, const N: usize, const D: usize>(
    x: &mut [T; N],
    products: &[[T; D]; D],
    innovation: &[T; D],
    inv_s: &[T; D],
    gains: &[[T; N]; D],
) -> Result<(), FilterError> {
    let scaled = scaled_innovations(products, innovation, inv_s);
    // Each new value computed once (a soft-float target pays per operation), into an array
    // that starts as the new state rather than as a copy of the old one.
    let new: [T; N] = core::array::from_fn(|i| {
        let mut v = x.get(i).copied().unwrap_or(T::ZERO);
        for (g, &c) in gains.iter().zip(&scaled) {
            v += g.get(i).copied().unwrap_or(T::ZERO) * c;
        }
        v
    });
    if !all_finite(&new) {
        return Err(FilterError::Diverged);
    }
    *x = new;
    Ok(())
}

/// The `c_k` of [`step_state`]: `c_k = (y_k - sum_{m<k} c_m products[k][m]) / s_k`.
fn scaled_innovations<T: Real, const D: usize>(
    products: &[[T; D]; D],
    innovation: &[T; D],
    inv_s: &[T; D],
) -> [T; D] {
    let mut scaled = [T::ZERO; D];
    for k in 0..D {
        let (Some(pk), Some(&y), Some(&is)) = (products.get(k), innovation.get(k), inv_s.get(k))
        else {
            break;
        };
        let mut moved = T::ZERO;
        for (&p, &c) in pk.iter().zip(&scaled).take(k) {
            moved += p * c;
        }
        if let Some(c) = scaled.get_mut(k) {
            *c = (y - moved) * is;
        }
    }
    scaled
}

/// An update inside its gate: the prior variances and NIS, and each component's `1 / s_k`
/// of the sequential form.
struct Accepted<T, const D: usize> {
    variance: [T; D],
    nis: T,
    inv_s: [T; D],
    /// `h_k . a_l` of the final gain vectors (the sequential ones).
    products: [[T; D]; D],
}

impl<T: Real, const D: usize> Accepted<T, D> {
    /// `true` when a component shrank its innovation variance by more than
    /// `1 / T::STRONG_UPDATE` (`r / s` below it).
    fn any_strong(&self, rows: &[ScalarMeasurement<'_, T>; D]) -> bool {
        let strong = T::STRONG_UPDATE;
        rows.iter()
            .zip(&self.inv_s)
            .any(|(m, &is)| m.r * is < strong)
    }

    /// The outcome of the accepted update.
    fn outcome(&self, innovation: [T; D]) -> Outcome<T, D> {
        Outcome {
            innovation,
            variance: self.variance,
            nis: self.nis,
            accepted: true,
        }
    }
}

/// The gate and the sequential form, shared by [`gated_update`] and
/// [`gated_update_grouped`]: `gains[l]` is component `l`'s prior gain vector `P h_l^T` in
/// whatever coordinates the caller keeps it and `products[k][l]` is `h_k` applied to it,
/// `h_k P h_l^T`. The joint NIS is gated on the prior
/// `S_kl = h_k P h_l^T + r_k delta_kl`; on acceptance, with the gain vectors `a_m` of the
/// components before `k`, `P_k h_k^T = a_k - sum_m a_m (h_k a_m) / s_m`. Nothing outside
/// `gains` is written; `Ok(Err(outcome))` is a rejection.
///
/// The sequential form keeps the products up to date as it changes the gains (`a_k -= c a_m`
/// makes `h_j . a_k` change by `-c h_j . a_m`) instead of taking them again: a landmark's two
/// rows cost the four prior products, not eight.
fn gate_then_sequence<T: Real, const L: usize, const D: usize>(
    rows: &[ScalarMeasurement<'_, T>; D],
    innovation: &[T; D],
    gate: T,
    gains: &mut [[T; L]; D],
    mut products: [[T; D]; D],
) -> Result<Result<Accepted<T, D>, Outcome<T, D>>, FilterError> {
    let mut s = products;
    for (k, (sk, m)) in s.iter_mut().zip(rows).enumerate() {
        if let Some(d) = sk.get_mut(k) {
            *d += m.r;
        }
    }
    let (variance, nis) = judge(&s, innovation)?;
    if nis > gate {
        return Ok(Err(Outcome {
            innovation: *innovation,
            variance,
            nis,
            accepted: false,
        }));
    }
    let mut inv_s = [T::ZERO; D];
    for (k, m) in rows.iter().enumerate() {
        for mm in 0..k {
            let product = |j: usize, l: usize| {
                products
                    .get(j)
                    .and_then(|pj| pj.get(l))
                    .copied()
                    .unwrap_or(T::ZERO)
            };
            let c = product(k, mm) * inv_s.get(mm).copied().unwrap_or(T::ZERO);
            let (done, rest) = gains.split_at_mut(k);
            if let (Some(gm), Some(gk)) = (done.get(mm), rest.first_mut()) {
                for (x, &y) in gk.iter_mut().zip(gm) {
                    *x -= y * c;
                }
            }
            for pj in products.iter_mut() {
                let pjm = pj.get(mm).copied().unwrap_or(T::ZERO);
                if let Some(pjk) = pj.get_mut(k) {
                    *pjk -= c * pjm;
                }
            }
        }
        let sk = products
            .get(k)
            .and_then(|pk| pk.get(k))
            .copied()
            .unwrap_or(T::ZERO)
            + m.r;
        if !positive(sk) {
            return Err(FilterError::Diverged);
        }
        if let Some(is) = inv_s.get_mut(k) {
            *is = T::ONE / sk;
        }
    }
    Ok(Ok(Accepted {
        variance,
        nis,
        inv_s,
        products,
    }))
}

/// A gated measurement update of `D` scalar components, applied as sequential scalar updates.
///
/// `innovation` is measured minus predicted at the prior state (`z - h(nominal) - H x`), with
/// `x` the state: the stored `x` plus the state step an open block of grouped updates holds
/// ([`Pending::dot_state`] forms `H x`); an accepted update first adds that step to `x`. The
/// prior innovation covariance `S = H P H^T + R` gives each component's variance and the
/// joint NIS; when the NIS exceeds `gate` the outcome is returned with `accepted: false` and
/// nothing changes. Otherwise the components are applied one after another (each with the innovation
/// corrected for the state change of the earlier ones), which equals the joint update.
///
/// The covariance step is held in `pending` (see [`Pending`]); `p` is written when that
/// buffer is full, or at once after a strong update ([`Real::STRONG_UPDATE`]).
///
/// Errors (nothing changes): `NonFinite` for a non-finite Jacobian, noise or innovation,
/// `NotPositive` when `S` is not positive definite, `Diverged` when a sequential variance is.
pub fn gated_update<T: Real, const N: usize, const D: usize, const K: usize, const G: usize>(
    p: &mut [T],
    pending: &mut Pending<T, N, K, G>,
    x: &mut [T; N],
    rows: &[ScalarMeasurement<'_, T>; D],
    innovation: [T; D],
    gate: T,
) -> Result<Outcome<T, D>, FilterError> {
    check_inputs(rows, &innovation)?;
    // Prior gain vectors a_k = P h_k^T (P with the pending terms).
    let mut a = [[T::ZERO; N]; D];
    let h = rows.each_ref().map(|m| m.h);
    rows_times_covariance(&h, p, &mut a, Some(&mut pending.scratch));
    pending.correct(rows, &mut a);
    let products = row_products(rows, &a);
    let accepted = match gate_then_sequence(rows, &innovation, gate, &mut a, products)? {
        Ok(accepted) => accepted,
        Err(rejected) => return Ok(rejected),
    };
    let inv_s = accepted.inv_s;
    if !a.iter().all(|ak| all_finite(ak)) {
        return Err(FilterError::Diverged);
    }
    if pending.holds_state_step() {
        // From the state with the block's step added, into a copy: a failing step changes
        // nothing.
        let mut settled = pending.settled(x);
        step_state(&mut settled, &accepted.products, &innovation, &inv_s, &a)?;
        *x = settled;
        pending.clear_state_step();
    } else {
        step_state(x, &accepted.products, &innovation, &inv_s, &a)?;
    }
    pending.push(p, x, &a, &inv_s);
    // A strong update (one that shrinks its innovation variance by more than
    // 1 / T::STRONG_UPDATE) is applied at once: the held form subtracts every term from the P
    // stored before them, so its rounding error scales with that P, and after a strong update
    // the true covariance is much smaller than it (in f32 this is visible, e.g. the receiver
    // clock's variance collapsing at the first pseudorange of an epoch).
    if accepted.any_strong(rows) {
        pending.flush(p, x);
    }
    Ok(accepted.outcome(innovation))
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
    fn propagate_state<const N: usize>(&self, x: &mut [T; N]) {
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

    /// `x <- Phi x` and `P <- Phi P Phi^T`, after applying the pending downdates (and the
    /// held state step, [`Pending::flush`]).
    pub fn propagate<const N: usize, const K: usize, const G: usize>(
        &self,
        p: &mut [T],
        pending: &mut Pending<T, N, K, G>,
        x: &mut [T; N],
    ) {
        pending.flush(p, x);
        self.propagate_state(x);
        self.propagate_covariance::<N>(p);
    }

    /// `P <- Phi P Phi^T` over the packed upper triangle of a P without pending downdates.
    /// Entries with neither index among the non-identity rows are untouched (they cannot
    /// change).
    fn propagate_covariance<const N: usize>(&self, p: &mut [T]) {
        // A = Phi_R P (R x N), from the old P, so that P can then be overwritten in place.
        let mut a = [[T::ZERO; N]; R];
        rows_times_covariance(&self.phi, p, &mut a, None);
        // New P_ij = (A Phi^T)_ij. For j an identity row that is A_ij itself: the runs of such
        // columns, the same for every listed row, are copied.
        let mut gaps = [(0usize, 0usize); R];
        let mut count = 0;
        let mut from = 0usize;
        for &l in self.rows {
            let l = usize::from(l);
            if from < l {
                if let Some(gap) = gaps.get_mut(count) {
                    *gap = (from, l);
                    count += 1;
                }
            }
            from = l + 1;
        }
        let gaps = gaps.get(..count).unwrap_or(&[]);
        // A row of Phi with a single nonzero (a Gauss-Markov state's decay, say) needs no loop.
        let single: [Option<(usize, T)>; R] =
            core::array::from_fn(|k| match self.phi.get(k).map(|row| (row.cols, row.vals)) {
                Some((&[c], &[v])) => Some((usize::from(c), v)),
                _ => None,
            });
        for (listed, (&i, ar)) in self.rows.iter().zip(&a).enumerate() {
            let i = usize::from(i);
            let row_i = packed_index(N, i, i);
            for &(start, end) in gaps {
                copy_run(p, ar, i, row_i, start, end);
            }
            if from < N {
                copy_run(p, ar, i, row_i, from, N);
            }
            // For j = l listed, l >= i, a dot product (l < i was written with row l).
            let listed_from = self.rows.iter().zip(&self.phi).zip(&single).skip(listed);
            for ((&l, phi_l), single) in listed_from {
                let value = match *single {
                    Some((c, v)) => v * ar.get(c).copied().unwrap_or(T::ZERO),
                    None => phi_l.dot(ar),
                };
                let at = usize::from(l).checked_sub(i).map(|d| row_i + d);
                if let Some(pil) = at.and_then(|at| p.get_mut(at)) {
                    *pil = value;
                }
            }
        }
    }
}

/// Writes `P(i, j) = a_i[j]` for `j` in `from..to` (`row_i` is the packed index of `(i, i)`):
/// for `j < i` the entries `(j, i)` down column `i` of the rows above (stride shrinking by one
/// per row), for `j >= i` a contiguous run of row `i`.
fn copy_run<T: Real, const N: usize>(
    p: &mut [T],
    ai: &[T; N],
    i: usize,
    row_i: usize,
    from: usize,
    to: usize,
) {
    let split = to.min(i).max(from);
    if from < split {
        let mut index = packed_index(N, from, i);
        for (j, &v) in ai.iter().enumerate().take(split).skip(from) {
            if let Some(pji) = p.get_mut(index) {
                *pji = v;
            }
            index += N - j - 1;
        }
    }
    let start = from.max(i);
    if start < to {
        if let (Some(dst), Some(src)) = (
            p.get_mut(row_i + (start - i)..row_i + (to - i)),
            ai.get(start..to),
        ) {
            for (d, &v) in dst.iter_mut().zip(src) {
                *d = v;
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
    /// which becomes `variance` (a map-based initialisation, or forgetting the slot); the
    /// pending downdates are applied first.
    pub fn reset<T: Real, const N: usize, const K: usize, const G: usize>(
        &self,
        p: &mut [T],
        pending: &mut Pending<T, N, K, G>,
        x: &mut [T; N],
        variance: [T; M],
    ) {
        pending.flush(p, x);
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
    /// initialisation's own noise (upper triangle used). The pending downdates are applied
    /// first.
    pub fn initialise<T: Real, const N: usize, const K: usize, const G: usize>(
        &self,
        p: &mut [T],
        pending: &mut Pending<T, N, K, G>,
        x: &mut [T; N],
        j: &[SparseRow<'_, T>; M],
        noise: &[[T; M]; M],
    ) {
        pending.flush(p, x);
        let mut jp = [[T::ZERO; N]; M];
        rows_times_covariance(j, p, &mut jp, None);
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

    pub(super) const N: usize = 5;

    pub(super) fn unpack(p: &[f64]) -> [[f64; N]; N] {
        let mut m = [[0.0; N]; N];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = p[packed_index(N, i, j)];
            }
        }
        m
    }

    pub(super) fn pack(m: &[[f64; N]; N]) -> Vec<f64> {
        let mut p = vec![0.0; packed_len(N)];
        for i in 0..N {
            for j in i..N {
                p[packed_index(N, i, j)] = m[i][j];
            }
        }
        p
    }

    /// A symmetric positive definite test matrix: B B^T + I.
    pub(super) fn spd() -> [[f64; N]; N] {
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

    pub(super) fn close(a: &[[f64; N]; N], b: &[[f64; N]; N]) {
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

    /// Runs the kernel `$kernel` builds from `$out` (a copy of `$start`) through [`dispatch`]
    /// and checks it against `$reference` (the same arithmetic written as textbook loops):
    /// the same bits, and a change.
    macro_rules! same_bits {
        ($start:expr, $reference:expr, |$out:ident| $kernel:expr) => {{
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let start = $start;
            let mut dispatched = start.clone();
            {
                let $out = &mut dispatched;
                dispatch($kernel);
            }
            let mut reference = start.clone();
            $reference(&mut reference);
            assert_ne!(bits(reference.as_flattened()), bits(start.as_flattened()));
            assert_eq!(
                bits(dispatched.as_flattened()),
                bits(reference.as_flattened())
            );
        }};
    }

    /// The covariance kernels, run as [`dispatch`] runs them (compiled with AVX2 on a CPU
    /// with it; the release profile is the one whose loops are vectorised), give the bits of
    /// the textbook loops over the same products in the same order: every term in order,
    /// entry by entry. At a size whose rows leave vector remainders.
    #[test]
    fn the_kernels_give_the_textbook_loops_bits() {
        const M: usize = 23;
        const K: usize = 16;
        println!("kernels with AVX2: {}", host_kernels_use_avx2());
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let terms: [[f64; M]; K] = core::array::from_fn(|_| core::array::from_fn(|_| next()));
        let p0: [[f64; 1]; packed_len(M)] = core::array::from_fn(|_| [next()]);
        // Rows 4 and 5 have no weight: the pass skips them (and pairs the rows around them
        // differently).
        let weights = |i: usize| -> [f64; K] {
            core::array::from_fn(|k| {
                if i == 4 || i == 5 {
                    0.0
                } else {
                    0.37 * terms[k][i]
                }
            })
        };
        let w: [[f64; COLUMN_BATCH]; 2] =
            core::array::from_fn(|_| core::array::from_fn(|_| next()));
        let c: [[f64; K]; 2] = core::array::from_fn(|_| core::array::from_fn(|_| next()));
        let columns: [[f64; M]; 7] = core::array::from_fn(|k| terms[k]);
        let a: [[f64; M]; 2] = core::array::from_fn(|_| core::array::from_fn(|_| next()));
        // out[r][j] -= sum_k weight[r][k] vectors[k][j], term by term.
        fn subtract<const L: usize>(out: &mut [f64], from: usize, vectors: &[[f64; L]], w: &[f64]) {
            for (j, o) in (from..).zip(out.iter_mut()) {
                for (v, &wk) in vectors.iter().zip(w) {
                    *o -= wk * v[j];
                }
            }
        }

        // The flush's pass over the triangle.
        same_bits!(
            p0,
            |p: &mut [[f64; 1]; packed_len(M)]| for i in 0..M {
                let g = weights(i);
                if g.iter().any(|&v| v != 0.0) {
                    let row = packed_index(M, i, i)..packed_index(M, i, i) + M - i;
                    subtract(&mut p.as_flattened_mut()[row], i, &terms, &g);
                }
            },
            |p| Triangle {
                p: p.as_flattened_mut(),
                terms: &terms,
                weights,
            }
        );
        // `P h^T` over shared columns, two rows and one (the pass subtracts: `add_columns`
        // hands it negated weights).
        let add = |out: &mut [f64; M], w: &[f64]| subtract(out, 0, &columns, w);
        same_bits!(
            a,
            |out: &mut [[f64; M]; 2]| {
                add(&mut out[0], &w[0]);
                add(&mut out[1], &w[1]);
            },
            |out| {
                let [o0, o1] = out;
                AddColumns {
                    out: [o0, o1],
                    columns: &columns,
                    w: [&w[0], &w[1]],
                }
            }
        );
        same_bits!(
            [a[0]],
            |out: &mut [[f64; M]; 1]| add(&mut out[0], &w[0]),
            |out| {
                let [o0] = out;
                AddColumns {
                    out: [o0],
                    columns: &columns,
                    w: [&w[0]],
                }
            }
        );
        // The gain correction by held terms, two rows and one.
        same_bits!(
            a,
            |out: &mut [[f64; M]; 2]| for (o, cr) in out.iter_mut().zip(&c) {
                subtract(o, 0, &terms, cr);
            },
            |out| Correct {
                a: out,
                c: &c,
                terms: &terms,
            }
        );
        same_bits!(
            [a[0]],
            |out: &mut [[f64; M]; 1]| subtract(&mut out[0], 0, &terms, &c[0]),
            |out| Correct {
                a: out,
                c: &[c[0]],
                terms: &terms,
            }
        );
        // `P h^T` column by column (rows over different columns; columns ascending).
        let (v0, v1) = ([next(), next(), next()], [next(), next()]);
        let (c0, c1) = ([0u16, 5, 22], [3u16, 5]);
        let rows = [
            SparseRow {
                cols: &c0,
                vals: &v0,
            },
            SparseRow {
                cols: &c1,
                vals: &v1,
            },
        ];
        let entry = |j: usize, k: usize| p0[packed_index(M, j.min(k), j.max(k))][0];
        same_bits!(
            [[0.0; M]; 2],
            |out: &mut [[f64; M]; 2]| {
                for (o, (cols, vals)) in out.iter_mut().zip([(&c0[..], &v0[..]), (&c1, &v1)]) {
                    for (j, oj) in o.iter_mut().enumerate() {
                        for (&k, &f) in cols.iter().zip(vals) {
                            *oj += f * entry(j, usize::from(k));
                        }
                    }
                }
            },
            |out| ColumnByColumn {
                rows: &rows,
                p: p0.as_flattened(),
                out,
            }
        );
        // The grouped block's columns, from entry 2 on.
        let g: [f64; 6] = core::array::from_fn(|_| next());
        let block: [[f64; M]; 6] = core::array::from_fn(|k| terms[k]);
        same_bits!(
            a,
            |out: &mut [[f64; M]; 2]| subtract(&mut out[0][2..], 2, &block, &g),
            |out| group::Columns {
                dst: &mut out[0][2..],
                from: 2,
                c: &block,
                w: &g,
            }
        );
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

    /// Entry `(i, j)` of a symmetric test matrix whose entries all differ.
    fn test_matrix_entry(i: usize, j: usize) -> f64 {
        let (a, b) = (i.min(j) as f64, i.max(j) as f64);
        1.0 + 0.37 * a - 0.11 * b + 0.013 * a * b
    }

    /// [`test_matrix_entry`] packed, `m x m`.
    fn packed_test_matrix(m: usize) -> Vec<f64> {
        let mut p = vec![0.0; packed_len(m)];
        for i in 0..m {
            for j in i..m {
                p[packed_index(m, i, j)] = test_matrix_entry(i, j);
            }
        }
        p
    }

    /// `out_r == P h_r^T` for each row, with `dense(i, j)` the entries of P.
    fn assert_dense_product<const M: usize, const R: usize>(
        form: &str,
        rows: &[SparseRow<'_, f64>; R],
        out: &[[f64; M]; R],
        dense: impl Fn(usize, usize) -> f64,
    ) {
        for (r, (row, got_row)) in rows.iter().zip(out).enumerate() {
            for (j, &got) in got_row.iter().enumerate() {
                let want: f64 = row
                    .cols
                    .iter()
                    .zip(row.vals)
                    .map(|(&c, &v)| v * dense(usize::from(c), j))
                    .sum();
                assert!(
                    (got - want).abs() < 1e-12 * (1.0 + want.abs()),
                    "{form}: row {r}, column {j}: {got} vs {want}"
                );
            }
        }
    }

    /// Both forms of `rows_times_covariance` (each target runs one) against the dense product,
    /// on a matrix with more used columns than one batch unpacks: runs cut by gaps and by batch
    /// ends, two rows with the same columns (the paired kernel), rows equal in one batch only,
    /// a single column, an empty row, a row whose columns all lie in a later batch.
    #[test]
    fn rows_times_covariance_equals_the_dense_product() {
        const M: usize = 21;
        let p = packed_test_matrix(M);
        let dense = test_matrix_entry;
        let cols: [&[u16]; 8] = [
            &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10],
            &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10],
            &[3, 5, 6, 7, 12, 20],
            &[19],
            &[],
            &[9, 10, 11, 14, 15, 16, 17, 18, 19, 20],
            &[0, 1, 2, 3, 12],
            &[0, 1, 2, 3, 14],
        ];
        let vals: Vec<Vec<f64>> = cols
            .iter()
            .enumerate()
            .map(|(r, c)| {
                (0..c.len())
                    .map(|k| 0.5 + r as f64 - 0.25 * k as f64)
                    .collect()
            })
            .collect();
        let rows: [SparseRow<'_, f64>; 8] = core::array::from_fn(|r| SparseRow {
            cols: cols[r],
            vals: &vals[r],
        });
        type Form = for<'a> fn(&[SparseRow<'a, f64>; 8], &[f64], &mut [[f64; M]; 8]);
        let forms: [(&str, Form); 2] = [
            ("columns_in_runs", columns_in_runs),
            ("column_by_column", column_by_column),
        ];
        for (form, f) in forms {
            let mut out = [[0.0; M]; 8];
            f(&rows, &p, &mut out);
            assert_dense_product(form, &rows, &out, dense);
        }
        // A malformed row (values missing) takes its missing values as zero and leaves the
        // rows after it whole.
        let short = [
            SparseRow {
                cols: &[1, 2, 3][..],
                vals: &[2.0][..],
            },
            SparseRow {
                cols: &[4, 9][..],
                vals: &[1.0, -1.0][..],
            },
        ];
        let mut out = [[0.0; M]; 2];
        columns_in_runs(&short, &p, &mut out);
        for (j, (&got0, &got1)) in out[0].iter().zip(&out[1]).enumerate() {
            let want = [2.0 * dense(1, j), dense(4, j) - dense(9, j)];
            for (r, (got, want)) in [got0, got1].into_iter().zip(want).enumerate() {
                assert!((got - want).abs() < 1e-12, "short rows: {r}, {j}");
            }
        }
    }

    /// Rows that share their columns (a measurement's components) take one unpacked block:
    /// a pair and a single row, against the dense product; rows that differ do not qualify.
    /// `row_products` gives each row's own `dot` with each vector, bit for bit: rows on the
    /// same columns (taken as a pair), on other columns, with a column past the vectors, and
    /// a pair whose second row has fewer values than columns (each stops where its `dot`
    /// does).
    #[test]
    fn row_products_equal_the_dot_products() {
        let vectors: [[f64; 6]; 3] = core::array::from_fn(|k| {
            core::array::from_fn(|j| 0.37 * (k as f64 + 1.0) - 0.11 * j as f64 * j as f64)
        });
        let row = |cols: &'static [u16], vals: &'static [f64]| ScalarMeasurement {
            h: SparseRow { cols, vals },
            r: 1.0,
        };
        let cases: [[ScalarMeasurement<'_, f64>; 3]; 3] = [
            [
                row(&[0, 2, 5], &[1.5, -0.25, 2.0]),
                row(&[0, 2, 5], &[-0.5, 3.0, 0.75]),
                row(&[1, 4], &[2.5, -1.0]),
            ],
            [
                row(&[1, 3, 9], &[1.0, 2.0, 3.0]),
                row(&[1, 3, 4], &[0.5, 0.5, 0.5]),
                row(&[5], &[-2.0]),
            ],
            [
                row(&[0, 2, 5], &[1.5, -0.25, 2.0]),
                row(&[0, 2, 5], &[-0.5, 3.0]),
                row(&[], &[]),
            ],
        ];
        for rows in &cases {
            let out = row_products(rows, &vectors);
            for (r, m) in rows.iter().enumerate() {
                for (k, v) in vectors.iter().enumerate() {
                    assert_eq!(out[r][k], m.h.dot(v), "row {r}, vector {k}");
                }
            }
        }
    }

    /// Every column of the test matrix unpacks to the dense column; one past the matrix to
    /// zeros (not to entries of other columns).
    #[test]
    fn unpack_column_reads_the_dense_column_or_zeros() {
        const M: usize = 13;
        let p = packed_test_matrix(M);
        for c in 0..M + 3 {
            let mut column = [f64::NAN; M];
            unpack_column(&p, c, &mut column);
            for (j, &v) in column.iter().enumerate() {
                let expected = if c < M { test_matrix_entry(j, c) } else { 0.0 };
                assert_eq!(v, expected, "column {c}, row {j}");
            }
        }
    }

    #[test]
    fn shared_columns_equal_the_dense_product() {
        const M: usize = 13;
        let p = packed_test_matrix(M);
        let dense = test_matrix_entry;
        let vals = [
            [1.5, -0.5, 2.0, 0.25, -0.75, 1.25, 0.5, -1.5],
            [0.75, 1.0, -1.25, 3.0, 0.25, -0.5, 2.5, 1.0],
            [-2.0, 0.5, 0.5, 1.0, 1.75, -1.0, -0.25, 0.75],
        ];
        // Single columns, runs of two and three (unpacked together, `unpack_run`), one
        // longer than a run, runs that end at the last column, and sets of more columns than
        // a pass takes (a landmark's eight: two passes on SIMD hosts).
        let column_sets: [&[u16]; 7] = [
            &[0, 5, 11, 12],
            &[3, 4, 5, 9],
            &[1, 2, 3, 4],
            &[0, 10, 11, 12],
            &[6, 8, 9, 12],
            &[0, 1, 4, 5, 6, 9, 10, 11],
            &[2, 3, 7, 8, 10, 11],
        ];
        let mut rows: [SparseRow<'_, f64>; 3] = [SparseRow {
            cols: &[],
            vals: &[],
        }; 3];
        for cols in column_sets {
            let cols = &cols[..SHARED_COLUMNS.min(cols.len())];
            rows = core::array::from_fn(|r| SparseRow {
                cols,
                vals: &vals[r][..cols.len()],
            });
            assert_eq!(shared_columns(&rows), Some(cols));
            let mut out = [[0.0; M]; 3];
            shared_columns_at_once(
                cols,
                &rows,
                &p,
                &mut out,
                &mut [[f64::NAN; M]; SHARED_COLUMNS],
            );
            assert_dense_product(&format!("shared columns {cols:?}"), &rows, &out, dense);
        }
        // A column past the matrix reads as zero.
        let past: &[u16] = &[0, 11, 12, 13];
        let past = &past[past.len() - SHARED_COLUMNS.min(past.len())..];
        let rows_past = [SparseRow {
            cols: past,
            vals: &vals[0][..past.len()],
        }];
        let mut out_past = [[0.0; M]; 1];
        shared_columns_at_once(
            past,
            &rows_past,
            &p,
            &mut out_past,
            &mut [[f64::NAN; M]; SHARED_COLUMNS],
        );
        let in_range = [SparseRow {
            cols: &past[..past.len() - 1],
            vals: &vals[0][..past.len() - 1],
        }];
        assert_dense_product("a column past the matrix", &in_range, &out_past, dense);
        let other = [
            rows[0],
            SparseRow {
                cols: &[1, 2][..],
                vals: &[1.0, 1.0][..],
            },
        ];
        assert_eq!(shared_columns(&other), None);
        let none: [SparseRow<'_, f64>; 1] = [SparseRow {
            cols: &[][..],
            vals: &[][..],
        }];
        assert_eq!(shared_columns(&none), None);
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
        let mut x = [1.0, 2.0, 3.0, 4.0, 5.0];
        t.propagate(&mut p, &mut Pending::<f64, N, 1>::new(), &mut x);
        add_entries::<f64, N>(&mut p, &[(1, 1), (1, 3), (4, 4)], &[0.5, 0.1, 0.2]);
        let mut expected = matmul(&matmul(&phi, &p0), &transpose(&phi));
        expected[1][1] += 0.5;
        expected[1][3] += 0.1;
        expected[3][1] += 0.1;
        expected[4][4] += 0.2;
        close(&unpack(&p), &expected);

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
        // Noise large enough that the update is not strong (held, not applied at once).
        let r = [40.0, 90.0];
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
        let mut pending = Pending::<f64, N, 4>::new();
        let out = gated_update(&mut p, &mut pending, &mut x, &rows, y, 100.0).expect("update");
        let (pe, xe, nis) = dense_update(&p0, &x0, &h, r, y);
        assert!(out.accepted);
        assert!((out.nis - nis).abs() < 1e-12);
        assert_eq!(pending.len(), 2, "the covariance step is held");
        for (i, row) in pe.iter().enumerate() {
            for (j, &want) in row.iter().enumerate() {
                let e = pending.entry(&p, i, j);
                assert!((e - want).abs() < 1e-12 * (1.0 + want.abs()));
            }
        }
        pending.flush(&mut p, &mut x);
        assert!(pending.is_empty());
        close(&unpack(&p), &pe);

        // A strong update (noise far below the prior innovation variance: r / s under f64's
        // 1e-4) is applied at once.
        let mut strong = rows;
        strong[0].r = 1e-8;
        strong[1].r = 1e-8;
        gated_update(&mut p, &mut pending, &mut x, &strong, [0.0, 0.0], 1e9).expect("strong");
        assert!(pending.is_empty(), "a strong update is not held");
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

    /// One scalar update with `r / s` of about 0.02 on P0 in precision `T`, from an empty
    /// buffer: how many terms it leaves held.
    fn held_after_one_update<T: Real>() -> usize {
        let p0 = spd();
        let mut p: Vec<T> = pack(&p0).into_iter().map(T::from_f64).collect();
        let mut x = [T::ZERO; N];
        let mut pending = Pending::<T, N, 4>::new();
        let vals = [T::ONE];
        let r = T::from_f64(0.02 * p0[0][0]);
        let rows = [ScalarMeasurement {
            h: SparseRow {
                cols: &[0],
                vals: &vals,
            },
            r,
        }];
        let out = gated_update(
            &mut p,
            &mut pending,
            &mut x,
            &rows,
            [T::ZERO],
            T::from_f64(1e9),
        )
        .expect("update");
        assert!(out.accepted);
        pending.len()
    }

    #[test]
    fn the_strong_update_bound_follows_the_precision() {
        // r / s of about 0.02: strong in single precision (below 0.25: applied at once), held
        // in double (above 1e-4, where the held form's rounding stays far below f64's
        // proven 1e-9).
        assert_eq!(held_after_one_update::<f32>(), 0, "f32 applies it at once");
        assert_eq!(held_after_one_update::<f64>(), 1, "f64 holds it");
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
        let mut pending = Pending::<f64, N, 2>::new();
        let out = gated_update(&mut p, &mut pending, &mut x, &row, [100.0], 9.0).expect("gated");
        assert!(!out.accepted);
        assert!(out.nis > 9.0);
        assert_eq!(p, p0);
        assert_eq!(x, x0);
        assert_eq!(
            gated_update(&mut p, &mut pending, &mut x, &row, [f64::NAN], 9.0),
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
            gated_update(&mut p, &mut pending, &mut x, &bad, [0.0], 9.0),
            Err(FilterError::NotPositive)
        );
        assert_eq!(p, p0);
        assert_eq!(x, x0);
        assert!(pending.is_empty());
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
        slot.initialise(
            &mut p,
            &mut Pending::<f64, N, 1>::new(),
            &mut x,
            &jrows,
            &noise,
        );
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
        slot.reset(&mut p, &mut Pending::<f64, N, 1>::new(), &mut x, [4.0, 5.0]);
        let got = unpack(&p);
        assert_eq!(
            (got[3][3], got[4][4], got[3][4], got[0][3]),
            (4.0, 5.0, 0.0, 0.0)
        );
        assert_eq!((x[3], x[4]), (0.0, 0.0));
    }

    /// Runs the same sequence of one- and two-component updates and predicts with a pending
    /// buffer of `K` terms; returns the final covariance (flushed) and state.
    fn run_sequence<const K: usize>() -> (Vec<f64>, [f64; N], usize) {
        let rows_1 = [ScalarMeasurement {
            h: SparseRow {
                cols: &[0, 4],
                vals: &[1.0, -0.3],
            },
            r: 5.0,
        }];
        let rows_2 = [
            ScalarMeasurement {
                h: SparseRow {
                    cols: &[1, 2],
                    vals: &[0.7, 1.0],
                },
                r: 2.0,
            },
            ScalarMeasurement {
                h: SparseRow {
                    cols: &[3],
                    vals: &[1.0],
                },
                r: 3.0,
            },
        ];
        let t = Transition {
            rows: &[0u16],
            phi: [SparseRow {
                cols: &[0, 1],
                vals: &[1.0, 0.1],
            }],
        };
        let mut p = pack(&spd());
        let mut x = [0.0; N];
        let mut pending = Pending::<f64, N, K>::new();
        let mut most_held = 0;
        for step in 0..24 {
            let y = 0.05 * step as f64 - 0.6;
            if step % 3 == 2 {
                gated_update(&mut p, &mut pending, &mut x, &rows_2, [y, -y], 1e9).expect("2");
            } else {
                gated_update(&mut p, &mut pending, &mut x, &rows_1, [y], 1e9).expect("1");
            }
            most_held = most_held.max(pending.len());
            if step == 4 {
                t.propagate(&mut p, &mut pending, &mut x);
                assert!(pending.is_empty(), "predict applies the held terms");
            }
        }
        pending.flush(&mut p, &mut x);
        (p, x, most_held)
    }

    #[test]
    fn held_downdates_equal_immediate_ones_whatever_the_buffer_size() {
        let (p1, x1, held_1) = run_sequence::<1>();
        assert_eq!(
            held_1, 1,
            "two-component updates pass through a one-term buffer"
        );
        // 5: a group of four terms and one left over; 12 and 16: more than 8 terms held, so
        // every fixed-size pass of `apply` and `correct` in turn.
        for (p, x, held, most) in [
            (run_sequence::<2>(), 2),
            (run_sequence::<3>(), 3),
            (run_sequence::<5>(), 5),
            (run_sequence::<12>(), 9),
            (run_sequence::<16>(), 9),
        ]
        .map(|((p, x, held), most)| (p, x, held, most))
        {
            assert!(held >= most, "{held} terms held, expected at least {most}");
            close(&unpack(&p), &unpack(&p1));
            for i in 0..N {
                assert!((x[i] - x1[i]).abs() < 1e-12, "x{i}");
            }
        }
    }

    #[test]
    fn joint_nis_rejects_indefinite_s() {
        assert_eq!(joint_nis(&[[1.0, 2.0], [2.0, 1.0]], &[1.0, 1.0]), None);
        let nis = joint_nis(&[[4.0, 0.0], [0.0, 1.0]], &[2.0, 1.0]).expect("spd");
        assert!((nis - 2.0).abs() < 1e-15);
    }
}
