//! The result of synthesis: everything codegen and reports need about one filter, as data.
//! See `docs/filter-ir.md` for the naming contract of the programs.

use crate::program::{OpCounts, Program};
use crate::structure::Pattern;

/// A synthesised filter.
#[derive(Clone, Debug)]
pub struct Synthesis {
    /// The checked model it came from.
    pub model: nav_model::Model,
    /// Number of error states.
    pub n: usize,
    /// Structure of the derived matrices and of P.
    pub structure: Structure,
    /// One straight-line program per filter function.
    pub functions: Vec<FilterFunction>,
    /// The compact (looped) form, or why the model has none.
    pub compact: Result<crate::compact::Compact, String>,
}

/// Sparsity of the derived matrices.
#[derive(Clone, Debug)]
pub struct Structure {
    /// Continuous dynamics Jacobian F (n x n).
    pub f: Pattern,
    /// Discrete transition Phi (n x n).
    pub phi: Pattern,
    /// Continuous process noise G Q G^T (n x n).
    pub q: Pattern,
    /// Discrete process noise Qd (n x n).
    pub qd: Pattern,
    /// Measurement Jacobian per measurement (dim x n), in `model.measurements` order.
    pub h: Vec<Pattern>,
    /// Entries of P that can ever be nonzero (closure under predict, updates and landmark
    /// initialisation), symmetric.
    pub p: Pattern,
    /// Entries of P that predict can change (the rest are copied unchanged).
    pub p_predict_changes: Pattern,
}

/// What a filter function does.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FunctionKind {
    /// Covariance (and state) propagation over `dt`.
    Predict,
    /// Sequential scalar updates of one measurement (index into `model.measurements`).
    Update {
        /// Index of the measurement.
        measurement: usize,
    },
    /// Map-building initialisation of a landmark slot.
    InitMapBuilding {
        /// Index into `model.slots`.
        block: usize,
        /// Slot number, 1-based.
        slot: u32,
    },
    /// Map-based initialisation of a landmark slot.
    InitMapBased {
        /// Index into `model.slots`.
        block: usize,
        /// Slot number, 1-based.
        slot: u32,
    },
    /// Forgetting a landmark slot.
    Drop {
        /// Index into `model.slots`.
        block: usize,
        /// Slot number, 1-based.
        slot: u32,
    },
}

/// One filter function as a straight-line program.
#[derive(Clone, Debug)]
pub struct FilterFunction {
    /// Function name (`predict`, `update_pseudorange`, `update_landmark_3`, ...).
    pub name: String,
    /// What it does.
    pub kind: FunctionKind,
    /// The program (inputs and outputs named as in `docs/filter-ir.md`).
    pub program: Program,
}

impl FilterFunction {
    /// Operation counts of the program.
    pub fn op_counts(&self) -> OpCounts {
        self.program.op_counts()
    }
}
