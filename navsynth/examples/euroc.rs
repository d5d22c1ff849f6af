//! EuRoC V1_01_easy, first 30 s, through nav-runtime's navlog replay with the EuRoC MAV's
//! filter (models/euroc-mav.ron: ADIS16448 figures, cam0 mount and lever arm, 8 landmark
//! slots). It prints one row per configuration, so that what limits the drift can be read off:
//!
//! - `triangulated`: map building by triangulation (a new track is held until its ray has
//!   turned by the minimum parallax, then initialised on the level plane through the two rays'
//!   intersection), with the documented barometer-like altimeter (truth + 0.1 m white noise);
//! - the same with a 1 mm altimeter: the model's two-channel INS takes the altitude as exact,
//!   and indoors, at 1-3 m ranges, a few centimetres of height noise are several pixels;
//! - `flat floor`: map building on the floor plane (z = 0), 1 mm altimeter;
//! - `Vicon map`: map-based, landmarks triangulated from the Vicon poses over their whole
//!   tracks (a ceiling for the filter with near-perfect landmarks, not a navigation result).
//!
//! `cargo run --release -p navsynth --example euroc` (from the repository root).

use nav_replay::euroc::{geodetic_of, read_eqvio, read_truth, write_navlog, ALTIMETER_SIGMA_M};
use nav_replay::filters::euroc_f64 as filter;
use nav_runtime::geodesy::{geodetic_to_ecef, Geodetic};
use nav_runtime::landmarks::MapEntry;
use nav_runtime::log::LogReader;
use nav_runtime::math::{Mat3, Vec3};
use nav_runtime::replay::{Replay, ReplayCounts, ReplaySettings, Step};
use nav_runtime::rest::RestThresholds;
use std::collections::HashMap;
use std::path::Path;

/// At rest on the EuRoC MAV, motors running (measured over 64-sample windows of the first
/// 4.5 s, before take-off at 5.0 s): specific-force magnitude std 0.07-0.95 m/s^2, compensated
/// rate RMS 0.01-0.12 rad/s; in flight the std is 1.3-2.7 m/s^2.
const REST: RestThresholds = RestThresholds {
    specific_force_std_mps2: 1.0,
    angular_rate_rms_radps: 0.15,
};

/// Time constant of the baro-inertial vertical channel, s.
const BARO_INERTIAL_TAU_S: f64 = 3.0;

/// Minimum parallax of the triangulated map building, degrees.
const MIN_PARALLAX_DEG: f64 = 5.0;

/// One Vicon-posed sighting: camera position, camera-to-world rotation, image point.
type Sighting = (Vec3<f64>, Mat3<f64>, [f64; 2]);

/// Landmark id -> position (ECEF relative to the log's origin).
type Map = HashMap<u32, [f64; 3]>;

struct Run {
    travelled_m: f64,
    final_error_m: f64,
    max_error_m: f64,
    counts: ReplayCounts,
}

fn run(bytes: &[u8], settings: &ReplaySettings, map: &Map, diag_map: &Map) -> Result<Run, String> {
    let lookup = |id: u32| {
        map.get(&id).map(|p| MapEntry {
            position: *p,
            sigma: 0.05,
        })
    };
    let mut replay: Replay<_, _, 8> =
        Replay::new(bytes, filter::Filter::new(), settings, lookup).map_err(|e| e.to_string())?;
    let (mut travelled_m, mut previous, mut final_error_m) = (0.0, None, 0.0);
    let diag = std::env::var("DIAG").is_ok();
    let mut seen = std::collections::HashSet::new();
    while let Some(step) = replay.step() {
        let step = step.map_err(|e| e.to_string())?;
        if diag {
            if let Step::Camera(_) = step {
                let nav = replay.navigator();
                for slot in 0..8 {
                    if let Some(e) = nav.landmarks().entry(slot) {
                        if seen.insert((e.track_id, e.first_frame)) {
                            if let Some(v) = diag_map.get(&e.track_id) {
                                let d = Vec3::from_array(e.reference) - Vec3::from_array(*v);
                                let i = 21 + 3 * slot;
                                use nav_runtime::filter::ErrorStateFilter;
                                let sig = (0..3)
                                    .map(|k| nav.filter().covariance(i + k, i + k).unwrap().sqrt())
                                    .collect::<Vec<_>>();
                                println!("frame {} track {} init err {:.3} {:.3} {:.3} |{:.3}| sig {:.3} {:.3} {:.3}", e.first_frame, e.track_id, d.x, d.y, d.z, d.norm(), sig[0], sig[1], sig[2]);
                            }
                        }
                    }
                }
            }
        }
        if let Step::Truth(t, (e, n)) = step {
            let p = geodetic_to_ecef(&Geodetic {
                latitude_rad: t.latitude_rad,
                longitude_rad: t.longitude_rad,
                height_m: t.height_m,
            })
            .map_err(|e| format!("{e:?}"))?;
            if let Some(q) = previous {
                travelled_m += (p - q).norm();
            }
            previous = Some(p);
            final_error_m = (e * e + n * n).sqrt();
            if diag && (t.time_s * 20.0).round() as i64 % 40 == 0 {
                println!(
                    "t {:.1} err {e:.3} {n:.3} travelled {travelled_m:.2}",
                    t.time_s
                );
            }
        }
    }
    let counts = *replay.counts();
    Ok(Run {
        travelled_m,
        final_error_m,
        max_error_m: counts.max_truth_error_m,
        counts,
    })
}

