//! WGS-84 geodesy: the ellipsoid constants, geodetic <-> ECEF conversion, the local-level
//! east-north-up (ENU) frame, radii of curvature, normal gravity, Earth and transport rates, and
//! satellite look angles.
//!
//! Precision policy: ECEF coordinates are about 6.4e6 m, so an `f32` (24-bit mantissa) can hold
//! them only to about 0.5 m. Every function that takes or returns absolute ECEF coordinates
//! therefore works in `f64`, even when the filter itself runs in `f32`. Functions of angles,
//! heights and velocities only (rotations, radii, gravity, rates) are generic over [`Real`].

use crate::math::{Mat3, Real, Vec3};

/// WGS-84 semi-major axis `a` in metres (NIMA TR8350.2, ch. 3).
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 flattening `f = 1 / 298.257223563` (NIMA TR8350.2, ch. 3).
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS-84 semi-minor axis `b = a (1 - f)` in metres.
pub const WGS84_B: f64 = WGS84_A * (1.0 - WGS84_F);
/// WGS-84 first eccentricity squared `e^2 = f (2 - f)`.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);
/// WGS-84 second eccentricity squared `e'^2 = e^2 / (1 - e^2)`.
pub const WGS84_EP2: f64 = WGS84_E2 / (1.0 - WGS84_E2);
/// WGS-84 Earth rotation rate in rad/s (NIMA TR8350.2, ch. 3).
pub const WGS84_OMEGA_E: f64 = 7.292_115e-5;
/// WGS-84 geocentric gravitational constant `GM` in m^3/s^2 (NIMA TR8350.2, ch. 3).
pub const WGS84_GM: f64 = 3.986_004_418e14;
/// WGS-84 normal gravity at the equator in m/s^2 (NIMA TR8350.2, ch. 3).
pub const WGS84_GRAVITY_EQUATOR: f64 = 9.780_325_335_9;
/// WGS-84 normal gravity at the poles in m/s^2 (NIMA TR8350.2, ch. 3).
pub const WGS84_GRAVITY_POLE: f64 = 9.832_184_937_8;
/// Somigliana's constant `k = b g_p / (a g_e) - 1` (NIMA TR8350.2, ch. 4).
pub const WGS84_SOMIGLIANA_K: f64 =
    WGS84_B * WGS84_GRAVITY_POLE / (WGS84_A * WGS84_GRAVITY_EQUATOR) - 1.0;
/// The gravity ratio `m = omega^2 a^2 b / GM` used by the height correction of normal gravity
/// (NIMA TR8350.2, ch. 4).
pub const WGS84_GRAVITY_RATIO_M: f64 =
    WGS84_OMEGA_E * WGS84_OMEGA_E * WGS84_A * WGS84_A * WGS84_B / WGS84_GM;

/// Points closer than this to the Earth's centre have no useful geodetic coordinates (the
/// latitude stops being unique inside the ellipsoid's evolute); the inverse conversion refuses them.
pub const MIN_RADIUS_FOR_GEODETIC_M: f64 = 100_000.0;

/// Why a geodesy computation was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GeodesyError {
    /// An input was NaN or infinite.
    NonFinite,
    /// A latitude outside `[-pi/2, pi/2]`.
    LatitudeOutOfRange,
    /// An ECEF point closer than [`MIN_RADIUS_FOR_GEODETIC_M`] to the Earth's centre.
    NearEarthCentre,
    /// Two points that must differ (receiver and satellite) coincide.
    CoincidentPoints,
}

impl core::fmt::Display for GeodesyError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite => write!(f, "geodesy input is NaN or infinite"),
            Self::LatitudeOutOfRange => write!(f, "latitude outside [-90, 90] degrees"),
            Self::NearEarthCentre => write!(
                f,
                "point within {MIN_RADIUS_FOR_GEODETIC_M} m of the Earth's centre has no geodetic coordinates"
            ),
            Self::CoincidentPoints => write!(f, "receiver and target positions coincide"),
        }
    }
}

impl core::error::Error for GeodesyError {}

