//! # nav-sim
//!
//! Flight and sensor simulation for navsynth filters: a RON scenario schema ([`scenario`]), a
//! smooth truth trajectory on the WGS-84 ellipsoid ([`trajectory`]), IMU increments with a class
//! profile's errors ([`imu`], [`profile`]), a GPS constellation with pseudoranges and rates
//! ([`gnss`]), landmark observations through the collinearity equation ([`camera`]), a
//! barometric altimeter ([`altimeter`]), a time-ordered [`stream::SensorStream`] of all of them,
//! and the error/consistency [`metrics`] that judge a filter.
//!
//! Everything is deterministic for a given scenario and run seed; all randomness goes through
//! ChaCha8 generators on separate streams per sensor, so adding a sensor does not change the
//! noise another one sees.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod altimeter;
pub mod camera;
pub mod closed_loop;
pub mod error;
pub mod filters;
pub mod gnss;
pub mod imu;
pub mod integrity_score;
pub mod log_writer;
pub mod metrics;
pub mod monte_carlo;
pub mod plots;
pub mod profile;
pub mod random;
pub mod scenario;
pub mod signal;
pub mod stream;
pub mod trajectory;

pub use error::SimError;
pub use profile::SensorProfile;
pub use scenario::Scenario;
pub use stream::{SensorEvent, SensorStream};
pub use trajectory::{Trajectory, TruthState};
