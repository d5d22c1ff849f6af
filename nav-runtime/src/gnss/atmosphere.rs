//! Signal delays through the atmosphere for single-frequency GPS: the Klobuchar broadcast
//! ionosphere model (IS-GPS-200 20.3.3.5.2.5) and the Saastamoinen troposphere model with a
//! standard atmosphere (the same default meteorology as RTKLIB's `tropmodel`).
//!
//! Generic over [`Real`]: the inputs are angles and heights, which `f32` holds well enough for
//! metre-level delays. The GPS time of week stays `f64` (see the module docs of [`super`]).

use super::{GnssError, GPS_PI, SPEED_OF_LIGHT};
use crate::math::Real;

/// Relative humidity assumed by [`saastamoinen_delay`] (0.7, the value RTKLIB's `tropmodel`
/// uses for its standard atmosphere). Humidity only affects the wet delay, ~0.1-0.2 m at zenith.
pub const STANDARD_RELATIVE_HUMIDITY: f64 = 0.7;
/// Lowest height (m) at which the standard-atmosphere troposphere is evaluated.
pub const TROPOSPHERE_MIN_HEIGHT_M: f64 = -100.0;
/// Highest height (m) at which the standard-atmosphere troposphere is evaluated (the standard
/// atmosphere's temperature lapse model stops being meaningful above the troposphere).
pub const TROPOSPHERE_MAX_HEIGHT_M: f64 = 10_000.0;

/// Klobuchar ionosphere coefficients as broadcast in subframe 4 page 18 (RINEX `ION ALPHA`,
/// `ION BETA`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct KlobucharParameters {
    /// Amplitude polynomial coefficients alpha_0..alpha_3 (s, s/semicircle, ...).
    pub alpha: [f64; 4],
    /// Period polynomial coefficients beta_0..beta_3 (s, s/semicircle, ...).
    pub beta: [f64; 4],
}

impl KlobucharParameters {
    /// L1 ionospheric group delay in metres along the line of sight, for a receiver at geodetic
    /// `latitude`, `longitude` (radians) seeing a satellite at `azimuth`, `elevation` (radians)
    /// at GPS time of week `time_of_week_s`.
    ///
    /// Implements IS-GPS-200 figure 20-4 step by step in semicircles (with the document's own
    /// value of pi): Earth-centred angle to the ionospheric pierce point, its geomagnetic
    /// latitude and local time, then a half-cosine by day over a 5 ns night floor, times the
    /// obliquity factor `F = 1 + 16 (0.53 - E)^3`.
    ///
    /// Errors: any non-finite input.
    pub fn delay_m<T: Real>(
        &self,
        latitude: T,
        longitude: T,
        azimuth: T,
        elevation: T,
        time_of_week_s: f64,
    ) -> Result<T, GnssError> {
        let finite = [latitude, longitude, azimuth, elevation]
            .iter()
            .all(|v| v.is_finite())
            && time_of_week_s.is_finite()
            && self
                .alpha
                .iter()
                .chain(self.beta.iter())
                .all(|v| v.is_finite());
        if !finite {
            return Err(GnssError::NonFinite);
        }
        let c = T::from_f64;
        let pi = c(GPS_PI);
        // Semicircles.
        let el = elevation / pi;
        let phi_u = latitude / pi;
        let lambda_u = longitude / pi;
        let earth_angle = c(0.0137) / (el + c(0.11)) - c(0.022);
        let phi_i = clamp(phi_u + earth_angle * azimuth.cos(), c(-0.416), c(0.416));
        let lambda_i = lambda_u + earth_angle * azimuth.sin() / (phi_i * pi).cos();
        let phi_m = phi_i + c(0.064) * ((lambda_i - c(1.617)) * pi).cos();
        // Local time at the pierce point in f64: the time of week needs it.
        let mut local = 4.32e4 * lambda_i.to_f64() + time_of_week_s;
        // Reduce to [0, 86400) (libm's remainder is symmetric about 0, so fold negatives).
        local = libm::fmod(local, 86_400.0);
        if local < 0.0 {
            local += 86_400.0;
        }
        let obliquity = {
            let d = c(0.53) - el;
            T::ONE + c(16.0) * d * d * d
        };
        let poly = |k: &[f64; 4]| c(k[0]) + phi_m * (c(k[1]) + phi_m * (c(k[2]) + phi_m * c(k[3])));
        let mut amplitude = poly(&self.alpha);
        if amplitude < T::ZERO {
            amplitude = T::ZERO;
        }
        let mut period = poly(&self.beta);
        if period < c(72_000.0) {
            period = c(72_000.0);
        }
        let x = c(2.0 * core::f64::consts::PI) * c(local - 50_400.0) / period;
        let night = c(5e-9);
        let delay_s = if x.abs() < c(1.57) {
            let x2 = x * x;
            obliquity * (night + amplitude * (T::ONE - x2 / c(2.0) + x2 * x2 / c(24.0)))
        } else {
            obliquity * night
        };
        Ok(delay_s * c(SPEED_OF_LIGHT))
    }
}

