//! The truth generator: position (geodetic and ECEF), ENU velocity and acceleration, attitude
//! (body FRD -> ENU), angular rate and specific force in the body at any time of a scenario's
//! flight plan.
//!
//! # Model
//! Each leg commands a horizontal ground speed `v`, a heading rate `psi_dot` and a vertical
//! speed `v_u`; the changes between legs are C2 blends ([`crate::signal`]), so accelerations and
//! body rates are continuous. From them, in closed form: heading `psi` (integral of the rate),
//! height `h`, velocity `v_enu = (v sin psi, v cos psi, v_u)`, coordinated-turn bank
//! `roll = atan(v psi_dot / g0)`, pitch = flight-path angle `atan2(v_u, v)`, yaw = heading (no
//! wind, no sideslip). Latitude and longitude integrate `v_enu` on the ellipsoid with RK4 from
//! checkpoints every [`CHECKPOINT_S`]; any time is one RK4 step from its checkpoint, so the
//! position is continuous and consistent with the velocity to ~1e-9 m/s.
//!
//! Sensor truth is consistent with nav-runtime's mechanisation (same WGS-84 gravity, Earth rate
//! and transport rate): `omega_ib^b = omega_nb^b + C_nb (omega_ie + omega_en)` and
//! `f^b = C_nb (dv_enu/dt + (2 omega_ie + omega_en) x v_enu - g^n)`.

use nav_runtime::geodesy::{
    earth_rate_enu, enu_to_ecef, geodetic_to_ecef, meridian_radius, normal_gravity,
    prime_vertical_radius, transport_rate_enu, Geodetic,
};
use nav_runtime::math::{Mat3, Vec3};
use nav_runtime::quat::Quat;

use crate::error::SimError;
use crate::scenario::{leg_duration_s, turn_rate_rad_s, Direction, Leg, Scenario};
use crate::signal::{Blend, BlendedSignal};

/// Gravity used for the coordinated-turn bank angle (standard gravity, m/s^2). A constant keeps
/// the bank an exactly differentiable function of the commands.
pub const BANK_GRAVITY: f64 = 9.80665;
/// Spacing of the latitude/longitude checkpoints (s).
pub const CHECKPOINT_S: f64 = 0.05;
/// Latitude (deg) beyond which the trajectory is refused (the ENU frame degenerates at poles).
pub const MAX_LATITUDE_DEG: f64 = 85.0;

/// One leg's place in time.
#[derive(Clone, Debug, PartialEq)]
pub struct LegSpan {
    /// Index in the scenario's legs.
    pub index: usize,
    /// Start (s).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
}

/// The true state of the aircraft at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthState {
    /// Time (s from the start).
    pub time_s: f64,
    /// Geodetic position.
    pub position: Geodetic,
    /// ECEF position (m).
    pub position_ecef: Vec3<f64>,
    /// Ground velocity, ENU (m/s).
    pub velocity_enu: Vec3<f64>,
    /// Ground velocity, ECEF (m/s).
    pub velocity_ecef: Vec3<f64>,
    /// Time derivative of the ENU velocity components (m/s^2).
    pub acceleration_enu: Vec3<f64>,
    /// Attitude body (FRD) -> ENU.
    pub attitude: Quat<f64>,
    /// Roll (rad).
    pub roll: f64,
    /// Pitch (rad).
    pub pitch: f64,
    /// Yaw = heading, clockwise from north (rad, not wrapped).
    pub yaw: f64,
    /// Inertial angular rate omega_ib in the body (rad/s): what a perfect gyro measures.
    pub angular_rate_body: Vec3<f64>,
    /// Body rate relative to the ENU frame, omega_nb in the body (rad/s).
    pub body_rate_nav: Vec3<f64>,
    /// Specific force in the body (m/s^2): what a perfect accelerometer measures.
    pub specific_force_body: Vec3<f64>,
    /// Horizontal ground distance flown since the start (m).
    pub distance_m: f64,
}

