//! The traits every navsynth-generated filter implements, so that runtime code (landmark
//! manager, integrity monitor, simulation and replay loops, firmware glue) is generic over
//! generated filters.
//!
//! A generated filter is an error-state Kalman filter: it holds the error state `x` and the
//! packed symmetric covariance `P`; the nominal solution lives in the INS ([`crate::ins`]),
//! and closed-loop correction moves the estimated errors into it and zeroes them here.
//!
//! Every fallible call returns an error value and, on error, leaves the filter bit-for-bit
//! unchanged. A measurement the gate rejects is an `Ok` outcome with `accepted == false` and
//! also changes nothing.

use crate::math::Real;

/// Why a filter call did nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterError {
    /// An input, measurement or time step was NaN or infinite.
    NonFinite,
    /// `dt` was not positive, or larger than the filter accepts.
    BadTimeStep,
    /// A landmark slot index was out of range.
    BadSlot,
    /// The computed innovation variance was not positive (numerically broken covariance).
    NotPositive,
    /// The update produced a non-finite value; it was discarded.
    Diverged,
}

impl core::fmt::Display for FilterError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            FilterError::NonFinite => "an input was NaN or infinite",
            FilterError::BadTimeStep => "the time step was not positive or too large",
            FilterError::BadSlot => "no such landmark slot",
            FilterError::NotPositive => "the innovation variance was not positive",
            FilterError::Diverged => "the update produced a non-finite value and was discarded",
        })
    }
}

/// What a measurement update did, for a measurement of `D` scalar components.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome<T, const D: usize> {
    /// Measured minus predicted, per component, in the prior.
    pub innovation: [T; D],
    /// Predicted variance of each innovation (H P H^T + R), in the prior.
    pub variance: [T; D],
    /// Joint normalised innovation squared (chi-square with `D` degrees of freedom when the
    /// filter is consistent).
    pub nis: T,
    /// Whether the gate accepted it (and the filter was updated).
    pub accepted: bool,
}

/// A generated error-state filter.
pub trait ErrorStateFilter {
    /// Scalar type (`f32` or `f64`, per target).
    type Real: Real;
    /// The per-step inputs the model declares (the INS solution and friends).
    type Inputs;
    /// Number of error states.
    const N_STATES: usize;
    /// State names, in state-vector order.
    const STATE_NAMES: &'static [&'static str];

    /// Propagate over `dt` seconds.
    fn predict(&mut self, inputs: &Self::Inputs, dt: Self::Real) -> Result<(), FilterError>;
    /// Error state `i` (`None` out of range).
    fn state(&self, i: usize) -> Option<Self::Real>;
    /// Covariance entry (i, j) (`None` out of range; structurally zero entries are zero).
    fn covariance(&self, i: usize, j: usize) -> Option<Self::Real>;
    /// Zero the whole error state (after closed-loop correction of everything it estimates).
    fn reset_state(&mut self);
    /// Completes the stored error state: a filter that holds part of its state step (a
    /// generated compact filter's block of grouped updates, `packed::Pending::settle`) adds it
    /// now, once, so that the reads that follow are plain. Reads are right without it; the
    /// closed loop calls it before reading everything. The provided default does nothing.
    fn settle_state(&mut self) {}
}

/// Filters whose model contains the source's 19-state INS error block: their estimate can be
/// fed back into the strapdown INS.
pub trait InsErrorFilter: ErrorStateFilter {
    /// The estimated INS errors, in [`crate::ins::Correction`]'s sign convention.
    fn ins_correction(&self) -> crate::ins::Correction<Self::Real>;
    /// Zero the INS error states after the correction was applied to the INS.
    fn reset_ins_errors(&mut self);
    /// Zero-velocity update while the vehicle is at rest (its true horizontal ground velocity
    /// is zero), for models that declare the `zero_velocity` measurement
    /// (`models/blocks/zero-velocity.ron`). Models without it keep this provided default,
    /// `Ok(None)`: no update, nothing changed.
    fn update_zero_velocity(
        &mut self,
        inputs: &Self::Inputs,
    ) -> Result<Option<Outcome<Self::Real, 2>>, FilterError> {
        let _ = inputs;
        Ok(None)
    }
    /// Whether the model estimates the vertical channel (`models/blocks/vertical-channel.ron`:
    /// height and vertical-velocity error states, altimeter updates). Then the runtime
    /// integrates the INS's vertical freely and feeds altimeter samples to
    /// [`Self::update_altimeter`]; otherwise (the default, `blocks/altitude-external.ron`) the
    /// altimeter's height goes into the INS as it is.
    const VERTICAL_CHANNEL: bool = false;
    /// Update with one barometric altitude sample `height` (m, the INS altitude's datum);
    /// `Ok(None)` for models without the vertical channel (the provided default).
    fn update_altimeter(
        &mut self,
        inputs: &Self::Inputs,
        height: Self::Real,
    ) -> Result<Option<Outcome<Self::Real, 1>>, FilterError> {
        let _ = (inputs, height);
        Ok(None)
    }
    /// Estimated vertical errors (height m, vertical velocity m/s; computed - true), zero for
    /// models without the vertical channel.
    fn vertical_errors(&self) -> (Self::Real, Self::Real) {
        (Self::Real::ZERO, Self::Real::ZERO)
    }
    /// The horizontal position and velocity errors of [`Self::ins_correction`] alone (east,
    /// north m; east, north m/s): what a GNSS prediction at the current estimate needs. The
    /// provided default reads them from `ins_correction`; generated filters read just those.
    fn horizontal_errors(&self) -> [Self::Real; 4] {
        let c = self.ins_correction();
        [
            c.position_east,
            c.position_north,
            c.velocity_east,
            c.velocity_north,
        ]
    }
}

