//! GNSS measurement prediction for a tightly coupled filter: GPS broadcast ephemeris, the
//! broadcast ionosphere and a standard troposphere, and predicted pseudorange / pseudorange
//! rate from the INS position and velocity.
//!
//! Times are GPS seconds of week in `f64`: a time of week reaches 604 800 s, where an `f32`
//! resolves only 0.06 s (240 m of satellite motion), so time never goes through [`crate::math::Real`].

pub mod atmosphere;
pub mod ephemeris;
pub mod prediction;
#[cfg(test)]
mod test_data;

pub use atmosphere::{saastamoinen_delay, saastamoinen_delay_with_weather, KlobucharParameters};
pub use ephemeris::{GpsEphemeris, SatelliteState};
pub use prediction::{
    predict_measurement, satellite_at_transmit_from_pseudorange,
    satellite_at_transmit_from_receiver, PredictedMeasurement, PredictionConfig, ReceiverEpoch,
};

use crate::geodesy::GeodesyError;

/// Speed of light in vacuum, m/s (exact by the SI definition; the value IS-GPS-200 uses).
pub const SPEED_OF_LIGHT: f64 = 299_792_458.0;
/// Earth's gravitational constant for GPS orbits, m^3/s^2 (IS-GPS-200 table 20-IV; differs from
/// WGS-84's refined 3.986004418e14, and the broadcast elements are fitted with this value).
pub const GPS_MU: f64 = 3.986_005e14;
/// Earth rotation rate used by the GPS ephemeris, rad/s (IS-GPS-200 table 20-IV).
pub const GPS_OMEGA_E: f64 = 7.292_115_146_7e-5;
/// Relativistic clock constant `F = -2 sqrt(mu) / c^2`, s/m^(1/2) (IS-GPS-200 20.3.3.3.3.1).
pub const GPS_RELATIVISTIC_F: f64 = -4.442_807_633e-10;
/// The value of pi that IS-GPS-200 prescribes for semicircle conversions (20.3.3.4.3).
// Deliberately the interface specification's 14-digit value, not `core::f64::consts::PI`.
#[allow(clippy::approx_constant)]
pub const GPS_PI: f64 = 3.141_592_653_589_8;
/// Seconds in a GPS week.
pub const SECONDS_PER_WEEK: f64 = 604_800.0;
/// Half a GPS week: time differences are wrapped into `[-HALF_WEEK, HALF_WEEK]`.
pub const HALF_WEEK: f64 = 302_400.0;

/// Why a GNSS computation was refused. Every public GNSS function returns this instead of
/// panicking or silently producing NaN.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GnssError {
    /// An input (time, position, pseudorange, element) was NaN or infinite.
    NonFinite,
    /// Ephemeris elements outside their physical range (eccentricity not in `[0, 1)`,
    /// `sqrt(A)` not positive).
    InvalidEphemeris,
    /// The requested time lies further than [`ephemeris::MAX_EPHEMERIS_AGE_S`] from the
    /// ephemeris reference time; the orbit fit is not valid there.
    EphemerisOutOfFit {
        /// Time from the ephemeris reference time, s (after week wrapping).
        age_s: f64,
    },
    /// Kepler's equation did not converge (cannot happen for `e < 1`; kept as a guard).
    KeplerNoConvergence,
    /// The transmit-time (signal travel time) iteration did not converge.
    TravelTimeNoConvergence,
    /// The satellite is below the configured elevation mask.
    BelowElevationMask {
        /// The satellite's elevation, radians.
        elevation_rad: f64,
    },
    /// The troposphere model was asked for a height outside its validity range.
    HeightOutOfRange,
    /// A pseudorange outside the plausible range for a GNSS signal.
    ImplausiblePseudorange,
    /// A geodesy step failed (receiver inside the Earth, coincident points, ...).
    Geodesy(GeodesyError),
}

impl From<GeodesyError> for GnssError {
    fn from(e: GeodesyError) -> Self {
        Self::Geodesy(e)
    }
}

impl core::fmt::Display for GnssError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite => write!(f, "GNSS input is NaN or infinite"),
            Self::InvalidEphemeris => write!(f, "ephemeris elements outside their physical range"),
            Self::EphemerisOutOfFit { age_s } => {
                write!(f, "ephemeris used {age_s} s from its reference time")
            }
            Self::KeplerNoConvergence => write!(f, "Kepler's equation did not converge"),
            Self::TravelTimeNoConvergence => write!(f, "signal travel time did not converge"),
            Self::BelowElevationMask { elevation_rad } => write!(
                f,
                "satellite at elevation {} deg is below the mask",
                elevation_rad.to_degrees()
            ),
            Self::HeightOutOfRange => write!(f, "height outside the troposphere model's range"),
            Self::ImplausiblePseudorange => write!(f, "pseudorange outside the plausible range"),
            Self::Geodesy(e) => write!(f, "geodesy: {e}"),
        }
    }
}

impl core::error::Error for GnssError {}

/// Wrap a difference of GPS times of week into `[-HALF_WEEK, HALF_WEEK]`, so that an
/// ephemeris from the end of one week evaluates correctly at the start of the next
/// (IS-GPS-200 20.3.3.4.3: "t_k shall be the actual total time difference ... accounting for
/// beginning or end of week crossovers").
pub fn wrap_week_seconds(dt: f64) -> f64 {
    if dt > HALF_WEEK {
        dt - SECONDS_PER_WEEK
    } else if dt < -HALF_WEEK {
        dt + SECONDS_PER_WEEK
    } else {
        dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn week_wrap() {
        assert_eq!(wrap_week_seconds(100.0), 100.0);
        assert_eq!(wrap_week_seconds(604_700.0), -100.0);
        assert_eq!(wrap_week_seconds(-604_700.0), 100.0);
        assert_eq!(wrap_week_seconds(HALF_WEEK), HALF_WEEK);
    }

    #[test]
    fn relativistic_constant_is_minus_two_sqrt_mu_over_c_squared() {
        let f = -2.0 * GPS_MU.sqrt() / (SPEED_OF_LIGHT * SPEED_OF_LIGHT);
        assert!((f - GPS_RELATIVISTIC_F).abs() < 1e-18);
    }
}