fn clamp<T: Real>(v: T, lo: T, hi: T) -> T {
    if v < lo {
        lo
    } else if v > hi {
        hi
    } else {
        v
    }
}

/// Saastamoinen tropospheric delay (hydrostatic + wet, metres along the line of sight) for a
/// receiver at geodetic `latitude` (radians) and ellipsoidal `height_m`, towards a satellite
/// at `elevation` (radians), with explicit surface meteorology.
///
/// `pressure_hpa` total pressure, `temperature_k` temperature, `relative_humidity` in `[0, 1]`.
/// Zenith delays (Saastamoinen 1972, as used in RTKLIB): hydrostatic
/// `0.0022768 P / (1 - 0.00266 cos 2 lat - 0.00028 h_km)`, wet `0.002277 (1255/T + 0.05) e`,
/// with the water-vapour pressure `e` from the humidity by a Magnus-type formula, each mapped by
/// `1 / cos(z)` with the zenith angle `z`.
///
/// Errors: non-finite input, elevation not above the horizon, or height outside
/// [[`TROPOSPHERE_MIN_HEIGHT_M`], [`TROPOSPHERE_MAX_HEIGHT_M`]].
pub fn saastamoinen_delay_with_weather<T: Real>(
    latitude: T,
    height_m: T,
    elevation: T,
    pressure_hpa: T,
    temperature_k: T,
    relative_humidity: T,
) -> Result<T, GnssError> {
    let all = [
        latitude,
        height_m,
        elevation,
        pressure_hpa,
        temperature_k,
        relative_humidity,
    ];
    if !all.iter().all(|v| v.is_finite()) {
        return Err(GnssError::NonFinite);
    }
    let c = T::from_f64;
    if elevation <= T::ZERO {
        return Err(GnssError::BelowElevationMask {
            elevation_rad: elevation.to_f64(),
        });
    }
    if height_m < c(TROPOSPHERE_MIN_HEIGHT_M) || height_m > c(TROPOSPHERE_MAX_HEIGHT_M) {
        return Err(GnssError::HeightOutOfRange);
    }
    let h = if height_m < T::ZERO {
        T::ZERO
    } else {
        height_m
    };
    // Saturation vapour pressure (hPa) at the temperature, scaled by the humidity.
    let vapour = c(6.108)
        * relative_humidity
        * ((c(17.15) * temperature_k - c(4684.0)) / (temperature_k - c(38.45))).exp();
    // 1/cos(zenith) = 1/sin(elevation).
    let mapping = T::ONE / elevation.sin();
    let hydrostatic = c(0.002_276_8) * pressure_hpa
        / (T::ONE - c(0.002_66) * (c(2.0) * latitude).cos() - c(0.000_28) * h / c(1000.0))
        * mapping;
    let wet = c(0.002_277) * (c(1255.0) / temperature_k + c(0.05)) * vapour * mapping;
    Ok(hydrostatic + wet)
}

