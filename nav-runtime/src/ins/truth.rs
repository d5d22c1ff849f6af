//! Test support: exact reference trajectories and the IMU increments they produce, computed in
//! ECEF from analytic position/attitude functions of time. Nothing here uses the mechanisation's
//! nav-frame equations (transport rate, Coriolis in ENU, coning or sculling), so it is an
//! independent oracle for them; only the gravity model (which defines "truth") is shared.

use crate::geodesy::{
    ecef_to_geodetic, geodetic_to_ecef, normal_gravity, rotation_enu_to_ecef, Geodetic,
    WGS84_OMEGA_E,
};
use crate::ins::{ImuIncrement, InsInit, SensorCompensation};
use crate::math::{Mat3, Vec3};
use crate::quat::Quat;

/// How the body moves in the tangent plane of the trajectory's origin.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Path {
    /// At rest on the rotating Earth, level, heading `yaw` (rad).
    Stationary { yaw: f64 },
    /// Counter-clockwise (seen from above) circle of `radius` (m) at `speed` (m/s), level,
    /// heading along the velocity; starts at the east-most point heading north.
    Circle { radius: f64, speed: f64 },
}

/// A reference trajectory: an origin and a path around it.
pub(crate) struct Trajectory {
    origin_ecef: Vec3<f64>,
    /// Rotation origin-ENU → ECEF.
    c_e_n0: Mat3<f64>,
    path: Path,
    /// Optional classic coning wobble `(half-angle a, rate W)` of the body relative to the
    /// path's level attitude: `q_w(t) = [cos(a/2), 0, sin(a/2) cos Wt, sin(a/2) sin Wt]`.
    coning: Option<(f64, f64)>,
}

/// The exact state and sensor outputs at one instant.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TruthSample {
    pub position: Geodetic,
    pub position_ecef: Vec3<f64>,
    pub velocity_enu: Vec3<f64>,
    pub attitude: Quat<f64>,
    pub angular_rate_body: Vec3<f64>,
    pub specific_force_body: Vec3<f64>,
}

impl Trajectory {
    pub(crate) fn new(origin: Geodetic, path: Path) -> Self {
        Self {
            origin_ecef: geodetic_to_ecef(&origin).expect("valid origin"),
            c_e_n0: rotation_enu_to_ecef(origin.latitude_rad, origin.longitude_rad),
            path,
            coning: None,
        }
    }

    /// Superpose the classic coning wobble (half-angle `a` rad, rate `w` rad/s) on the attitude.
    pub(crate) fn with_coning(mut self, a: f64, w: f64) -> Self {
        self.coning = Some((a, w));
        self
    }

    /// The wobble's attitude (level body → wobbling body) and body rate at `t`.
    fn wobble(&self, t: f64) -> (Quat<f64>, Vec3<f64>) {
        match self.coning {
            None => (Quat::identity(), Vec3::zero()),
            Some((a, w)) => {
                let (s, c) = ((a / 2.0).sin(), (a / 2.0).cos());
                let (st, ct) = (w * t).sin_cos();
                (
                    Quat::new(c, 0.0, s * ct, s * st),
                    Vec3::new(-2.0 * s * s * w, -a.sin() * w * st, a.sin() * w * ct),
                )
            }
        }
    }

    /// Position, velocity, acceleration in the origin's ENU plane, yaw and yaw rate.
    fn local(&self, t: f64) -> (Vec3<f64>, Vec3<f64>, Vec3<f64>, f64, f64) {
        match self.path {
            Path::Stationary { yaw } => (Vec3::zero(), Vec3::zero(), Vec3::zero(), yaw, 0.0),
            Path::Circle { radius, speed } => {
                let w = speed / radius;
                let (s, c) = (w * t).sin_cos();
                (
                    Vec3::new(radius * c, radius * s, 0.0),
                    Vec3::new(-speed * s, speed * c, 0.0),
                    Vec3::new(-speed * w * c, -speed * w * s, 0.0),
                    // Heading clockwise from north; turning counter-clockwise decreases it.
                    -w * t,
                    -w,
                )
            }
        }
    }

