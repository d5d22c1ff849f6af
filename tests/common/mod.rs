//! Test fixtures shared by the end-to-end proofs of the generated filters: nav-synth's own
//! proof fixtures (nav-synth/tests/common/: realistic random operating points of a model, graph
//! evaluation of a `Derivation` by variable name, and the dense nalgebra reference EKF),
//! included as they are, so the generated crates are held to the same independent oracle.
//! Each test binary uses a subset, so unused-item warnings are silenced for this module only.
#![allow(dead_code)]

#[path = "../../nav-synth/tests/common/mod.rs"]
mod synth_fixtures;
// Not every test binary uses the dense reference.
#[allow(unused_imports)]
pub use synth_fixtures::dense::*;
#[allow(unused_imports)]
pub use synth_fixtures::ir::*;
pub use synth_fixtures::*;
