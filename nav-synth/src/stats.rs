//! Figures for reports: sizes, nonzeros, op counts per function, and for one 10 Hz cycle the
//! IR's op count beside a dense EKF and the structural lower bound.
//!
//! - **Dense EKF**: the same filter (predict, then the same sequential scalar updates) with
//!   dense n x n matrices: Phi P Phi^T as two dense products (2 n^3 mul + 2 n^2 (n-1) add),
//!   `+ Qd` (n^2), `x' = Phi x` (2 n^2 - n); per scalar update `a = P h` (2 n^2 - n),
//!   `s = h a + r` (2 n), `1/s`, gain (n), innovation (2 n + 1), `x += K y` (2 n),
//!   `P -= K a^T` (2 n^2), NIS (3). It evaluates the same Jacobian entries as the IR (their
//!   cost is counted once, with sharing, for both).
//! - **Structural lower bound**: the same algebra over structural nonzeros only, with
//!   products by the constants +-1 free and nothing recomputed: what a careful hand-written
//!   sparse filter would do. The IR should be within 1.2x of it.

use std::fmt::Write;

use crate::program::OpCounts;
use crate::synthesis::{FunctionKind, Synthesis};

/// Op counts of one function beside the references.
#[derive(Clone, Debug)]
pub struct FunctionFigures {
    /// Function name.
    pub name: String,
    /// IR op counts.
    pub ir: OpCounts,
    /// Instructions of the IR (equal to `ir.total()`).
    pub instructions: usize,
    /// The same function in a dense EKF (predict and updates; `None` for slot functions).
    pub dense: Option<usize>,
    /// Its structural lower bound (predict and updates).
    pub lower_bound: Option<usize>,
}

/// One 10 Hz cycle: predict, `satellites` x (pseudorange + rate), `landmarks` landmark updates.
#[derive(Clone, Debug)]
pub struct CycleFigures {
    /// Satellites per cycle.
    pub satellites: usize,
    /// Landmarks per cycle.
    pub landmarks: usize,
    /// IR operations.
    pub ir: usize,
    /// Dense EKF operations.
    pub dense: usize,
    /// Structural lower bound.
    pub lower_bound: usize,
}

impl CycleFigures {
    /// IR / dense.
    pub fn dense_ratio(&self) -> f64 {
        self.ir as f64 / self.dense as f64
    }
    /// IR / lower bound.
    pub fn bound_ratio(&self) -> f64 {
        self.ir as f64 / self.lower_bound as f64
    }
}

/// Per-function figures.
pub fn functions(s: &Synthesis) -> Vec<FunctionFigures> {
    s.functions
        .iter()
        .map(|f| FunctionFigures {
            name: f.name.clone(),
            ir: f.op_counts(),
            instructions: f.program.instructions.len(),
            dense: compared(&f.kind).then(|| dense_ops(s, &f.kind, &f.name)),
            lower_bound: compared(&f.kind).then(|| bound_ops(s, &f.kind, &f.name)),
        })
        .collect()
}

/// Functions the dense EKF and the bound are modelled for.
fn compared(kind: &FunctionKind) -> bool {
    matches!(kind, FunctionKind::Predict | FunctionKind::Update { .. })
}

fn ops(s: &Synthesis, name: &str) -> usize {
    s.functions
        .iter()
        .find(|f| f.name == name)
        .map_or(0, |f| f.op_counts().total())
}

