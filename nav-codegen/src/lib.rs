//! # nav-codegen
//!
//! Turns the filter-step IR from `nav-synth` into a standalone `no_std` crate for a target MCU
//! (lands with issue 3/7).
#![forbid(unsafe_code)]
