//! # nav-replay
//!
//! Post-processing of recorded data through navsynth-generated filters, the way a firmware
//! would run them: importers for data nobody here made, the GNSS-only solution loop for
//! receivers without an INS, and error statistics against truth.
//!
//! - Importers: RINEX 2.x/3.x observation and GPS navigation files ([`rinex`]), the Android
//!   Decimeter Challenge 2021 derived CSV and 2022 device_gnss CSV (with pseudorange rates),
//!   each with its ground truth ([`android`]), EuRoC V1_01_easy IMU,
//!   feature tracks and Vicon truth into navlog ([`euroc`]), navsynth's own replay
//!   log, navlog, in both directions ([`navlog`]); [`source`] picks one by the file's content.
//!   All of them produce [`measurement::GnssEpoch`]s; what they cannot use is a counted,
//!   reported skip, and malformed input is an error naming file, line and fix.
//! - [`solver`]: the loop around a generated filter of `models/static-gnss.ron` or
//!   `models/gnss-pv.ron` (generated at build time by `build.rs`, f64 `host-compact` and f32
//!   `cortex-m4f`): f64 prediction with broadcast ephemeris, Klobuchar and Saastamoinen from
//!   `nav_runtime::gnss`, fault detection and exclusion from `nav_runtime::integrity`,
//!   sequential updates with closed-loop feedback; [`spp`] gives its first fix.
//! - [`run`] runs a log through the f64 or the f32 code and compares the two; [`summary`] and
//!   [`report`] turn solutions into the figures, the CSV and the summary `navsynth replay`
//!   prints.
//!
//! Data flow stays one way: this crate uses nav-model (to check the model a user names),
//! nav-codegen (at build time) and nav-runtime; nothing depends on it but the command line.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod android;
pub mod euroc;
pub mod filters;
pub mod measurement;
pub mod navlog;
pub mod report;
pub mod rinex;
pub mod run;
pub mod solver;
pub mod source;
pub mod spp;
pub mod summary;
pub mod time;