/// Filters with GNSS receiver-clock states and pseudorange / pseudorange-rate updates.
pub trait GnssFilter: ErrorStateFilter {
    /// Update with one pseudorange. `r_sat` is the satellite position (ECEF, relative to the
    /// same origin as the INS position in the inputs); `innovation` is the measured minus the
    /// predicted pseudorange, predicted in f64 by [`crate::gnss`] (an f32 filter could not
    /// form a 2e7 m difference accurately) at the current estimate: the nominal corrected by
    /// the error state (the nominal itself after the closed loop zeroed it).
    fn update_pseudorange(
        &mut self,
        inputs: &Self::Inputs,
        r_sat: [Self::Real; 3],
        innovation: Self::Real,
    ) -> Result<Outcome<Self::Real, 1>, FilterError>;
    /// Update with one pseudorange rate (`innovation` = measured - predicted, m/s).
    fn update_pseudorange_rate(
        &mut self,
        inputs: &Self::Inputs,
        r_sat: [Self::Real; 3],
        v_sat: [Self::Real; 3],
        innovation: Self::Real,
    ) -> Result<Outcome<Self::Real, 1>, FilterError>;
    /// Estimated receiver clock error states: (range error m, range-rate error m/s), computed
    /// − true like every error state (the closed loop subtracts them from the nominal clock).
    fn clock_errors(&self) -> (Self::Real, Self::Real);
    /// Zero the clock error states after moving them into the nominal clock terms.
    fn reset_clock_errors(&mut self);
}

/// Filters with optical landmark slots.
pub trait LandmarkFilter: ErrorStateFilter {
    /// Number of landmark slots.
    const SLOTS: usize;
    /// Update slot `slot` with the normalised image point `z` of its landmark, whose reference
    /// position is `p_ref` (ECEF, relative to the local origin).
    fn update_landmark(
        &mut self,
        slot: usize,
        inputs: &Self::Inputs,
        p_ref: [Self::Real; 3],
        z: [Self::Real; 2],
    ) -> Result<Outcome<Self::Real, 2>, FilterError>;
    /// Map-building initialisation of `slot` at first sight of its landmark, from what the
    /// model's initialisation needs: the normalised image point `z` of that first sight, the
    /// terrain height `h_ground` (m, same datum as the INS altitude) under the landmark and the
    /// terrain's gradient `slope` there (dh/dE, dh/dN; zero on level ground). The terrain model
    /// is read where the INS puts the ground point, so its height is off by the slope times the
    /// INS horizontal position error: models that declare the `slope_e` and `slope_n` inputs
    /// carry that correlation, others ignore `slope`.
    ///
    /// The runtime references the landmark from the same sighting: the camera ray through `z`
    /// from the INS pose in `inputs`, intersected with the terrain at `h_ground`
    /// ([`crate::landmarks::ray_terrain_intersection`]). The slot's error state is the error
    /// of that reference (reference − true): it is correlated with the INS errors, so the
    /// filter sets it and augments P through the model's initialisation Jacobian, adding the
    /// image-point and terrain-height noise.
    fn init_landmark_map_building(
        &mut self,
        slot: usize,
        inputs: &Self::Inputs,
        z: [Self::Real; 2],
        h_ground: Self::Real,
        slope: [Self::Real; 2],
    ) -> Result<(), FilterError>;
    /// Map-based initialisation: a landmark from an a-priori map with its own accuracy
    /// (`sigma_map`, metres, per axis), uncorrelated with everything else.
    fn init_landmark_map_based(
        &mut self,
        slot: usize,
        sigma_map: Self::Real,
    ) -> Result<(), FilterError>;
    /// Forget the landmark in `slot` (its track ended).
    fn drop_landmark(&mut self, slot: usize) -> Result<(), FilterError>;
}

/// Everything the shipped INS, GNSS and camera blocks take as per-step inputs, in one place:
/// the runtime fills it from the INS solution each step, and a generated filter's `Inputs`
/// implements `From<&NavSnapshot<T>>` when its model uses only these names (`lat`, `lon`,
/// `h`, `v_n`, `C_bn`, `f_b`, `w_b`, `r_e`, `clk`, `clkd`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NavSnapshot<T> {
    /// Latitude, rad.
    pub lat: T,
    /// Longitude, rad.
    pub lon: T,
    /// Altitude, m (external source).
    pub h: T,
    /// Ground velocity, ENU, m/s.
    pub v_n: [T; 3],
    /// Attitude, body (FRD) to ENU, row-major.
    pub c_bn: [[T; 3]; 3],
    /// Compensated specific force, body, m/s^2.
    pub f_b: [T; 3],
    /// Compensated angular rate, body, rad/s.
    pub w_b: [T; 3],
    /// INS position, ECEF, relative to the local origin, m.
    pub r_e: [T; 3],
    /// Nominal receiver clock offset times c, m.
    pub clk: T,
    /// Nominal receiver clock drift times c, m/s.
    pub clkd: T,
}

impl<T: Real> NavSnapshot<T> {
    /// `true` when every field is finite.
    pub fn is_finite(&self) -> bool {
        let s = [self.lat, self.lon, self.h, self.clk, self.clkd];
        s.iter().all(|v| v.is_finite())
            && self
                .v_n
                .iter()
                .chain(&self.f_b)
                .chain(&self.w_b)
                .chain(&self.r_e)
                .all(|v| v.is_finite())
            && self.c_bn.iter().flatten().all(|v| v.is_finite())
    }
}
