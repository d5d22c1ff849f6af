//! What every importer produces for the GNSS solution: epochs of per-satellite measurements
//! with the satellite's state at transmit time (from a broadcast ephemeris, or as the log
//! supplies it), so that the solver never needs to know where the data came from.

use crate::time::GpsTime;
use nav_runtime::gnss::SatelliteState;

/// A satellite of any constellation: system letter (RINEX convention: `G` GPS, `R` GLONASS,
/// `E` Galileo, `C` BeiDou, `J` QZSS, `S` SBAS, `I` NavIC) and number.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SatelliteId {
    /// System letter.
    pub system: char,
    /// Satellite number within the system (PRN, slot, SVID).
    pub number: u16,
}

impl std::fmt::Display for SatelliteId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}{:02}", self.system, self.number)
    }
}

/// One satellite's measurements in an epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SatelliteMeasurement {
    /// Which satellite.
    pub id: SatelliteId,
    /// Its state at the signal's transmit time, in the Earth-fixed frame of that time (the
    /// solver rotates it into the reception-time frame).
    pub satellite: SatelliteState,
    /// Pseudorange, m, with any delays the log supplied already removed (logs without them
    /// leave the atmosphere to the runtime's models, see [`crate::solver::SolverConfig`]).
    pub pseudorange_m: f64,
    /// Pseudorange rate, m/s (from Doppler), if measured.
    pub pseudorange_rate_mps: Option<f64>,
    /// Standard deviation of the pseudorange reported by the receiver, m, if any.
    pub reported_sigma_m: Option<f64>,
}

/// One epoch of GNSS measurements.
#[derive(Clone, Debug, PartialEq)]
pub struct GnssEpoch {
    /// Receiver time tag (GPS time scale, receiver clock).
    pub time: GpsTime,
    /// The satellites.
    pub satellites: Vec<SatelliteMeasurement>,
}

/// A measurement the importer could not turn into a [`SatelliteMeasurement`], counted and
/// reported instead of silently dropped.
#[derive(Clone, Debug, PartialEq)]
pub struct SkippedMeasurement {
    /// When.
    pub time: GpsTime,
    /// Which satellite.
    pub id: SatelliteId,
    /// Why.
    pub reason: String,
}

/// The GPS L1 carrier wavelength, m (c / 1575.42 MHz): Doppler in Hz times minus this is the
/// pseudorange rate.
pub const GPS_L1_WAVELENGTH_M: f64 = nav_runtime::gnss::SPEED_OF_LIGHT / 1_575.42e6;
