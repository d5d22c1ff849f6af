//! Proves that the generated host (f64) tactical filter equals the nav-synth IR interpreter and
//! a dense nalgebra reference EKF to 1e-9 relative, over 1000 random steps with random
//! updates, slot initialisations and drops; and that a rejected update, a NaN input, a bad
//! time step or a bad slot leaves the generated filter bit for bit unchanged.
//!
//! Three implementations see the same inputs, `dt` and measured values:
//! - the generated filter (`navsynth_tests::generated::tactical_host`, made by build.rs through
//!   `nav_codegen::Builder`), which runs freely over the whole run;
//! - the IR interpreter (`nav_synth::synthesize` + `Program::interpret`, inputs by the names of
//!   docs/filter-ir.md), run twice: from the generated filter's prior of each call (one-call
//!   check) and as its own free-running trajectory (whole-run check);
//! - the dense reference EKF: numeric F, G, H and h(nominal) from graph-evaluating
//!   `nav_synth::derive::derive`, everything else (Phi, Qd per the model's discretisation,
//!   P' = Phi P Phi^T + Qd, textbook sequential scalar update, slot reset T P T^T + E A E^T)
//!   computed in nalgebra from the generated filter's prior of each call.
//!
//! Comparison (as nav-synth's ir_vs_dense): |a - b| <= 1e-9 max(|a|, |b|, scale); for P(i, j)
//! scale = sqrt(P_ii P_jj) of the prior or of the result, whichever is larger; for x_i,
//! sqrt(P_ii); for an innovation, the square root of its variance plus a rounding floor of
//! 8 eps (|z| + |h|) (a pseudorange innovation is a difference of two 2e7 m numbers).

#[path = "common/mod.rs"]
mod common;

use navsynth_tests::generated::tactical_host as gen;

include!("equivalence/body.rs");
