//! Fly a scenario through the sensor stream and print what it produced: event counts, satellites
//! in view, landmarks per frame, run time, and the free-inertial drift of nav-runtime's INS fed
//! with the stream's IMU increments (perfect sensors and the given class profile), as a sanity
//! figure for the simulator (no filter involved).
//!
//! `cargo run -p nav-sim --release --example scenario_stats -- scenarios/table1.ron models/tactical.ron`

use std::time::Instant;

use nav_runtime::geodesy::Geodetic;
use nav_runtime::ins::Ins;
use nav_sim::metrics::horizontal_error_m;
use nav_sim::{Scenario, SensorEvent, SensorProfile, SensorStream};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let scenario_path = args
        .get(1)
        .map(String::as_str)
        .unwrap_or("scenarios/table1.ron");
    let profile_path = args
        .get(2)
        .map(String::as_str)
        .unwrap_or("models/tactical.ron");
    let scenario = Scenario::load(scenario_path)?;
    let profile = SensorProfile::load(profile_path)?;
    println!(
        "scenario {} ({:.0} s), profile {}",
        scenario.name,
        scenario.duration(),
        profile.name
    );
    for (label, p) in [("perfect", SensorProfile::perfect()), ("profile", profile)] {
        let started = Instant::now();
        let stream = SensorStream::new(&scenario, &p, 1)?;
        let trajectory = stream.trajectory().clone();
        // Start the INS at the truth so the drift shows the sensors alone.
        let mut init = stream.initial_alignment().ins_init;
        let t0 = &stream.initial_alignment().truth;
        init.latitude = t0.position.latitude_rad;
        init.longitude = t0.position.longitude_rad;
        init.velocity_enu = t0.velocity_enu;
        init.attitude = t0.attitude;
        let mut ins = Ins::new(&init)?;
        let (mut imu, mut gnss, mut frames, mut alt) = (0u64, 0u64, 0u64, 0u64);
        let (mut sats, mut points) = (0usize, 0usize);
        let mut marks = vec![1_000.0, 10_000.0, 50_000.0, 100_000.0];
        let (mut height, mut vertical) = (t0.position.height_m, t0.velocity_enu.z);
        for event in stream {
            match event? {
                SensorEvent::Imu(s) => {
                    imu += 1;
                    ins.step_with_vertical(&s.increment, height, vertical)?;
                    let truth = trajectory.truth(s.time_s)?;
                    if marks.first().is_some_and(|m| truth.distance_m >= *m) {
                        let sol = ins.solution();
                        let est = Geodetic {
                            latitude_rad: sol.latitude,
                            longitude_rad: sol.longitude,
                            height_m: sol.height,
                        };
                        let (e, n) = horizontal_error_m(&est, &truth.position)?;
                        let err = e.hypot(n);
                        println!(
                            "  {label}: free-inertial error at {:>6.0} m flown ({:>6.0} s): {err:>10.3e} m = {:.3e} % of distance",
                            truth.distance_m,
                            s.time_s,
                            100.0 * err / truth.distance_m
                        );
                        marks.remove(0);
                    }
                }
                SensorEvent::Altimeter(a) => {
                    alt += 1;
                    height = a.height_m;
                    vertical = a.vertical_speed_mps;
                }
                SensorEvent::Gnss(e) => {
                    gnss += 1;
                    sats += e.measurements.len();
                }
                SensorEvent::Camera(f) => {
                    frames += 1;
                    points += f.observations.len();
                }
            }
        }
        println!(
            "  {label}: {imu} IMU, {alt} altimeter, {gnss} GNSS epochs ({:.1} satellites each), {frames} frames ({:.1} landmarks each), {:.2} s",
            sats as f64 / gnss.max(1) as f64,
            points as f64 / frames.max(1) as f64,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