/// Cost of evaluating the distinct nonzero Jacobian entries of a function (shared with the
/// references): the IR's operations that do not read the covariance or the state.
fn jacobian_cost(s: &Synthesis, name: &str) -> usize {
    use crate::program::{Instruction, Operand};
    let Some(f) = s.functions.iter().find(|f| f.name == name) else {
        return 0;
    };
    let p = &f.program;
    // A temporary depends on P or x when any operand does.
    let mut tainted = vec![false; p.instructions.len()];
    let input_tainted: Vec<bool> = p
        .inputs
        .iter()
        .map(|i| i.name.starts_with('P') || i.name.starts_with('x') || i.name.starts_with("z."))
        .collect();
    let mut count = 0;
    for (t, ins) in p.instructions.iter().enumerate() {
        let dep = ins.operands().any(|o| match o {
            Operand::Input(i) => input_tainted[i as usize],
            Operand::Temp(k) => tainted[k as usize],
            Operand::Const(_) => false,
        });
        tainted[t] = dep;
        if !dep {
            count += 1;
        }
        let _ = matches!(ins, Instruction::Unary { .. });
    }
    count
}

/// Dense-EKF op count of a function.
fn dense_ops(s: &Synthesis, kind: &FunctionKind, name: &str) -> usize {
    let n = s.n;
    let jac = jacobian_cost(s, name);
    match kind {
        FunctionKind::Predict => jac + 2 * n * n * n + 2 * n * n * (n - 1) + n * n + 2 * n * n - n,
        FunctionKind::Update { measurement } => {
            let dim = s.model.measurements[*measurement].h.len();
            jac + dim * ((2 * n * n - n) + 2 * n + 1 + n + (2 * n + 1) + 2 * n + 2 * n * n + 3)
        }
        _ => jac,
    }
}

/// Structural lower bound of a function.
fn bound_ops(s: &Synthesis, kind: &FunctionKind, name: &str) -> usize {
    let jac = jacobian_cost(s, name);
    let p = &s.structure.p;
    let n = s.n;
    match kind {
        FunctionKind::Predict => {
            let phi = &s.structure.phi;
            // Identity entries of Phi cost nothing to multiply by; count products by the
            // off-diagonal nonzeros (diagonal entries of Phi are 1 + O(dt), so they do cost).
            let mut count = 0;
            let changes = &s.structure.p_predict_changes;
            let mut a_needed = vec![vec![false; n]; n];
            for i in 0..n {
                for j in i..n {
                    if changes.get(i, j) {
                        for k in phi.row(j) {
                            a_needed[i][k] = true;
                        }
                    }
                }
            }
            for (i, row) in a_needed.iter().enumerate() {
                for (k, &needed) in row.iter().enumerate() {
                    if needed {
                        let terms = phi.row(i).filter(|&l| p.get(l, k)).count();
                        let muls = phi
                            .row(i)
                            .filter(|&l| p.get(l, k) && !(l == i && is_unit_row(s, i)))
                            .count();
                        count += muls + terms.saturating_sub(1);
                    }
                }
            }
            for i in 0..n {
                for j in i..n {
                    if changes.get(i, j) {
                        let terms = phi.row(j).filter(|&k| a_needed[i][k]).count();
                        count +=
                            terms + terms.saturating_sub(1) + usize::from(s.structure.qd.get(i, j));
                    }
                }
            }
            jac + count
        }
        FunctionKind::Update { measurement } => {
            let h = &s.structure.h[*measurement];
            let mut count = 0;
            for k in 0..h.rows() {
                let supp: Vec<usize> = h.row(k).collect();
                let a_rows: Vec<usize> = (0..n)
                    .filter(|&i| supp.iter().any(|&j| p.get(i, j)))
                    .collect();
                for &i in &a_rows {
                    let t = supp.iter().filter(|&&j| p.get(i, j)).count();
                    count += 2 * t - 1;
                }
                let na = a_rows.len();
                // s, 1/s, gain, innovation, state, covariance, nis
                count += 2 * supp.len() + 1 + na + 2 * supp.len() + 1 + 2 * na + na * (na + 1) + 3;
            }
            jac + count
        }
        _ => jac,
    }
}

/// Whether Phi's row `i` is the identity row plus nothing (a state predict leaves alone).
fn is_unit_row(s: &Synthesis, i: usize) -> bool {
    s.structure.phi.row(i).count() == 1 && !s.structure.f.get(i, i)
}

