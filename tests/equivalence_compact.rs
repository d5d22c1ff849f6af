//! The equivalence proof of tests/equivalence.rs for the compact form: the tactical filter
//! generated for `host-compact` (f64; model-specific arithmetic straight-line, covariance
//! algebra in `nav_runtime::packed`, one function shared by the 8 landmark slots) equals the
//! nav-synth IR interpreter and the dense nalgebra reference EKF to 1e-9 relative over 1000
//! random steps with random updates, slot initialisations and drops, and a rejected update, a
//! NaN input, a bad time step or a bad slot leaves it bit for bit unchanged. Same body, same
//! seed, same tolerance as the unrolled proof; see tests/equivalence.rs for the method.

#[path = "common/mod.rs"]
mod common;

use navsynth_tests::generated::tactical_host_compact as gen;

include!("equivalence/body.rs");
