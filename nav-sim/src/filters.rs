//! The filters navsynth generated for the shipped class profiles (`build.rs`, target
//! `host-compact`), as modules: `navigation`, `tactical`, `mems`.

/// models/navigation.ron (navigation-grade INS, 45 states), f64, compact form.
#[allow(missing_docs, clippy::all)]
pub mod navigation {
    include!(concat!(env!("OUT_DIR"), "/navigation/filter.rs"));
    include!(concat!(env!("OUT_DIR"), "/navigation/fingerprint.rs"));
}
/// models/tactical.ron (tactical-grade INS, 45 states), f64, compact form.
#[allow(missing_docs, clippy::all)]
pub mod tactical {
    include!(concat!(env!("OUT_DIR"), "/tactical/filter.rs"));
    include!(concat!(env!("OUT_DIR"), "/tactical/fingerprint.rs"));
}
/// models/mems.ron (MEMS INS, 45 states), f64, compact form.
#[allow(missing_docs, clippy::all)]
pub mod mems {
    include!(concat!(env!("OUT_DIR"), "/mems/filter.rs"));
    include!(concat!(env!("OUT_DIR"), "/mems/fingerprint.rs"));
}