/// Every track of at least 5 frames triangulated from the Vicon camera poses (least squares
/// over all its rays, kept if it reprojects within 2 px RMS), as
/// ECEF relative to the log's origin.
fn vicon_map(
    log: &nav_replay::euroc::EurocLog,
    truth: &[nav_replay::euroc::TruthSample],
    lever: Vec3<f64>,
    origin: Vec3<f64>,
) -> Map {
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
        let (mut a, mut b) = ([[0.0; 3]; 3], [0.0; 3]);
        for (camera, to_world, z) in &obs {
            let d = to_world.mul_vec(Vec3::new(z[0], z[1], 1.0));
            let d = d.scale(1.0 / d.norm()).to_array();
            let c = camera.to_array();
            for i in 0..3 {
                for j in 0..3 {
                    let m = f64::from(u8::from(i == j)) - d[i] * d[j];
                    a[i][j] += m;
                    b[i] += m * c[j];
                }
            }
        }
        let Some(p) = solve3(a, b) else { continue };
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

/// `a x = b` by Cramer's rule (`None` when `a` is near singular).
fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<Vec3<f64>> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    if d.abs() <= 1e-9 || d.is_nan() {
        return None;
    }
    let column = |k: usize| {
        let mut m = a;
        for (row, v) in m.iter_mut().zip(b) {
            row[k] = v;
        }
        det(m) / d
    };
    Some(Vec3::new(column(0), column(1), column(2)))
}

fn main() -> Result<(), String> {
    let dir = Path::new("../shared/data/euroc-v1_01");
    let log = read_eqvio(&dir.join("eqvio_processed_30s.csv"))?;
    let truth = read_truth(&dir.join("V1_01_easy.csv"))?;
    let model =
        nav_model::load_model(Path::new("models/euroc-mav.ron")).map_err(|e| e.render(false))?;
    let parameter = |n: &str| {
        model
            .parameters
            .iter()
            .find(|p| p.name == n)
            .map(|p| p.value)
            .ok_or(format!("models/euroc-mav.ron has no parameter {n}"))
    };
    let lever = [
        parameter("lever_x")?,
        parameter("lever_y")?,
        parameter("lever_z")?,
    ];
    let index = |n: &str| {
        filter::STATE_NAMES
            .iter()
            .position(|s| *s == n)
            .ok_or(format!("the filter has no state {n}"))
    };
    let mut building = ReplaySettings::closed_loop(
        filter::INTEGRITY,
        [index("x1")?, index("x2")?],
        Some((index("dR1_1")?, 3)),
    );
    building.camera_lever_m = lever;
    building.rest_detection = std::env::var("NOZUPT").is_err().then_some(REST);
    building.baro_inertial_tau_s = Some(
        std::env::var("TAU")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(BARO_INERTIAL_TAU_S),
    )
    .filter(|t| *t > 0.0);
    // The moving-object screen is made for terrain hundreds of metres below (a landmark's
    // ground point must stay within `landmark_ground_sigma_m`); in the room it banned 88 of
    // 109 triangulated tracks and the drift was 4x larger (57 % against 14 %, measured), so
    // the triangulated and map-based runs go without it and rely on the gate.
    let map_settings = ReplaySettings {
        screen_landmarks: false,
        ..building
    };
    let mut triangulated = map_settings;
    triangulated.triangulation_min_parallax_rad = Some(MIN_PARALLAX_DEG.to_radians());
    let (documented, exact) = (
        write_navlog(&log, &truth, 1, ALTIMETER_SIGMA_M)?,
        write_navlog(&log, &truth, 1, 0.001)?,
    );
    let origin = LogReader::new(&exact)
        .map_err(|e| e.to_string())?
        .header()
        .origin_ecef;
    let map = vicon_map(&log, &truth, Vec3::from_array(lever), origin);
    let vmap = map.clone();
    // The same log, map-based (header byte 331 of the body: docs/replay-log.md).
    let mut map_based = exact.clone();
    map_based[10 + 331] = 0;
    let none = HashMap::new();
    println!(
        "| configuration | altimeter | final horizontal error | % of distance | worst | updates accepted / rejected | slots initialised | tracks banned |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let rows: [(&str, &[u8], &ReplaySettings, &Map, &str); 4] = [
        (
            "triangulated (5 deg)",
            &documented,
            &triangulated,
            &none,
            "0.1 m",
        ),
        ("triangulated (5 deg)", &exact, &triangulated, &none, "1 mm"),
        ("flat floor", &exact, &building, &none, "1 mm"),
        (
            "Vicon map (ceiling)",
            &map_based,
            &map_settings,
            &map,
            "1 mm",
        ),
    ];
    let diag = std::env::var("DIAG").is_ok();
    for (name, bytes, settings, map, altimeter) in rows {
        let r = run(bytes, settings, map, &vmap)?;
        println!(
            "| {name} | {altimeter} | {:.2} m | {:.1} % of {:.2} m | {:.2} m | {} / {} | {} | {} |",
            r.final_error_m,
            100.0 * r.final_error_m / r.travelled_m,
            r.travelled_m,
            r.max_error_m,
            r.counts.landmark_accepted,
            r.counts.landmark_rejected,
            r.counts.landmark_initialised,
            r.counts.landmark_banned,
        );
        if diag {
            println!("zupt {}", r.counts.zero_velocity_accepted);
        }
    }
    Ok(())
}
