//! The filters navsynth generated for the replay (`build.rs`): the static receiver and the
//! moving receiver and the EuRoC MAV, each for `host-compact` (f64) and `cortex-m4f` (f32, the
//! firmware's arithmetic on the host).

/// models/static-gnss.ron, f64 (host-compact).
#[allow(missing_docs, clippy::all)]
pub mod static_f64 {
    include!(concat!(
        env!("OUT_DIR"),
        "/static-gnss-host-compact/filter.rs"
    ));
}
/// models/static-gnss.ron, f32 (cortex-m4f).
#[allow(missing_docs, clippy::all)]
pub mod static_f32 {
    include!(concat!(
        env!("OUT_DIR"),
        "/static-gnss-cortex-m4f/filter.rs"
    ));
}
/// models/gnss-pv.ron, f64 (host-compact).
#[allow(missing_docs, clippy::all)]
pub mod pv_f64 {
    include!(concat!(env!("OUT_DIR"), "/gnss-pv-host-compact/filter.rs"));
}
/// models/gnss-pv.ron, f32 (cortex-m4f).
#[allow(missing_docs, clippy::all)]
pub mod pv_f32 {
    include!(concat!(env!("OUT_DIR"), "/gnss-pv-cortex-m4f/filter.rs"));
}
/// models/euroc-mav.ron (the EuRoC MAV: ADIS16448 INS and cam0, 8 landmark slots), f64
/// (host-compact).
#[allow(missing_docs, clippy::all)]
pub mod euroc_f64 {
    include!(concat!(
        env!("OUT_DIR"),
        "/euroc-mav-host-compact/filter.rs"
    ));
}
/// models/euroc-mav.ron, f32 (cortex-m4f).
#[allow(missing_docs, clippy::all)]
pub mod euroc_f32 {
    include!(concat!(env!("OUT_DIR"), "/euroc-mav-cortex-m4f/filter.rs"));
}