/// A geodetic position on the WGS-84 ellipsoid. `f64` because it converts to and from ECEF
/// metres (see the module's precision policy).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Geodetic {
    /// Geodetic latitude in radians, positive north.
    pub latitude_rad: f64,
    /// Longitude in radians, positive east.
    pub longitude_rad: f64,
    /// Height above the ellipsoid in metres.
    pub height_m: f64,
}

impl Geodetic {
    /// Build from latitude and longitude in degrees and height in metres.
    pub fn from_degrees(latitude_deg: f64, longitude_deg: f64, height_m: f64) -> Self {
        Self {
            latitude_rad: latitude_deg.to_radians(),
            longitude_rad: longitude_deg.to_radians(),
            height_m,
        }
    }
}

/// Meridian radius of curvature `R_M = a (1 - e^2) / (1 - e^2 sin^2 lat)^(3/2)` in metres.
pub fn meridian_radius<T: Real>(latitude: T) -> T {
    let e2 = T::from_f64(WGS84_E2);
    let s = latitude.sin();
    let w2 = T::ONE - e2 * s * s;
    T::from_f64(WGS84_A) * (T::ONE - e2) / (w2 * w2.sqrt())
}

/// Prime-vertical radius of curvature `R_N = a / sqrt(1 - e^2 sin^2 lat)` in metres.
pub fn prime_vertical_radius<T: Real>(latitude: T) -> T {
    let e2 = T::from_f64(WGS84_E2);
    let s = latitude.sin();
    T::from_f64(WGS84_A) / (T::ONE - e2 * s * s).sqrt()
}

/// Geodetic position to ECEF metres.
///
/// Errors: non-finite input, or a latitude outside `[-pi/2, pi/2]`.
pub fn geodetic_to_ecef(position: &Geodetic) -> Result<Vec3<f64>, GeodesyError> {
    let Geodetic {
        latitude_rad: lat,
        longitude_rad: lon,
        height_m: h,
    } = *position;
    if !(lat.is_finite() && lon.is_finite() && h.is_finite()) {
        return Err(GeodesyError::NonFinite);
    }
    if lat.abs() > core::f64::consts::FRAC_PI_2 {
        return Err(GeodesyError::LatitudeOutOfRange);
    }
    let n = prime_vertical_radius(lat);
    let (slat, clat) = (lat.sin(), lat.cos());
    let (slon, clon) = (lon.sin(), lon.cos());
    Ok(Vec3::new(
        (n + h) * clat * clon,
        (n + h) * clat * slon,
        (n * (1.0 - WGS84_E2) + h) * slat,
    ))
}

/// ECEF metres to a geodetic position, by Bowring's iteration on the parametric latitude.
///
/// Bowring's update converges cubically, so three iterations reach 1e-14 rad for any height
/// from the surface out to GNSS orbits; the loop stops when the latitude change is below that.
/// The height formula `p cos(lat) + (z + e^2 N sin(lat)) sin(lat) - N` has no division by
/// `cos(lat)`, so it stays exact at the poles. The longitude is 0 on the polar axis.
///
/// Errors: non-finite input, or a point within [`MIN_RADIUS_FOR_GEODETIC_M`] of the centre.
pub fn ecef_to_geodetic(ecef: Vec3<f64>) -> Result<Geodetic, GeodesyError> {
    if !ecef.is_finite() {
        return Err(GeodesyError::NonFinite);
    }
    if ecef.norm() < MIN_RADIUS_FOR_GEODETIC_M {
        return Err(GeodesyError::NearEarthCentre);
    }
    let p = libm::hypot(ecef.x, ecef.y);
    let z = ecef.z;
    let longitude = libm::atan2(ecef.y, ecef.x);
    let one_minus_f = 1.0 - WGS84_F;
    let mut parametric = libm::atan2(z, one_minus_f * p);
    let mut latitude = parametric;
    for _ in 0..8 {
        let (sb, cb) = (libm::sin(parametric), libm::cos(parametric));
        let next = libm::atan2(
            z + WGS84_EP2 * WGS84_B * sb * sb * sb,
            p - WGS84_E2 * WGS84_A * cb * cb * cb,
        );
        let converged = (next - latitude).abs() < 1e-14;
        latitude = next;
        parametric = libm::atan2(one_minus_f * libm::sin(latitude), libm::cos(latitude));
        if converged {
            break;
        }
    }
    let (slat, clat) = (libm::sin(latitude), libm::cos(latitude));
    let n = prime_vertical_radius(latitude);
    let height = p * clat + (z + WGS84_E2 * n * slat) * slat - n;
    Ok(Geodetic {
        latitude_rad: latitude,
        longitude_rad: longitude,
        height_m: height,
    })
}