/// The smooth flight of a scenario.
#[derive(Clone, Debug)]
pub struct Trajectory {
    speed: BlendedSignal,
    heading_rate: BlendedSignal,
    vertical_speed: BlendedSignal,
    heading0: f64,
    height0: f64,
    duration: f64,
    /// (latitude, longitude) at k * CHECKPOINT_S.
    checkpoints: Vec<(f64, f64)>,
    legs: Vec<LegSpan>,
}

/// Commands of one leg: speed, signed heading rate, vertical speed, duration.
struct LegCommand {
    speed: f64,
    heading_rate: f64,
    vertical_speed: f64,
    duration: f64,
}

fn leg_command(leg: &Leg, height: f64) -> Option<LegCommand> {
    let duration = leg_duration_s(leg, height)?;
    let (speed, heading_rate, vertical_speed) = match *leg {
        Leg::Climb {
            rate_mps,
            speed_mps,
            ..
        } => (speed_mps, 0.0, rate_mps),
        Leg::Descent {
            rate_mps,
            speed_mps,
            ..
        } => (speed_mps, 0.0, -rate_mps),
        Leg::Cruise { speed_mps, .. } => (speed_mps, 0.0, 0.0),
        Leg::Turn {
            heading_change_deg,
            rate,
            speed_mps,
        } => (
            speed_mps,
            heading_change_deg.signum() * turn_rate_rad_s(rate, speed_mps),
            0.0,
        ),
        Leg::Loiter {
            radius_m,
            direction,
            speed_mps,
            ..
        } => {
            let sign = if direction == Direction::Right {
                1.0
            } else {
                -1.0
            };
            (speed_mps, sign * speed_mps / radius_m, 0.0)
        }
    };
    Some(LegCommand {
        speed,
        heading_rate,
        vertical_speed,
        duration,
    })
}

impl Trajectory {
    /// Plan the flight of a validated scenario.
    pub fn new(scenario: &Scenario) -> Result<Self, SimError> {
        scenario.validate()?;
        let mut commands = Vec::with_capacity(scenario.legs.len());
        let mut height = scenario.start.height_m;
        for leg in &scenario.legs {
            // Validation guarantees a duration; keep the error path anyway.
            let c = leg_command(leg, height).ok_or_else(|| {
                SimError::Scenario(crate::scenario::ScenarioError::Parse(
                    "leg without a duration".into(),
                ))
            })?;
            if let Leg::Climb { to_height_m, .. } | Leg::Descent { to_height_m, .. } = leg {
                height = *to_height_m;
            }
            commands.push(c);
        }
        let mut legs = Vec::new();
        let mut t = 0.0;
        let (mut speed, mut rate, mut vs) = (Vec::new(), Vec::new(), Vec::new());
        for (i, c) in commands.iter().enumerate() {
            if i > 0 {
                let prev = &commands[i - 1];
                // Each blend takes at most half of each neighbouring leg.
                let width = scenario.blend_s.min(prev.duration).min(c.duration);
                let add = |list: &mut Vec<Blend>, delta: f64| {
                    if delta != 0.0 {
                        list.push(Blend {
                            centre_s: t,
                            delta,
                            width_s: width,
                        });
                    }
                };
                add(&mut speed, c.speed - prev.speed);
                add(&mut rate, c.heading_rate - prev.heading_rate);
                add(&mut vs, c.vertical_speed - prev.vertical_speed);
            }
            legs.push(LegSpan {
                index: i,
                start_s: t,
                end_s: t + c.duration,
            });
            t += c.duration;
        }
        let first = &commands[0];
        let mut trajectory = Self {
            speed: BlendedSignal::new(first.speed, speed),
            heading_rate: BlendedSignal::new(first.heading_rate, rate),
            vertical_speed: BlendedSignal::new(first.vertical_speed, vs),
            heading0: scenario.start.heading_deg.to_radians(),
            height0: scenario.start.height_m,
            duration: scenario.duration(),
            checkpoints: Vec::new(),
            legs,
        };
        trajectory.build_checkpoints(
            scenario.start.latitude_deg.to_radians(),
            scenario.start.longitude_deg.to_radians(),
        )?;
        Ok(trajectory)
    }