/// Saastamoinen tropospheric delay (metres along the line of sight) with a standard
/// atmosphere: pressure `1013.25 (1 - 2.2557e-5 h)^5.2568` hPa, temperature
/// `15 - 6.5e-3 h` deg C, relative humidity [`STANDARD_RELATIVE_HUMIDITY`] (heights below the
/// ellipsoid are treated as 0 m for the weather). See [`saastamoinen_delay_with_weather`].
pub fn saastamoinen_delay<T: Real>(latitude: T, height_m: T, elevation: T) -> Result<T, GnssError> {
    if !height_m.is_finite() {
        return Err(GnssError::NonFinite);
    }
    let c = T::from_f64;
    // Check the range here too: above 44 km the standard-atmosphere power law goes negative.
    if height_m < c(TROPOSPHERE_MIN_HEIGHT_M) || height_m > c(TROPOSPHERE_MAX_HEIGHT_M) {
        return Err(GnssError::HeightOutOfRange);
    }
    let h = if height_m < T::ZERO {
        T::ZERO
    } else {
        height_m
    };
    let pressure = c(1013.25) * (T::ONE - c(2.2557e-5) * h).powf(c(5.2568));
    let temperature = c(15.0) - c(6.5e-3) * h + c(273.16);
    saastamoinen_delay_with_weather(
        latitude,
        height_m,
        elevation,
        pressure,
        temperature,
        c(STANDARD_RELATIVE_HUMIDITY),
    )
}

#[cfg(test)]
mod tests {
    use super::super::test_data::geonet_navigation;
    use super::*;
    use core::f64::consts::FRAC_PI_2;

    #[test]
    fn zenith_troposphere_at_sea_level_is_about_2_4_m() {
        let lat = 35f64.to_radians();
        let zenith = saastamoinen_delay(lat, 0.0, FRAC_PI_2).unwrap();
        // Hydrostatic part 0.0022768 * 1013.25 / (1 - 0.00266 cos 70deg) = 2.3091 m, by hand.
        let hydro = 0.002_276_8 * 1013.25 / (1.0 - 0.002_66 * (70f64.to_radians()).cos());
        assert!((hydro - 2.3091).abs() < 1e-4);
        // The wet part at 15 deg C, 70 % humidity is ~0.1-0.2 m: total 2.4-2.5 m.
        assert!(zenith > hydro + 0.08 && zenith < hydro + 0.25, "{zenith}");
        // Dry air only reproduces the hydrostatic part.
        let dry = saastamoinen_delay_with_weather(lat, 0.0, FRAC_PI_2, 1013.25, 288.16, 0.0);
        assert!((dry.unwrap() - hydro).abs() < 1e-12);
        // At 3000 m the delay drops with the pressure, to ~70 %.
        let high = saastamoinen_delay(lat, 3000.0, FRAC_PI_2).unwrap();
        assert!(
            high / zenith > 0.65 && high / zenith < 0.75,
            "{}",
            high / zenith
        );
    }

    #[test]
    fn troposphere_maps_as_one_over_sin_elevation_and_falls_with_elevation() {
        let lat = 0.6f64;
        let zenith = saastamoinen_delay(lat, 100.0, FRAC_PI_2).unwrap();
        let at30 = saastamoinen_delay(lat, 100.0, 30f64.to_radians()).unwrap();
        assert!((at30 / zenith - 2.0).abs() < 1e-12);
        let mut previous = f64::INFINITY;
        for deg in 1..=90 {
            let d = saastamoinen_delay(lat, 100.0, (deg as f64).to_radians()).unwrap();
            assert!(d < previous, "not decreasing at {deg} deg");
            previous = d;
        }
        // f32 agrees to single precision.
        let d32 = saastamoinen_delay(0.6f32, 100.0, 0.3).unwrap();
        let d64 = saastamoinen_delay(0.6f64, 100.0, 0.3).unwrap();
        assert!((d32.to_f64() - d64).abs() < 1e-5);
    }

    #[test]
    fn troposphere_rejects_bad_inputs() {
        assert!(matches!(
            saastamoinen_delay(0.5f64, 0.0, -0.1),
            Err(GnssError::BelowElevationMask { .. })
        ));
        assert_eq!(
            saastamoinen_delay(0.5f64, 20_000.0, 1.0),
            Err(GnssError::HeightOutOfRange)
        );
        assert_eq!(
            saastamoinen_delay(0.5f64, 2.0e6, 1.0),
            Err(GnssError::HeightOutOfRange)
        );
        assert_eq!(
            saastamoinen_delay(0.5f64, f64::NAN, 1.0),
            Err(GnssError::NonFinite)
        );
        assert_eq!(
            saastamoinen_delay(f64::INFINITY, 0.0, 1.0),
            Err(GnssError::NonFinite)
        );
    }