/// Rotation from the local-level ENU frame at (`latitude`, `longitude`) to ECEF: its columns
/// are the east, north and up unit vectors expressed in ECEF (the model language's
/// `rot_enu_to_ecef` convention). `v_ecef = R * v_enu`.
pub fn rotation_enu_to_ecef<T: Real>(latitude: T, longitude: T) -> Mat3<T> {
    let (sl, cl) = (latitude.sin(), latitude.cos());
    let (so, co) = (longitude.sin(), longitude.cos());
    Mat3::from_rows([
        [-so, -sl * co, cl * co],
        [co, -sl * so, cl * so],
        [T::ZERO, cl, sl],
    ])
}

/// Express an ECEF displacement (or velocity) in the ENU frame at (`latitude`, `longitude`).
pub fn ecef_to_enu<T: Real>(delta_ecef: Vec3<T>, latitude: T, longitude: T) -> Vec3<T> {
    rotation_enu_to_ecef(latitude, longitude)
        .transpose()
        .mul_vec(delta_ecef)
}

/// Express an ENU displacement (or velocity) at (`latitude`, `longitude`) in ECEF.
pub fn enu_to_ecef<T: Real>(delta_enu: Vec3<T>, latitude: T, longitude: T) -> Vec3<T> {
    rotation_enu_to_ecef(latitude, longitude).mul_vec(delta_enu)
}

/// WGS-84 normal gravity magnitude in m/s^2 at geodetic `latitude` and ellipsoidal height
/// `height_m`: Somigliana's closed formula on the ellipsoid times the second-order Taylor
/// height correction, both from NIMA TR8350.2 ch. 4. Valid for heights of a few tens of km,
/// which covers every aircraft.
pub fn normal_gravity<T: Real>(latitude: T, height_m: T) -> T {
    let s2 = {
        let s = latitude.sin();
        s * s
    };
    let e2 = T::from_f64(WGS84_E2);
    let on_ellipsoid = T::from_f64(WGS84_GRAVITY_EQUATOR)
        * (T::ONE + T::from_f64(WGS84_SOMIGLIANA_K) * s2)
        / (T::ONE - e2 * s2).sqrt();
    let a = T::from_f64(WGS84_A);
    let f = T::from_f64(WGS84_F);
    let m = T::from_f64(WGS84_GRAVITY_RATIO_M);
    let two = T::from_f64(2.0);
    let linear = two / a * (T::ONE + f + m - two * f * s2) * height_m;
    let quadratic = T::from_f64(3.0) / (a * a) * height_m * height_m;
    on_ellipsoid * (T::ONE - linear + quadratic)
}

/// Earth rotation rate expressed in the ENU frame: `[0, omega cos(lat), omega sin(lat)]` rad/s.
pub fn earth_rate_enu<T: Real>(latitude: T) -> Vec3<T> {
    let w = T::from_f64(WGS84_OMEGA_E);
    Vec3::new(T::ZERO, w * latitude.cos(), w * latitude.sin())
}

/// Transport rate `omega_en` (rotation of the ENU frame relative to the Earth as the vehicle
/// moves) in the ENU frame, rad/s: `[-vn/(R_M+h), ve/(R_N+h), ve tan(lat)/(R_N+h)]`.
///
/// Singular at the poles (`tan(lat)` diverges), as every local-level mechanisation is.
pub fn transport_rate_enu<T: Real>(
    velocity_east: T,
    velocity_north: T,
    latitude: T,
    height_m: T,
) -> Vec3<T> {
    let rm_h = meridian_radius(latitude) + height_m;
    let rn_h = prime_vertical_radius(latitude) + height_m;
    Vec3::new(
        -velocity_north / rm_h,
        velocity_east / rn_h,
        velocity_east * latitude.tan() / rn_h,
    )
}