    pub(crate) fn sample(&self, t: f64) -> TruthSample {
        let (p, pd, pdd, yaw, yaw_rate) = self.local(t);
        let r = self.origin_ecef + self.c_e_n0 * p;
        let v = self.c_e_n0 * pd;
        let a = self.c_e_n0 * pdd;
        let geo = ecef_to_geodetic(r).expect("valid point");
        let c_e_n = rotation_enu_to_ecef(geo.latitude_rad, geo.longitude_rad);
        let earth_rate = Vec3::new(0.0, 0.0, WGS84_OMEGA_E);
        // Gravity (gravitation + centrifugal) along the ellipsoid normal, pointing down.
        let gravity = c_e_n * Vec3::new(0.0, 0.0, -normal_gravity(geo.latitude_rad, geo.height_m));
        // Specific force = inertial acceleration − gravitation, written in ECEF quantities.
        let force = a + earth_rate.cross(v).scale(2.0) - gravity;
        // Body level in the origin's tangent plane: C_be = C_e_n0 · T · Rz(yaw).
        let q_e_n0 = Quat::from_dcm(&self.c_e_n0).expect("rotation");
        let (q_wobble, wobble_rate) = self.wobble(t);
        let q_be = q_e_n0 * Quat::from_euler(0.0, 0.0, yaw) * q_wobble;
        let q_eb = q_be.conj();
        // ω_eb = wobble rate + the yaw rate resolved in the wobbling body; plus the Earth rate.
        let rate = wobble_rate
            + q_wobble.conj().rotate(Vec3::new(0.0, 0.0, yaw_rate))
            + q_eb.rotate(earth_rate);
        let q_ne = Quat::from_dcm(&c_e_n.transpose()).expect("rotation");
        TruthSample {
            position: geo,
            position_ecef: r,
            velocity_enu: c_e_n.transpose() * v,
            attitude: (q_ne * q_be).normalized().expect("unit"),
            angular_rate_body: rate,
            specific_force_body: q_eb.rotate(force),
        }
    }

    /// The exact increments over [t0, t1]: 3-point Gauss-Legendre quadrature on two panels
    /// (error ∝ Δt⁷ · sixth derivative, far below f64 rounding for these smooth paths).
    pub(crate) fn increment(&self, t0: f64, t1: f64) -> ImuIncrement<f64> {
        let nodes = [-(0.6f64).sqrt(), 0.0, (0.6f64).sqrt()];
        let weights = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];
        let mut dtheta = Vec3::zero();
        let mut dv = Vec3::zero();
        let panels = 2;
        let h = (t1 - t0) / panels as f64;
        for k in 0..panels {
            let mid = t0 + h * (k as f64 + 0.5);
            for (x, w) in nodes.iter().zip(weights) {
                let s = self.sample(mid + 0.5 * h * x);
                dtheta += s.angular_rate_body.scale(0.5 * h * w);
                dv += s.specific_force_body.scale(0.5 * h * w);
            }
        }
        ImuIncrement {
            dtheta,
            dv,
            dt: t1 - t0,
        }
    }

    /// An INS initial state equal to the truth at `t`.
    pub(crate) fn init(&self, t: f64) -> InsInit<f64> {
        let s = self.sample(t);
        InsInit {
            time: t,
            latitude: s.position.latitude_rad,
            longitude: s.position.longitude_rad,
            height: s.position.height_m,
            velocity_enu: s.velocity_enu,
            attitude: s.attitude,
            compensation: SensorCompensation::default(),
        }
    }
}

/// Horizontal (east, north) error in metres of an INS position against the truth, computed
/// through ECEF so it does not reuse the INS's own radius formulas.
pub(crate) fn horizontal_error(lat: f64, lon: f64, h: f64, truth: &TruthSample) -> (f64, f64) {
    let ins = geodetic_to_ecef(&Geodetic {
        latitude_rad: lat,
        longitude_rad: lon,
        height_m: h,
    })
    .expect("valid");
    let d = rotation_enu_to_ecef(truth.position.latitude_rad, truth.position.longitude_rad)
        .transpose()
        * (ins - truth.position_ecef);
    (d.x, d.y)
}

/// Angle (rad) of the rotation between two attitudes.
pub(crate) fn attitude_error(a: Quat<f64>, b: Quat<f64>) -> f64 {
    (a.conj() * b).to_rotation_vector().norm()
}
