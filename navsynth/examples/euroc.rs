//! EuRoC V1_01_easy, first 30 s, through nav-runtime's navlog replay with the EuRoC MAV's
//! filter (models/euroc-mav.ron: ADIS16448 figures, cam0 mount and lever arm, the vertical
//! channel estimated with barometer updates, zero-velocity updates at rest, 8 landmark slots
//! built by triangulation; `nav_replay::euroc::replay_settings`). One row per configuration,
//! so that what each part contributes can be read off:
//!
//! - `as shipped`: the above, with the importer's barometer (truth + 0.1 m white noise), for
//!   five noise seeds;
//! - `no zero-velocity updates`: the MAV stands for 5 s before take-off, with no parallax for
//!   the camera, and the INS drifts;
//! - `flat floor`: map building on the floor plane (z = 0) instead of by triangulation, with the
//!   moving-object screen (the first run's method);
//! - `Vicon map`: map-based, landmarks triangulated from the Vicon poses over their whole
//!   tracks (a ceiling for the filter with near-perfect landmarks, not a navigation result).
//!
//! `cargo run --release -p navsynth --example euroc` (from the repository root).

use nav_replay::euroc::{
    camera_lever, geodetic_of, read_eqvio, read_truth, replay_settings, run_vio, write_navlog,
    EurocLog, TruthSample, VioRun, ALTIMETER_SIGMA_M,
};
use nav_replay::filters::euroc_f64::Filter;
use nav_runtime::geodesy::geodetic_to_ecef;
use nav_runtime::landmarks::{MapEntry, NoMap};
use nav_runtime::log::LogReader;
use nav_runtime::math::{Mat3, Vec3};
use nav_runtime::replay::ReplaySettings;
use std::collections::HashMap;
use std::path::Path;

/// One Vicon-posed sighting: camera position, camera-to-world rotation, image point.
type Sighting = (Vec3<f64>, Mat3<f64>, [f64; 2]);

/// Landmark id -> position (ECEF relative to the log's origin).
type Map = HashMap<u32, [f64; 3]>;

/// Every track of at least 5 frames triangulated from the Vicon camera poses (least squares
/// over all its rays, kept if it reprojects within 2 px RMS), as
/// ECEF relative to the log's origin.
fn vicon_map(log: &EurocLog, truth: &[TruthSample], lever: Vec3<f64>, origin: Vec3<f64>) -> Map {
    let mut rays: HashMap<u32, Vec<Sighting>> = HashMap::new();
    for frame in &log.frames {
        let Some(s) = truth.iter().min_by(|a, b| {
            (a.time_s - frame.time_s)
                .abs()
                .total_cmp(&(b.time_s - frame.time_s).abs())
        }) else {
            continue;
        };
        let body = s.attitude.to_dcm();
        let camera = s.position + body.mul_vec(lever);
        let to_world = body.mul_mat(&log.camera_to_body);
        for (id, z) in &frame.tracks {
            rays.entry(*id).or_default().push((camera, to_world, *z));
        }
    }
    let mut map = HashMap::new();
    for (id, obs) in rays {
        if obs.len() < 5 {
            continue;
        }
        // Least squares: the point nearest to every ray, sum (I - d d^T)(p - c) = 0.
        let (mut a, mut b) = (nalgebra::Matrix3::zeros(), nalgebra::Vector3::zeros());
        for (camera, to_world, z) in &obs {
            let d = to_world.mul_vec(Vec3::new(z[0], z[1], 1.0));
            let d = nalgebra::Vector3::from(d.scale(1.0 / d.norm()).to_array());
            let m = nalgebra::Matrix3::identity() - d * d.transpose();
            a += m;
            b += m * nalgebra::Vector3::from(camera.to_array());
        }
        let Some(p) = a.lu().solve(&b) else { continue };
        let p = Vec3::new(p.x, p.y, p.z);
        let rms = (obs
            .iter()
            .map(|o| {
                let q = o.1.transpose().mul_vec(p - o.0);
                (q.x / q.z - o.2[0]).powi(2) + (q.y / q.z - o.2[1]).powi(2)
            })
            .sum::<f64>()
            / obs.len() as f64)
            .sqrt();
        let fits = rms * 458.654 < 2.0;
        if fits {
            if let Ok(e) = geodetic_to_ecef(&geodetic_of(p)) {
                map.insert(id, (e - origin).to_array());
            }
        }
    }
    map
}

fn main() -> Result<(), String> {
    let dir = Path::new("../shared/data/euroc-v1_01");
    let log = read_eqvio(&dir.join("eqvio_processed_30s.csv"))?;
    let truth = read_truth(&dir.join("V1_01_easy.csv"))?;
    let model =
        nav_model::load_model(Path::new("models/euroc-mav.ron")).map_err(|e| e.render(false))?;
    let lever = camera_lever(&model)?;
    let shipped = replay_settings(lever)?;
    println!(
        "| configuration | final horizontal error | % of distance | worst horizontal | final height error | landmark updates accepted / rejected | slots initialised | zero-velocity updates | altimeter updates accepted / rejected |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let row = |name: &str, r: &VioRun| {
        println!(
            "| {name} | {:.3} m | {:.2} % of {:.2} m | {:.3} m | {:+.3} m | {} / {} | {} | {} | {} / {} |",
            r.final_horizontal_m,
            100.0 * r.final_horizontal_m / r.travelled_m,
            r.travelled_m,
            r.worst_horizontal_m,
            r.final_vertical_m,
            r.counts.landmark_accepted,
            r.counts.landmark_rejected,
            r.counts.landmark_initialised,
            r.counts.zero_velocity_accepted,
            r.altimeter_updates.0,
            r.altimeter_updates.1,
        );
    };
    let navlog = |seed: u64| write_navlog(&log, &truth, seed, ALTIMETER_SIGMA_M);
    for seed in 1..=5 {
        row(
            &format!("as shipped, seed {seed}"),
            &run_vio(&navlog(seed)?, &shipped, Filter::new(), NoMap)?,
        );
    }
    let bytes = navlog(1)?;
    let no_rest = ReplaySettings {
        rest_detection: None,
        ..shipped
    };
    row(
        "no zero-velocity updates",
        &run_vio(&bytes, &no_rest, Filter::new(), NoMap)?,
    );
    let floor = ReplaySettings {
        triangulation_min_parallax_rad: None,
        screen_landmarks: true,
        ..shipped
    };
    row(
        "flat floor, screen on",
        &run_vio(&bytes, &floor, Filter::new(), NoMap)?,
    );
    let origin = LogReader::new(&bytes)
        .map_err(|e| e.to_string())?
        .header()
        .origin_ecef;
    let map = vicon_map(&log, &truth, Vec3::from_array(lever), origin);
    // The same log, map-based (header byte 331 of the body: docs/replay-log.md).
    let mut map_based = bytes.clone();
    map_based[10 + 331] = 0;
    let lookup = |id: u32| {
        map.get(&id).map(|p| MapEntry {
            position: *p,
            sigma: 0.05,
        })
    };
    row(
        "Vicon map (ceiling)",
        &run_vio(&map_based, &shipped, Filter::new(), lookup)?,
    );
    Ok(())
}
