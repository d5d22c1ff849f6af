//! # nav-model
//!
//! Error models for INS, GNSS and optical sensors, declared in RON, with an expression language
//! that reads like the textbook, composition of reusable block files, class and target profiles,
//! and validation whose diagnostics point at `file:line:col` and say what to do.
//!
//! ```no_run
//! let model = nav_model::load_model("models/tactical.ron").expect("a valid model");
//! assert_eq!(model.n_states(), 19 + 2 + 3 * 8);
//! ```
//!
//! The file format is described in `docs/model-format.md`; [`schema`] holds its serde types,
//! [`expr`] the expression language, [`resolve`] the loading and checking, and [`Model`] the
//! result that nav-synth consumes.
#![forbid(unsafe_code)]

pub mod diagnostic;
pub mod expr;
mod load;
pub mod model;
pub mod report;
pub mod resolve;
pub mod schema;
pub mod source;
pub mod target;
pub mod units;

pub use diagnostic::{Diagnostic, Diagnostics};
pub use model::*;
pub use resolve::{load_model, load_model_str, MAX_REPEAT};
pub use target::{builtin_targets, find_target, Target};