/// Figures for one cycle of predict + `satellites` GNSS pairs + `landmarks` landmark updates.
pub fn cycle(s: &Synthesis, satellites: usize, landmarks: usize) -> CycleFigures {
    let mut ir = 0;
    let mut dense = 0;
    let mut bound = 0;
    let mut add = |name: &str, times: usize| {
        if let Some(f) = s.functions.iter().find(|f| f.name == name) {
            ir += times * ops(s, name);
            dense += times * dense_ops(s, &f.kind, name);
            bound += times * bound_ops(s, &f.kind, name);
        }
    };
    add("predict", 1);
    add("update_pseudorange", satellites);
    add("update_pseudorange_rate", satellites);
    let slots: Vec<String> = s
        .functions
        .iter()
        .filter(|f| f.name.starts_with("update_landmark_"))
        .map(|f| f.name.clone())
        .collect();
    for (k, name) in slots.iter().enumerate() {
        if k < landmarks {
            add(name, 1);
        }
    }
    CycleFigures {
        satellites,
        landmarks: landmarks.min(slots.len()),
        ir,
        dense,
        lower_bound: bound,
    }
}

/// The text `navsynth check --stats` prints.
pub fn report(s: &Synthesis) -> String {
    let mut out = String::new();
    let st = &s.structure;
    let n = s.n;
    let _ = writeln!(
        out,
        "synthesis: {} states, {} functions",
        n,
        s.functions.len()
    );
    let _ = writeln!(
        out,
        "nonzeros: F {} / {}, Phi {} / {}, Q {} / {}, Qd {} / {}",
        st.f.nnz(),
        n * n,
        st.phi.nnz(),
        n * n,
        st.q.nnz(),
        n * n,
        st.qd.nnz(),
        n * n
    );
    let _ = writeln!(
        out,
        "P: {} of {} upper-triangle entries can be nonzero (stored packed); predict changes {}",
        st.p.nnz_upper(),
        n * (n + 1) / 2,
        st.p_predict_changes.nnz_upper()
    );
    for (m, h) in s.model.measurements.iter().zip(&st.h) {
        let _ = writeln!(
            out,
            "  H[{}]: {} nonzeros in {} row(s)",
            m.name,
            h.nnz(),
            h.rows()
        );
    }
    let _ = writeln!(
        out,
        "\n{:<36} {:>8} {:>8} {:>8} {:>7} {:>6} {:>6} {:>10} {:>8}",
        "function", "ops", "mul", "add/sub", "div", "sqrt", "trig", "dense EKF", "bound"
    );
    for f in functions(s) {
        let o = f.ir;
        let _ = writeln!(
            out,
            "{:<36} {:>8} {:>8} {:>8} {:>7} {:>6} {:>6} {:>10} {:>8}",
            f.name,
            o.total(),
            o.mul,
            o.add + o.sub + o.neg,
            o.div,
            o.sqrt,
            o.trig,
            f.dense.map_or("-".to_string(), |v| v.to_string()),
            f.lower_bound.map_or("-".to_string(), |v| v.to_string())
        );
    }
    let slots = s
        .model
        .slots
        .iter()
        .map(|b| b.count as usize)
        .sum::<usize>();
    let c = cycle(s, 8, slots.min(8));
    let _ = writeln!(
        out,
        "\none {} Hz cycle (predict, {} satellites x 2 scalars, {} landmarks x 2 scalars):\n  IR ops {}\n  dense EKF ops {} (IR = {:.1} % of dense)\n  structural lower bound {} (IR = {:.2} x bound)",
        s.model.filter.rate_hz,
        c.satellites,
        c.landmarks,
        c.ir,
        c.dense,
        100.0 * c.dense_ratio(),
        c.lower_bound,
        c.bound_ratio()
    );
    let _ = writeln!(out, "\npattern of P ('#' may be nonzero):\n{}", st.p);
    out
}
