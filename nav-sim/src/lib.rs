//! # nav-sim
//!
//! Flight simulation, sensor simulation and metrics that prove navsynth's generated filters
//! (lands with issue 5/7).
#![forbid(unsafe_code)]
