//! The crate's error type: every fallible simulation call returns a [`SimError`] value.

use nav_runtime::camera::CameraError;
use nav_runtime::geodesy::GeodesyError;
use nav_runtime::gnss::GnssError;
use nav_runtime::ins::InsError;

use crate::scenario::ScenarioError;

/// Why a simulation step or setup was refused.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario failed validation or could not be read.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A sensor profile could not be built from a model.
    #[error("sensor profile: {0}")]
    Profile(String),
    /// A time outside the trajectory's span was requested.
    #[error("time {time_s} s is outside the trajectory [0, {duration_s}] s")]
    TimeOutOfRange {
        /// The requested time (s from the scenario start).
        time_s: f64,
        /// The trajectory's duration (s).
        duration_s: f64,
    },
    /// The trajectory left the region where the local-level frame is defined.
    #[error("trajectory reaches latitude {latitude_deg} deg; keep it within +-85 deg")]
    LatitudeOutOfRange {
        /// The offending latitude in degrees.
        latitude_deg: f64,
    },
    /// A geodesy computation of nav-runtime failed.
    #[error("geodesy: {0}")]
    Geodesy(#[from] GeodesyError),
    /// A GNSS computation of nav-runtime failed.
    #[error("gnss: {0}")]
    Gnss(#[from] GnssError),
    /// A camera computation of nav-runtime failed.
    #[error("camera: {0}")]
    Camera(#[from] CameraError),
    /// An INS computation of nav-runtime failed.
    #[error("ins: {0}")]
    Ins(#[from] InsError),
    /// A metric was asked of inputs it cannot judge (wrong sizes, a covariance that is not
    /// positive definite, ...).
    #[error("metrics: {0}")]
    Metrics(String),
    /// The navigation loop (nav-runtime's navigator) failed.
    #[error("navigation: {0}")]
    Navigation(String),
    /// A plot could not be drawn or written.
    #[error("plot {0}")]
    Plot(String),
}