    /// Simulated time (s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Where each leg sits in time.
    pub fn legs(&self) -> &[LegSpan] {
        &self.legs
    }

    fn build_checkpoints(&mut self, lat0: f64, lon0: f64) -> Result<(), SimError> {
        let n = (self.duration / CHECKPOINT_S).ceil() as usize + 2;
        let mut points = Vec::with_capacity(n);
        let mut p = (lat0, lon0);
        points.push(p);
        for k in 0..n {
            p = self.rk4(k as f64 * CHECKPOINT_S, p, CHECKPOINT_S);
            if p.0.to_degrees().abs() > MAX_LATITUDE_DEG || !p.0.is_finite() {
                return Err(SimError::LatitudeOutOfRange {
                    latitude_deg: p.0.to_degrees(),
                });
            }
            points.push(p);
        }
        self.checkpoints = points;
        Ok(())
    }

    /// (d lat/dt, d lon/dt) at time `t` and latitude `lat`.
    fn position_rate(&self, t: f64, lat: f64) -> (f64, f64) {
        let (v, psi, h) = (self.speed.value(t), self.heading(t), self.height(t));
        let (ve, vn) = (v * psi.sin(), v * psi.cos());
        (
            vn / (meridian_radius(lat) + h),
            ve / ((prime_vertical_radius(lat) + h) * lat.cos()),
        )
    }