/// Direction of a target (a satellite) seen from a receiver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LookAngles {
    /// Azimuth in radians, clockwise from north, in `[0, 2 pi)`.
    pub azimuth_rad: f64,
    /// Elevation above the local horizontal plane (normal to the ellipsoid) in radians.
    pub elevation_rad: f64,
    /// Unit vector from receiver to target in ENU.
    pub line_of_sight_enu: Vec3<f64>,
    /// Distance from receiver to target in metres.
    pub range_m: f64,
}

/// Azimuth and elevation of `target_ecef` seen from a receiver at `receiver_ecef`, whose
/// geodetic coordinates are `receiver` (passed in so a caller predicting many satellites
/// converts the receiver position once per epoch).
///
/// Errors: non-finite input, or target and receiver closer than 1 mm.
pub fn look_angles(
    receiver: &Geodetic,
    receiver_ecef: Vec3<f64>,
    target_ecef: Vec3<f64>,
) -> Result<LookAngles, GeodesyError> {
    if !(receiver_ecef.is_finite()
        && target_ecef.is_finite()
        && receiver.latitude_rad.is_finite()
        && receiver.longitude_rad.is_finite())
    {
        return Err(GeodesyError::NonFinite);
    }
    let delta = target_ecef - receiver_ecef;
    let range = delta.norm();
    if range < 1e-3 {
        return Err(GeodesyError::CoincidentPoints);
    }
    let enu = ecef_to_enu(delta, receiver.latitude_rad, receiver.longitude_rad).scale(1.0 / range);
    let mut azimuth = libm::atan2(enu.x, enu.y);
    if azimuth < 0.0 {
        azimuth += 2.0 * core::f64::consts::PI;
    }
    Ok(LookAngles {
        azimuth_rad: azimuth,
        elevation_rad: libm::asin(enu.z.clamp(-1.0, 1.0)),
        line_of_sight_enu: enu,
        range_m: range,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::{FRAC_PI_2, PI};

    fn dms(deg: f64, min: f64, sec: f64) -> f64 {
        deg + min / 60.0 + sec / 3600.0
    }

    /// GEONET station 0759 (Miura 2), GSI F5 solution as shipped with RTKLIB (geonet_F5.pos),
    /// copied into ../shared/data/rinex-geonet-0759/truth.txt with both geodetic and ECEF values.
    const GEONET_0759_GEODETIC: (f64, f64, f64) = (35.160867766, 139.613844940, 68.4545);
    const GEONET_0759_ECEF: [f64; 3] = [-3976219.2580, 3382371.4347, 3652511.3469];

    #[test]
    fn geonet_0759_forward_and_inverse_match_published_values() {
        let (lat, lon, h) = GEONET_0759_GEODETIC;
        let ecef = geodetic_to_ecef(&Geodetic::from_degrees(lat, lon, h)).unwrap();
        let published = Vec3::from_array(GEONET_0759_ECEF);
        // The published latitude/longitude carry 1e-9 deg (0.1 mm) and the ECEF 0.1 mm.
        assert!((ecef - published).norm() < 1e-3, "{ecef:?}");
        let back = ecef_to_geodetic(published).unwrap();
        assert!((back.latitude_rad.to_degrees() - lat).abs() < 2e-9);
        assert!((back.longitude_rad.to_degrees() - lon).abs() < 2e-9);
        assert!((back.height_m - h).abs() < 1e-3);
    }

    /// EPSG Guidance Note 7-2 (IOGP Publication 373-7-2), section 2.2.1, worked example of the
    /// geographic/geocentric conversion (EPSG method 9602) on WGS 84: a North Sea point.
    #[test]
    fn epsg_guidance_note_worked_example() {
        let lat = dms(53.0, 48.0, 33.820);
        let lon = dms(2.0, 7.0, 46.380);
        let ecef = geodetic_to_ecef(&Geodetic::from_degrees(lat, lon, 73.0)).unwrap();
        let published = Vec3::new(3_771_793.968, 140_253.342, 5_124_304.349);
        assert!((ecef - published).norm() < 1.5e-3, "{ecef:?}");
        let back = ecef_to_geodetic(published).unwrap();
        // 0.001 m published rounding is 1e-8 deg; the seconds were given to 0.001" = 3e-7 deg.
        assert!((back.latitude_rad.to_degrees() - lat).abs() < 1e-7);
        assert!((back.longitude_rad.to_degrees() - lon).abs() < 1e-7);
        assert!((back.height_m - 73.0).abs() < 2e-3);
    }

    #[test]
    fn round_trip_is_sub_millimetre_everywhere() {
        let heights = [
            -500.0,
            0.0,
            68.0,
            10_000.0,
            400_000.0,
            20_200_000.0,
            36_000_000.0,
        ];
        let mut worst: f64 = 0.0;
        for i in 0..=36 {
            let lat = -90.0 + 5.0 * i as f64;
            for j in 0..12 {
                let lon = -180.0 + 30.0 * j as f64 + 0.123;
                for &h in &heights {
                    let g = Geodetic::from_degrees(lat, lon, h);
                    let ecef = geodetic_to_ecef(&g).unwrap();
                    let back = ecef_to_geodetic(ecef).unwrap();
                    let again = geodetic_to_ecef(&back).unwrap();
                    worst = worst.max((again - ecef).norm());
                    assert!((back.height_m - h).abs() < 1e-6, "h {lat} {lon} {h}");
                    assert!((back.latitude_rad - g.latitude_rad).abs() < 1e-12);
                    if lat.abs() < 90.0 {
                        let dlon = libm::remainder(back.longitude_rad - g.longitude_rad, 2.0 * PI);
                        assert!(dlon.abs() < 1e-12, "lon {lat} {lon} {h}");
                    }
                }
            }
        }
        assert!(worst < 1e-6, "worst round trip {worst} m");
    }

    #[test]
    fn poles_and_axis_points_are_exact() {
        let north = ecef_to_geodetic(Vec3::new(0.0, 0.0, WGS84_B + 100.0)).unwrap();
        assert!((north.latitude_rad - FRAC_PI_2).abs() < 1e-15);
        assert!((north.height_m - 100.0).abs() < 1e-6);
        let south = ecef_to_geodetic(Vec3::new(0.0, 0.0, -WGS84_B)).unwrap();
        assert!((south.latitude_rad + FRAC_PI_2).abs() < 1e-15);
        assert!(south.height_m.abs() < 1e-6);
        let equator = ecef_to_geodetic(Vec3::new(0.0, -WGS84_A - 5.0, 0.0)).unwrap();
        assert!(equator.latitude_rad.abs() < 1e-15);
        assert!((equator.longitude_rad + FRAC_PI_2).abs() < 1e-15);
        assert!((equator.height_m - 5.0).abs() < 1e-6);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert_eq!(
            geodetic_to_ecef(&Geodetic::from_degrees(f64::NAN, 0.0, 0.0)),
            Err(GeodesyError::NonFinite)
        );
        assert_eq!(
            geodetic_to_ecef(&Geodetic::from_degrees(91.0, 0.0, 0.0)),
            Err(GeodesyError::LatitudeOutOfRange)
        );
        assert_eq!(
            ecef_to_geodetic(Vec3::new(f64::INFINITY, 0.0, 0.0)),
            Err(GeodesyError::NonFinite)
        );
        assert_eq!(
            ecef_to_geodetic(Vec3::new(10.0, 0.0, 0.0)),
            Err(GeodesyError::NearEarthCentre)
        );
        let g = Geodetic::default();
        let p = Vec3::new(WGS84_A, 0.0, 0.0);
        assert_eq!(look_angles(&g, p, p), Err(GeodesyError::CoincidentPoints));
        assert_eq!(
            look_angles(&g, p, Vec3::new(f64::NAN, 0.0, 0.0)),
            Err(GeodesyError::NonFinite)
        );
    }

    /// NIMA TR8350.2 ch. 3 derived constants: polar radius of curvature c = a^2/b =
    /// 6399593.6258 m, and b = 6356752.3142 m; at the equator R_M = a (1 - e^2) = b^2/a.
    #[test]
    fn radii_of_curvature_match_wgs84_derived_constants() {
        assert!((WGS84_B - 6_356_752.314_2).abs() < 1e-4);
        assert!((prime_vertical_radius(0.0f64) - WGS84_A).abs() < 1e-9);
        assert!((meridian_radius(0.0f64) - WGS84_B * WGS84_B / WGS84_A).abs() < 1e-6);
        assert!((meridian_radius(0.0f64) - 6_335_439.327_1).abs() < 1e-3);
        for pole in [FRAC_PI_2, -FRAC_PI_2] {
            assert!((meridian_radius(pole) - 6_399_593.625_8).abs() < 1e-3);
            assert!((prime_vertical_radius(pole) - 6_399_593.625_8).abs() < 1e-3);
        }
    }

    /// Gravity oracles: TR8350.2 ch. 3 (g_e, g_p), its derived constants k
    /// (0.00193185265241) and m (0.00344978650684), and the textbook free-air gradient of
    /// about -3.086e-6 s^-2. Our k, computed from the rounded g_e and g_p, differs from the
    /// document's in the 12th decimal (6e-12: 6e-11 m/s^2 of gravity, irrelevant).
    #[test]
    fn normal_gravity_matches_wgs84_document() {
        assert!((WGS84_SOMIGLIANA_K - 0.001_931_852_652_41).abs() < 1e-11);
        assert!((WGS84_GRAVITY_RATIO_M - 0.003_449_786_506_84).abs() < 1e-13);
        assert!((normal_gravity(0.0f64, 0.0) - 9.780_325_335_9).abs() < 1e-10);
        assert!((normal_gravity(FRAC_PI_2, 0.0) - 9.832_184_937_8).abs() < 1e-10);
        assert!((normal_gravity(-FRAC_PI_2, 0.0) - 9.832_184_937_8).abs() < 1e-10);
        let lat45 = 45f64.to_radians();
        let gradient = (normal_gravity(lat45, 1000.0) - normal_gravity(lat45, 0.0)) / 1000.0;
        assert!((gradient + 3.086e-6).abs() < 0.01e-6, "{gradient}");
        // f32 agrees with f64 to single precision.
        let g32 = normal_gravity(0.6f32, 1500.0);
        assert!((g32.to_f64() - normal_gravity(0.6f64, 1500.0)).abs() < 2e-6);
    }

    #[test]
    fn enu_rotation_is_orthonormal_with_up_along_the_ellipsoid_normal() {
        let (lat, lon) = (0.61f64, 2.44f64);
        let r = rotation_enu_to_ecef(lat, lon);
        let rtr = r.transpose().mul_mat(&r);
        for i in 0..3 {
            for j in 0..3 {
                let expected = if i == j { 1.0 } else { 0.0 };
                assert!((rtr.m[i][j] - expected).abs() < 1e-15);
            }
        }
        // Right-handed: east x north = up.
        assert!((r.col(0).cross(r.col(1)) - r.col(2)).norm() < 1e-15);
        // Up is the normal: moving 1 m along "up" raises the height by 1 m and leaves lat/lon.
        let g = Geodetic {
            latitude_rad: lat,
            longitude_rad: lon,
            height_m: 50.0,
        };
        let p = geodetic_to_ecef(&g).unwrap() + r.col(2);
        let back = ecef_to_geodetic(p).unwrap();
        assert!((back.height_m - 51.0).abs() < 1e-9);
        assert!((back.latitude_rad - lat).abs() < 1e-14);
        // North is the direction of increasing latitude: central difference of the position
        // over +-dlat/2 (1e-6 rad = 6 m; ECEF rounding 1e-9 m gives 1e-3 m/rad of noise).
        let dlat = 1e-6;
        let at = |dlat_rad: f64, dlon_rad: f64| {
            geodetic_to_ecef(&Geodetic {
                latitude_rad: lat + dlat_rad,
                longitude_rad: lon + dlon_rad,
                height_m: 50.0,
            })
            .unwrap()
        };
        let d = at(dlat / 2.0, 0.0) - at(-dlat / 2.0, 0.0);
        let enu = ecef_to_enu(d, lat, lon);
        // Displacement per radian of latitude is (R_M + h) north.
        assert!((enu.y / dlat - (meridian_radius(lat) + 50.0)).abs() < 1e-2);
        assert!(enu.x.abs() < 1e-8 && enu.z.abs() < 1e-8);
        // East: per radian of longitude, (R_N + h) cos(lat).
        let d = at(0.0, dlat / 2.0) - at(0.0, -dlat / 2.0);
        let enu = ecef_to_enu(d, lat, lon);
        let expected = (prime_vertical_radius(lat) + 50.0) * lat.cos();
        assert!((enu.x / dlat - expected).abs() < 1e-2);
        assert!(enu.y.abs() < 1e-8 && enu.z.abs() < 1e-8);
        // Round trip of a displacement.
        let v = Vec3::new(1.0, -2.0, 3.0);
        assert!((enu_to_ecef(ecef_to_enu(v, lat, lon), lat, lon) - v).norm() < 1e-14);
    }

    #[test]
    fn earth_and_transport_rates() {
        let lat = 35f64.to_radians();
        let w = earth_rate_enu(lat);
        // The ECEF Earth rate [0, 0, omega] rotated into ENU.
        let w_ecef = enu_to_ecef(w, lat, 1.0);
        assert!((w_ecef - Vec3::new(0.0, 0.0, WGS84_OMEGA_E)).norm() < 1e-18);
        // Transport rate: flying north at v, latitude changes at v/(R_M+h); the frame turns
        // about east by -dlat/dt. Flying east, dlon/dt = v/((R_N+h) cos lat), and the frame
        // turns about the ECEF z axis by dlon/dt: north component cos(lat) dlon/dt, up sin(lat).
        let h = 1200.0;
        let rho_n = transport_rate_enu(0.0, 100.0, lat, h);
        let dlat_dt = 100.0 / (meridian_radius(lat) + h);
        assert!((rho_n.x + dlat_dt).abs() < 1e-18 && rho_n.y == 0.0 && rho_n.z == 0.0);
        let rho_e = transport_rate_enu(100.0, 0.0, lat, h);
        let dlon_dt = 100.0 / ((prime_vertical_radius(lat) + h) * lat.cos());
        assert!(rho_e.x == 0.0);
        assert!((rho_e.y - dlon_dt * lat.cos()).abs() < 1e-18);
        assert!((rho_e.z - dlon_dt * lat.sin()).abs() < 1e-18);
    }

    #[test]
    fn look_angles_of_known_geometry() {
        let g = Geodetic::from_degrees(35.0, 139.0, 10.0);
        let rx = geodetic_to_ecef(&g).unwrap();
        let r = rotation_enu_to_ecef(g.latitude_rad, g.longitude_rad);
        // A point 20 000 km along the local direction az 30 deg, el 45 deg.
        let (az, el) = (30f64.to_radians(), 45f64.to_radians());
        let dir_enu = Vec3::new(el.cos() * az.sin(), el.cos() * az.cos(), el.sin());
        let target = rx + r.mul_vec(dir_enu).scale(2.0e7);
        let la = look_angles(&g, rx, target).unwrap();
        assert!((la.azimuth_rad - az).abs() < 1e-12);
        assert!((la.elevation_rad - el).abs() < 1e-12);
        assert!((la.range_m - 2.0e7).abs() < 1e-6);
        // West of north gives an azimuth near 2 pi, not a negative one.
        let dir = Vec3::new(-0.01, 1.0, 0.0);
        let la = look_angles(&g, rx, rx + r.mul_vec(dir).scale(1000.0)).unwrap();
        assert!(la.azimuth_rad > 6.27 && la.azimuth_rad < 2.0 * PI);
        assert!(la.elevation_rad.abs() < 1e-12);
    }
}
