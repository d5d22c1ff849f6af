//! # nav-synth
//!
//! The method of synthesis: from a checked `nav-model` model, derive the Jacobians F, G, H
//! (by differentiating the model's physical expressions, never from hand-written matrices),
//! simplify them with egg, discretise to Phi and Qd, find the structure of every matrix and of
//! P, and emit one straight-line program (SSA, shared sub-expressions) per filter function.
//!
//! ```no_run
//! let model = nav_model::load_model("models/tactical.ron").unwrap();
//! let synthesis = nav_synth::synthesize(&model, &nav_synth::SynthOptions::default()).unwrap();
//! for f in &synthesis.functions {
//!     println!("{}: {}", f.name, f.op_counts());
//! }
//! ```
//!
//! Modules: [`graph`] (hash-consed scalar DAG), [`diff`] (chain rule), [`simplify`] (egg),
//! [`lower`] (model expressions to the DAG), [`derive`](mod@derive) (linearisation), [`step`]
//! (discretisation, structure of P, filter programs), [`program`] (the IR and its
//! interpreter), [`structure`] (patterns), [`stats`] (figures for reports).
#![forbid(unsafe_code)]
// Matrix algebra indexes rows and columns by number, as the equations do.
#![allow(clippy::needless_range_loop)]

pub mod compact;
pub mod derive;
pub mod diff;
pub mod graph;
pub mod lower;
pub mod program;
pub mod simplify;
pub mod stats;
pub mod step;
pub mod structure;
pub mod synthesis;

pub use derive::{SynthError, SynthOptions};
pub use step::synthesize;
pub use synthesis::{FilterFunction, FunctionKind, Structure, Synthesis};