    fn rk4(&self, t: f64, p: (f64, f64), h: f64) -> (f64, f64) {
        let k1 = self.position_rate(t, p.0);
        let k2 = self.position_rate(t + 0.5 * h, p.0 + 0.5 * h * k1.0);
        let k3 = self.position_rate(t + 0.5 * h, p.0 + 0.5 * h * k2.0);
        let k4 = self.position_rate(t + h, p.0 + h * k3.0);
        (
            p.0 + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0),
            p.1 + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1),
        )
    }

    fn heading(&self, t: f64) -> f64 {
        self.heading0 + self.heading_rate.integral(t)
    }

    fn height(&self, t: f64) -> f64 {
        self.height0 + self.vertical_speed.integral(t)
    }

    /// Latitude and longitude (rad) at `t` (unchecked time).
    fn lat_lon(&self, t: f64) -> (f64, f64) {
        let k = ((t / CHECKPOINT_S).floor().max(0.0) as usize).min(self.checkpoints.len() - 2);
        let t0 = k as f64 * CHECKPOINT_S;
        if t == t0 {
            return self.checkpoints[k];
        }
        self.rk4(t0, self.checkpoints[k], t - t0)
    }

    /// The true state at `time_s`, which must lie in `[0, duration]` (a nanosecond of slack at
    /// the end absorbs rounding of sample times).
    pub fn truth(&self, time_s: f64) -> Result<TruthState, SimError> {
        if !(time_s.is_finite() && time_s >= 0.0 && time_s <= self.duration + 1e-9) {
            return Err(SimError::TimeOutOfRange {
                time_s,
                duration_s: self.duration,
            });
        }
        let t = time_s;
        let (v, v_dot) = (self.speed.value(t), self.speed.rate(t));
        let (psi, psi_dot, psi_ddot) = (
            self.heading(t),
            self.heading_rate.value(t),
            self.heading_rate.rate(t),
        );
        let (vu, vu_dot) = (self.vertical_speed.value(t), self.vertical_speed.rate(t));
        let h = self.height(t);
        let (lat, lon) = self.lat_lon(t);
        let position = Geodetic {
            latitude_rad: lat,
            longitude_rad: lon,
            height_m: h,
        };
        let position_ecef = geodetic_to_ecef(&position)?;

        let (sp, cp) = psi.sin_cos();
        let velocity_enu = Vec3::new(v * sp, v * cp, vu);
        let acceleration_enu = Vec3::new(
            v_dot * sp + v * psi_dot * cp,
            v_dot * cp - v * psi_dot * sp,
            vu_dot,
        );

        // Coordinated bank and flight-path pitch, with their exact rates.
        let lateral = v * psi_dot / BANK_GRAVITY;
        let roll = lateral.atan();
        let roll_dot = (v_dot * psi_dot + v * psi_ddot) / BANK_GRAVITY / (1.0 + lateral * lateral);
        let pitch = vu.atan2(v);
        let pitch_dot = (v * vu_dot - vu * v_dot) / (v * v + vu * vu);
        let attitude = Quat::from_euler(roll, pitch, psi);

        // Euler-rate kinematics of the z-y-x sequence: omega_nb in the body.
        let (sr, cr) = roll.sin_cos();
        let (sth, cth) = pitch.sin_cos();
        let body_rate_nav = Vec3::new(
            roll_dot - psi_dot * sth,
            pitch_dot * cr + psi_dot * sr * cth,
            -pitch_dot * sr + psi_dot * cr * cth,
        );
        let w_ie = earth_rate_enu(lat);
        let w_en = transport_rate_enu(velocity_enu.x, velocity_enu.y, lat, h);
        let c_bn: Mat3<f64> = attitude.to_dcm();
        let c_nb = c_bn.transpose();
        let angular_rate_body = body_rate_nav + c_nb.mul_vec(w_ie + w_en);
        let gravity = Vec3::new(0.0, 0.0, -normal_gravity(lat, h));
        let coriolis = (w_ie.scale(2.0) + w_en).cross(velocity_enu);
        let specific_force_body = c_nb.mul_vec(acceleration_enu + coriolis - gravity);

        Ok(TruthState {
            time_s: t,
            position,
            position_ecef,
            velocity_enu,
            velocity_ecef: enu_to_ecef(velocity_enu, lat, lon),
            acceleration_enu,
            attitude,
            roll,
            pitch,
            yaw: psi,
            angular_rate_body,
            body_rate_nav,
            specific_force_body,
            distance_m: self.speed.integral(t),
        })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::scenario::{Length, Start, TurnRate};
    use nav_runtime::geodesy::{rotation_enu_to_ecef, WGS84_OMEGA_E};

    /// A scenario with every leg kind, short blends between them.
    pub(crate) fn all_legs() -> Scenario {
        let mut s = crate::scenario::tests::minimal();
        s.start = Start {
            latitude_deg: 47.3,
            longitude_deg: 8.5,
            height_m: 450.0,
            heading_deg: 30.0,
        };
        s.legs = vec![
            Leg::Climb {
                to_height_m: 650.0,
                rate_mps: 4.0,
                speed_mps: 25.0,
            },
            Leg::Cruise {
                length: Length::Distance(1500.0),
                speed_mps: 35.0,
            },
            Leg::Turn {
                heading_change_deg: 120.0,
                rate: TurnRate::DegPerS(6.0),
                speed_mps: 35.0,
            },
            Leg::Loiter {
                radius_m: 300.0,
                turns: 1.0,
                direction: Direction::Left,
                speed_mps: 35.0,
            },
            Leg::Descent {
                to_height_m: 550.0,
                rate_mps: 2.0,
                speed_mps: 30.0,
            },
        ];
        s.validate().unwrap();
        s
    }

    /// Rotation vector of `a^T b` for DCMs (small angles), via quaternions.
    fn relative_rotation(a: &Mat3<f64>, b: &Mat3<f64>) -> Vec3<f64> {
        Quat::from_dcm(&a.transpose().mul_mat(b))
            .unwrap()
            .to_rotation_vector()
    }

    #[test]
    fn velocity_and_rates_match_numerical_derivatives() {
        let traj = Trajectory::new(&all_legs()).unwrap();
        let h = 1e-3;
        let mut worst = [0.0f64; 4];
        let mut t = 0.01;
        while t < traj.duration() - 0.01 {
            let s = traj.truth(t).unwrap();
            let (p, m) = (traj.truth(t + h).unwrap(), traj.truth(t - h).unwrap());
            // Velocity: central difference of the ECEF position.
            let fd_v = (p.position_ecef - m.position_ecef).scale(1.0 / (2.0 * h));
            worst[0] = worst[0].max((fd_v - s.velocity_ecef).norm());
            // Body rate relative to ENU: from the attitude's change.
            let (cp, cm) = (p.attitude.to_dcm(), m.attitude.to_dcm());
            let fd_w = relative_rotation(&cm, &cp).scale(1.0 / (2.0 * h));
            worst[1] = worst[1].max((fd_w - s.body_rate_nav).norm());
            // Inertial rate, independently in ECEF: omega_eb from C_be's change + Earth rate.
            let c_be = |x: &TruthState| {
                rotation_enu_to_ecef(x.position.latitude_rad, x.position.longitude_rad)
                    .mul_mat(&x.attitude.to_dcm())
            };
            let w_eb = relative_rotation(&c_be(&m), &c_be(&p)).scale(1.0 / (2.0 * h));
            let w_ib = w_eb
                + c_be(&s)
                    .transpose()
                    .mul_vec(Vec3::new(0.0, 0.0, WGS84_OMEGA_E));
            worst[2] = worst[2].max((w_ib - s.angular_rate_body).norm());
            // Specific force, independently in ECEF: a + 2 w x v - g.
            let a_e = (p.velocity_ecef - m.velocity_ecef).scale(1.0 / (2.0 * h));
            let c_en = rotation_enu_to_ecef(s.position.latitude_rad, s.position.longitude_rad);
            let g_e = c_en.mul_vec(Vec3::new(
                0.0,
                0.0,
                -normal_gravity(s.position.latitude_rad, s.position.height_m),
            ));
            let f_e = a_e
                + Vec3::new(0.0, 0.0, WGS84_OMEGA_E)
                    .cross(s.velocity_ecef)
                    .scale(2.0)
                - g_e;
            let f_b = c_be(&s).transpose().mul_vec(f_e);
            worst[3] = worst[3].max((f_b - s.specific_force_body).norm());
            t += 0.737;
        }
        // FD truncation ~ h^2/6 * third derivative and 1e-9 m / 2e-3 s of ECEF rounding.
        assert!(worst[0] < 1e-5, "velocity {worst:?}");
        assert!(worst[1] < 1e-7, "body rate {worst:?}");
        assert!(worst[2] < 1e-7, "inertial rate {worst:?}");
        assert!(worst[3] < 1e-4, "specific force {worst:?}");
    }

    #[test]
    fn coordinated_turn_banks_at_atan_v_omega_over_g_with_no_side_force() {
        let s = all_legs();
        let traj = Trajectory::new(&s).unwrap();
        let turn = &traj.legs()[2];
        let mid = 0.5 * (turn.start_s + turn.end_s);
        let x = traj.truth(mid).unwrap();
        let (v, w) = (35.0f64, 6f64.to_radians());
        let bank = (v * w / BANK_GRAVITY).atan();
        assert!((x.roll - bank).abs() < 1e-12, "{} vs {bank}", x.roll);
        // Right turn: right wing down (positive roll), heading increasing.
        assert!(x.roll > 0.0);
        // Coordinated: no side force up to Coriolis/transport terms (2 omega v ~ 5e-3 m/s^2),
        // and the normal load is g / cos(bank).
        assert!(
            x.specific_force_body.y.abs() < 0.01,
            "{:?}",
            x.specific_force_body
        );
        let g = normal_gravity(x.position.latitude_rad, x.position.height_m);
        assert!((x.specific_force_body.z + g / bank.cos()).abs() < 0.01);
        // The loiter bank is the other way.
        let loiter = &traj.legs()[3];
        let y = traj.truth(0.5 * (loiter.start_s + loiter.end_s)).unwrap();
        assert!((y.roll + (35.0f64 * 35.0 / 300.0 / BANK_GRAVITY).atan()).abs() < 1e-12);
    }

    #[test]
    fn loiter_circle_closes_with_the_commanded_radius() {
        let circle = |latitude_deg: f64| {
            let mut s = all_legs();
            s.start.latitude_deg = latitude_deg;
            s.legs = vec![Leg::Loiter {
                radius_m: 500.0,
                turns: 1.0,
                direction: Direction::Right,
                speed_mps: 40.0,
            }];
            Trajectory::new(&s).unwrap()
        };
        // At the equator north is a fixed direction along the circle: it closes exactly.
        let traj = circle(0.0);
        let start = traj.truth(0.0).unwrap();
        let end = traj.truth(traj.duration()).unwrap();
        let gap = (end.position_ecef - start.position_ecef).norm();
        assert!(gap < 1e-3, "gap {gap}");
        // Half-way round, the aircraft is one diameter away.
        let half = traj.truth(0.5 * traj.duration()).unwrap();
        let d = (half.position_ecef - start.position_ecef).norm();
        assert!((d - 1000.0).abs() < 0.05, "{d}");
        assert!((end.distance_m - 2.0 * std::f64::consts::PI * 500.0).abs() < 1e-6);
        // At 47 deg the heading is kept relative to the local meridian, which turns by
        // (lon - lon0) sin(lat) (up to 1.7e-4 rad on this circle), so the circle misses by
        // about v T times that: a few decimetres, not metres.
        let traj = circle(47.3);
        let gap = (traj.truth(traj.duration()).unwrap().position_ecef
            - traj.truth(0.0).unwrap().position_ecef)
            .norm();
        assert!(gap > 0.01 && gap < 0.5, "gap {gap}");
    }

    #[test]
    fn legs_reach_their_targets_and_motion_stays_smooth() {
        let s = all_legs();
        let traj = Trajectory::new(&s).unwrap();
        let climb_end = traj.truth(traj.legs()[0].end_s + s.blend_s).unwrap();
        assert!((climb_end.position.height_m - 650.0).abs() < 1e-9);
        let end = traj.truth(traj.duration()).unwrap();
        assert!((end.position.height_m - 550.0).abs() < 1e-9);
        // Heading after climb, cruise, +120 deg turn and a full left circle: 30 + 120 - 360.
        assert!(
            (end.yaw.to_degrees() + 210.0).abs() < 1e-9,
            "{}",
            end.yaw.to_degrees()
        );
        // Bounded, continuous accelerations: sampled every 10 ms, the specific force never
        // jumps by more than what the blends' jerk allows (< 0.1 m/s^2 per 10 ms here).
        let mut previous = traj.truth(0.0).unwrap();
        let mut t = 0.01;
        let mut max_jump: f64 = 0.0;
        let mut max_accel: f64 = 0.0;
        while t <= traj.duration() {
            let x = traj.truth(t).unwrap();
            max_jump = max_jump.max((x.specific_force_body - previous.specific_force_body).norm());
            max_accel = max_accel.max(x.acceleration_enu.norm());
            previous = x;
            t += 0.01;
        }
        assert!(max_jump < 0.1, "jump {max_jump}");
        // Largest acceleration: the climb-to-cruise blend (4 s) changes the speed by 10 m/s and
        // the vertical speed by 4 m/s at once, with the smootherstep's peak slope 15/8:
        // hypot(10, 4) * 15/8 / 4 = 5.05 m/s^2 (the loiter's centripetal 35^2/300 = 4.1 is less).
        let bound = 10f64.hypot(4.0) * 15.0 / 8.0 / 4.0;
        assert!(max_accel <= bound + 1e-6, "accel {max_accel} vs {bound}");
    }

    #[test]
    fn times_outside_the_flight_are_errors() {
        let traj = Trajectory::new(&all_legs()).unwrap();
        assert!(matches!(
            traj.truth(-1.0),
            Err(SimError::TimeOutOfRange { .. })
        ));
        assert!(traj.truth(traj.duration() + 1.0).is_err());
        assert!(traj.truth(f64::NAN).is_err());
    }
}
