//! # nav-synth
//!
//! The method of synthesis: from a `nav-model` model, derive the Jacobians F, G, H, the
//! discretised Phi and Qd, the structure of every matrix and of P, and one straight-line program
//! for a filter step.
#![forbid(unsafe_code)]

pub mod diff;
pub mod graph;
pub mod program;
pub mod simplify;
