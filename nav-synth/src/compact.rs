//! The compact form of a filter: only the model-specific numbers of each step as straight-line
//! programs (entries of Phi and Qd, rows of H with the predicted measurement, the slot
//! initialisation Jacobian), plus the structure that nav-runtime's packed-covariance loops
//! (`nav_runtime::packed`) need to do the covariance algebra.
//!
//! Code generated from it is a fraction of the size of the unrolled form (whose covariance
//! algebra is written out entry by entry), for targets where flash matters more than the last
//! cycle. Program naming (see `docs/filter-ir.md`): `phi.<i>_<l>`, `qd.<i>_<j>` (predict),
//! `h.<k>_<j>`, `pred.<k>` (updates: row `k` of H, column `j`; measurement predicted at the
//! nominal state), `jac.<a>_<l>`, `jn.<a>_<b>` (slot initialisation: Jacobian row `a`, column
//! `l`; initialisation noise `N N^T`, `a <= b`).

use nav_model::Model;

use crate::derive::{Derivation, SynthError};
use crate::graph::{NodeId, VarId};
use crate::program::Program;

/// The compact form of a synthesised filter.
#[derive(Clone, Debug)]
pub struct Compact {
    /// Predict.
    pub predict: CompactPredict,
    /// One per measurement, in `model.measurements` order.
    pub updates: Vec<CompactUpdate>,
    /// One per slot with a map-building initialisation.
    pub inits: Vec<CompactInit>,
}

/// Predict: `x <- Phi x`, `P <- Phi P Phi^T + Qd`.
#[derive(Clone, Debug)]
pub struct CompactPredict {
    /// Rows of Phi that are not rows of the identity, ascending.
    pub rows: Vec<usize>,
    /// Structural nonzero columns of each of those rows, ascending (values `phi.<i>_<l>`).
    pub cols: Vec<Vec<usize>>,
    /// Structural nonzeros of Qd's upper triangle (values `qd.<i>_<j>`).
    pub qd: Vec<(usize, usize)>,
    /// Inputs: the step inputs and `dt`.
    pub program: Program,
}

/// One measurement: its H rows (nonzeros), noise and predicted value.
#[derive(Clone, Debug)]
pub struct CompactUpdate {
    /// Index into `model.measurements`.
    pub measurement: usize,
    /// Nonzero columns of each row of H, ascending (values `h.<k>_<j>`).
    pub support: Vec<Vec<usize>>,
    /// Noise variance of each component.
    pub r: Vec<f64>,
    /// Inputs: the step inputs and the measurement's inputs; outputs `h.*` and `pred.*`.
    pub program: Program,
}

/// Map-building initialisation of one slot.
#[derive(Clone, Debug)]
pub struct CompactInit {
    /// Index into `model.slots`.
    pub block: usize,
    /// Slot number, 1-based.
    pub slot: u32,
    /// The slot's states.
    pub states: Vec<usize>,
    /// Nonzero columns (states outside the slot) of each Jacobian row (values `jac.<a>_<l>`).
    pub support: Vec<Vec<usize>>,
    /// Inputs: the step inputs and the initialisation inputs; outputs `jac.*` and `jn.*`.
    pub program: Program,
}

/// Builds the compact form from a derivation and its discretisation.
pub(crate) fn compact(
    d: &mut Derivation,
    model: &Model,
    phi: &[Vec<NodeId>],
    qd: &[Vec<NodeId>],
    step_vars: &[VarId],
) -> Result<Compact, SynthError> {
    let n = d.n;
    let g = &mut d.graph;
    let one = g.one();
    let dt = g.var("dt");
    let dt_var = g.as_var(dt).expect("dt is a variable");

    // ---- predict
    let mut rows = Vec::new();
    let mut cols = Vec::new();
    let mut outputs = Vec::new();
    for (i, row) in phi.iter().enumerate() {
        let nz: Vec<usize> = (0..n).filter(|&l| !g.is_zero(row[l])).collect();
        if nz == [i] && row[i] == one {
            continue;
        }
        for &l in &nz {
            outputs.push((format!("phi.{i}_{l}"), row[l]));
        }
        rows.push(i);
        cols.push(nz);
    }
    let mut qd_entries = Vec::new();
    for (i, row) in qd.iter().enumerate() {
        for (j, &v) in row.iter().enumerate().skip(i) {
            if !g.is_zero(v) {
                outputs.push((format!("qd.{i}_{j}"), v));
                qd_entries.push((i, j));
            }
        }
    }
    let mut inputs = step_vars.to_vec();
    inputs.push(dt_var);
    let predict = CompactPredict {
        rows,
        cols,
        qd: qd_entries,
        program: Program::new(g, &inputs, &outputs).map_err(program_error)?,
    };

    // ---- updates
    let mut updates = Vec::new();
    for (mi, md) in d.measurements.iter().enumerate() {
        let mut outputs = Vec::new();
        let mut support = Vec::new();
        for (k, hrow) in md.h.iter().enumerate() {
            let s: Vec<usize> = (0..n).filter(|&j| !g.is_zero(hrow[j])).collect();
            for &j in &s {
                outputs.push((format!("h.{k}_{j}"), hrow[j]));
            }
            outputs.push((format!("pred.{k}"), md.predicted[k]));
            support.push(s);
        }
        let mut inputs = step_vars.to_vec();
        for name in &md.input_vars {
            let v = g.var(name);
            inputs.push(g.as_var(v).expect("variable"));
        }
        updates.push(CompactUpdate {
            measurement: mi,
            support,
            r: md.r.clone(),
            program: Program::new(g, &inputs, &outputs).map_err(program_error)?,
        });
    }
    debug_assert_eq!(updates.len(), model.measurements.len());

    // ---- slot initialisation
    let mut inits = Vec::new();
    for init in &d.inits {
        let in_slot = |c: usize| init.states.contains(&c);
        let mut outputs = Vec::new();
        let mut support = Vec::new();
        for (a, jrow) in init.j.iter().enumerate() {
            let s: Vec<usize> = (0..n)
                .filter(|&l| !in_slot(l) && !g.is_zero(jrow[l]))
                .collect();
            for &l in &s {
                outputs.push((format!("jac.{a}_{l}"), jrow[l]));
            }
            support.push(s);
        }
        let m = init.states.len();
        for a in 0..m {
            for b in a..m {
                let pairs: Vec<(NodeId, NodeId)> = init.j_noise[a]
                    .iter()
                    .zip(&init.j_noise[b])
                    .filter(|(x, y)| !g.is_zero(**x) && !g.is_zero(**y))
                    .map(|(&x, &y)| (x, y))
                    .collect();
                let terms: Vec<NodeId> = pairs.into_iter().map(|(x, y)| g.mul(x, y)).collect();
                let v = g.sum(terms);
                outputs.push((format!("jn.{a}_{b}"), v));
            }
        }
        let mut inputs = step_vars.to_vec();
        inputs.extend(init.input_vars.iter().filter_map(|name| g.var_id(name)));
        inits.push(CompactInit {
            block: init.block,
            slot: init.slot,
            states: init.states.clone(),
            support,
            program: Program::new(g, &inputs, &outputs).map_err(program_error)?,
        });
    }
    Ok(Compact {
        predict,
        updates,
        inits,
    })
}

fn program_error(e: crate::program::ProgramError) -> SynthError {
    SynthError {
        message: format!("building a compact filter program failed: {e:?}"),
        help: "the compact form needs H, Phi, Qd and the initialisation Jacobian to depend on \
               inputs only (not on the error state); use `unroll: Full` for this model"
            .into(),
    }
}