    /// With all alpha = 0 the model is the night-time floor: 5 ns times the obliquity factor.
    /// At zenith E = 0.5 semicircle, F = 1 + 16 * 0.03^3 = 1.000432, so c * 5 ns * F = 1.4996 m.
    #[test]
    fn klobuchar_night_floor_and_obliquity() {
        let zero_amplitude = KlobucharParameters {
            alpha: [0.0; 4],
            beta: [72_000.0, 0.0, 0.0, 0.0],
        };
        let zenith = zero_amplitude
            .delay_m(0.6f64, 2.4, 0.0, FRAC_PI_2, 3600.0)
            .unwrap();
        let expected = SPEED_OF_LIGHT * 5e-9 * (1.0 + 16.0 * 0.03f64.powi(3));
        assert!((zenith - expected).abs() < 1e-6, "{zenith}");
        assert!((zenith - 1.4996).abs() < 1e-4);
        // At 5 deg elevation: E = 0.02778 sc, F = 1 + 16 (0.50222)^3 = 3.0268.
        let low = zero_amplitude
            .delay_m(0.6f64, 2.4, 1.0, 5f64.to_radians(), 3600.0)
            .unwrap();
        let e = 5.0 / 180.0;
        let f_low = 1.0 + 16.0 * (0.53 - e) * (0.53 - e) * (0.53 - e);
        assert!((low / zenith - f_low / (1.0 + 16.0 * 0.03f64.powi(3))).abs() < 1e-9);
        assert!((f_low - 3.0268).abs() < 1e-3);
    }

    /// The GEONET 0759 broadcast parameters: the delay peaks at 14:00 local time at the pierce
    /// point, sits on the night floor far from it, and falls monotonically with elevation.
    #[test]
    fn klobuchar_with_broadcast_parameters() {
        let k = geonet_navigation().klobuchar;
        let lat = 35.16f64.to_radians();
        let lon = 139.61f64.to_radians();
        // Local time 14:00 at the receiver longitude (zenith: the pierce point is overhead).
        let local_offset = 43_200.0 * lon / GPS_PI;
        let peak_tow = 518_400.0 + (50_400.0 - local_offset).rem_euclid(86_400.0);
        let peak = k.delay_m(lat, lon, 0.0, FRAC_PI_2, peak_tow).unwrap();
        let night = k
            .delay_m(lat, lon, 0.0, FRAC_PI_2, peak_tow + 43_200.0)
            .unwrap();
        let floor = SPEED_OF_LIGHT * 5e-9 * (1.0 + 16.0 * 0.03f64.powi(3));
        assert!((night - floor).abs() < 1e-9, "night {night}");
        // Amplitude at the geomagnetic latitude of Japan ~ alpha polynomial: a few metres.
        assert!(peak > floor + 1.0 && peak < 20.0, "peak {peak}");
        // Neighbouring times are lower than the peak (cosine maximum).
        for dt in [-3600.0, 3600.0] {
            assert!(k.delay_m(lat, lon, 0.0, FRAC_PI_2, peak_tow + dt).unwrap() < peak);
        }
        let mut previous = f64::INFINITY;
        for deg in (5..=90).step_by(5) {
            let d = k
                .delay_m(lat, lon, 1.0, (deg as f64).to_radians(), peak_tow)
                .unwrap();
            assert!(d < previous, "iono not decreasing at {deg}");
            previous = d;
        }
        assert_eq!(
            k.delay_m(f64::NAN, lon, 0.0, 1.0, 0.0),
            Err(GnssError::NonFinite)
        );
        assert_eq!(
            k.delay_m(lat, lon, 0.0, 1.0, f64::NAN),
            Err(GnssError::NonFinite)
        );
    }
}
