// Integration test copied into a generated filter crate (one landmark slot, tactical model)
// by nav-codegen's `generated_filter_is_a_landmark_filter_the_manager_can_drive` test; the
// constants SIGMA_IMAGE and SIGMA_TERRAIN (from the model's parameters), ALERT_LIMIT_M and
// LANDMARK_WINDOW (the integrity settings the test gave the model) are prepended.
//
// It drives the generated filter through nav-runtime's `LandmarkFilter` trait and its
// `LandmarkManager`, and checks the map-building initialisation against an independent
// oracle: the runtime's own reference computation (`ray_terrain_intersection`) evaluated at
// the true pose that the model's sign conventions give for a perturbed error state,
// differentiated by central differences.

use nav_runtime::filter::{ErrorStateFilter, LandmarkFilter, NavSnapshot};
use nav_runtime::geodesy::{meridian_radius, prime_vertical_radius, rotation_enu_to_ecef};
use nav_runtime::landmarks::{
    ray_terrain_intersection, LandmarkError, LandmarkManager, LandmarkMode, MapEntry, NoMap,
    ReferenceSource, TerrainSample,
};
use nav_runtime::math::{Mat3, Vec3};

use generated_filter::{idx, Filter, Inputs, INTEGRITY, N_STATES};

/// The model's nadir mount `M0 = rot_z(pi/2)` (no misalignment in the tactical profile).
fn mount() -> Mat3<f64> {
    Mat3::from_rows([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
}

/// Level flight heading north at 800 m, 300 m above the terrain used below.
fn pose() -> NavSnapshot<f64> {
    NavSnapshot {
        lat: 0.84,
        lon: 0.2,
        h: 800.0,
        c_bn: [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]],
        f_b: [0.0, 0.0, -9.8],
        r_e: [3.0, -2.0, 1.0],
        ..Default::default()
    }
}

const H_GROUND: f64 = 500.0;
/// The terrain gradient under the landmark: the height the terrain model gives is off by
/// this times the INS horizontal position error.
const SLOPE: [f64; 2] = [0.03, -0.05];
const TERRAIN: TerrainSample<f64> = TerrainSample {
    height: H_GROUND,
    slope: SLOPE,
};
const Z: [f64; 2] = [0.05, -0.08];

/// The true pose behind nominal `s` for INS errors `x`, in the model's conventions
/// (ins-19.ron: errors are computed - true; C_true = (I + skew(phi)) C_ins).
fn true_pose(s: &NavSnapshot<f64>, x: &[f64; N_STATES]) -> NavSnapshot<f64> {
    let (x1, x2) = (x[idx::X1], x[idx::X2]);
    let phi = Vec3::new(x[idx::ALPHA], x[idx::BETA], x[idx::GAMMA]);
    let c1 = rotation_enu_to_ecef(s.lat, s.lon);
    let mut t = *s;
    t.lat = s.lat - x2 / (meridian_radius(s.lat) + s.h);
    t.lon = s.lon - x1 / ((prime_vertical_radius(s.lat) + s.h) * s.lat.cos());
    t.r_e = (Vec3::from_array(s.r_e) - c1.mul_vec(Vec3::new(x1, x2, 0.0))).to_array();
    t.c_bn = Mat3::identity()
        .add(&Mat3::skew(phi))
        .mul_mat(&Mat3::from_rows(s.c_bn))
        .m;
    t
}

fn reference(s: &NavSnapshot<f64>, z: [f64; 2], h_ground: f64) -> Vec3<f64> {
    Vec3::from_array(ray_terrain_intersection(s, &mount(), z, h_ground).unwrap())
}

/// d(dR)/d(x_k) with dR = reference(nominal pose) - reference(true pose).
fn error_column(k: usize, step: f64) -> Vec3<f64> {
    let s = pose();
    let at = |sign: f64| {
        let mut x = [0.0; N_STATES];
        x[k] = sign * step;
        // The true landmark sits on the true terrain: the model's height was read where the
        // INS (x1, x2 off) put the ground point.
        let true_height = H_GROUND - (SLOPE[0] * x[idx::X1] + SLOPE[1] * x[idx::X2]);
        reference(&true_pose(&s, &x), Z, true_height)
    };
    (at(-1.0) - at(1.0)).scale(1.0 / (2.0 * step))
}

#[test]
fn map_building_through_the_manager_follows_the_runtime_reference() {
    let s = pose();
    let inputs = Inputs::from(&s);
    let mut filter = Filter::new();
    let prior: Vec<f64> = (0..N_STATES)
        .map(|i| filter.covariance(i, i).unwrap())
        .collect();
    assert_eq!(<Filter as LandmarkFilter>::SLOTS, 1);
    let mut manager = LandmarkManager::<f64, 1>::new(LandmarkMode::MapBuilding, mount(), 5);
    manager.begin_frame();
    let sighting = manager
        .observe(&mut filter, &inputs, &s, 42, Z, &NoMap, TERRAIN)
        .unwrap();
    assert!(sighting.initialised && !sighting.use_now);
    assert_eq!(
        manager.entry(sighting.slot).unwrap().source,
        ReferenceSource::Built
    );
    let p_ref = reference(&s, Z, H_GROUND);
    assert_eq!(Vec3::from_array(sighting.reference), p_ref);

    // Jacobian columns of every uncertain source, scaled by its standard deviation.
    let mut columns: Vec<(Option<usize>, Vec3<f64>)> = Vec::new();
    for (k, step) in [
        (idx::X1, 1e-3),
        (idx::X2, 1e-3),
        (idx::ALPHA, 1e-6),
        (idx::BETA, 1e-6),
        (idx::GAMMA, 1e-6),
    ] {
        columns.push((Some(k), error_column(k, step).scale(prior[k].sqrt())));
    }
    for k in 0..2 {
        let (mut plus, mut minus) = (Z, Z);
        plus[k] += 1e-6;
        minus[k] -= 1e-6;
        let d = (reference(&s, plus, H_GROUND) - reference(&s, minus, H_GROUND)).scale(1.0 / 2e-6);
        columns.push((None, d.scale(SIGMA_IMAGE)));
    }
    let d = (reference(&s, Z, H_GROUND + 1e-3) - reference(&s, Z, H_GROUND - 1e-3)).scale(500.0);
    columns.push((None, d.scale(SIGMA_TERRAIN)));

    let b = idx::DR1_1;
    for r in 0..3 {
        for c in 0..3 {
            let expected: f64 = columns
                .iter()
                .map(|(_, v)| v.to_array()[r] * v.to_array()[c])
                .sum();
            let got = filter.covariance(b + r, b + c).unwrap();
            let scale = (filter.covariance(b + r, b + r).unwrap()
                * filter.covariance(b + c, b + c).unwrap())
            .sqrt();
            assert!(
                (got - expected).abs() <= 1e-6 * scale,
                "P(dR{r}, dR{c}): {got} vs {expected}"
            );
        }
        // Correlation with the INS errors: only position and attitude enter the reference.
        for k in 0..b {
            let expected = columns
                .iter()
                .find(|(i, _)| *i == Some(k))
                .map_or(0.0, |(_, v)| v.to_array()[r] * prior[k].sqrt());
            let got = filter.covariance(b + r, k).unwrap();
            let scale = (filter.covariance(b + r, b + r).unwrap() * prior[k]).sqrt();
            assert!(
                (got - expected).abs() <= 1e-6 * scale,
                "P(dR{r}, {}): {got} vs {expected}",
                <Filter as ErrorStateFilter>::STATE_NAMES[k]
            );
        }
    }

    // The reference lies on the ray through Z: seen again from the same pose, the predicted
    // image point is Z, so the innovation vanishes.
    let outcome =
        LandmarkFilter::update_landmark(&mut filter, sighting.slot, &inputs, sighting.reference, Z)
            .unwrap();
    assert!(
        outcome.innovation.iter().all(|v| v.abs() < 1e-12),
        "{outcome:?}"
    );
    assert!(outcome.accepted);

    // Dropping the track frees the slot; a map-based landmark is then uncorrelated.
    assert_eq!(manager.end_track(&mut filter, 42), Ok(0));
    let mut combined = LandmarkManager::<f64, 1>::new(LandmarkMode::Combined, mount(), 5);
    let map = |id: u32| {
        (id == 7).then_some(MapEntry {
            position: p_ref.to_array(),
            sigma: 0.5,
        })
    };
    let from_map = combined
        .observe(&mut filter, &inputs, &s, 7, Z, &map, TERRAIN)
        .unwrap();
    assert!(from_map.use_now);
    assert_eq!(filter.covariance(b, b), Some(0.25));
    assert!((0..b).all(|k| filter.covariance(b, k) == Some(0.0)));
    // One slot only: a second landmark does not fit.
    assert_eq!(
        combined.observe(&mut filter, &inputs, &s, 8, Z, &map, TERRAIN),
        Err(LandmarkError::TableFull)
    );
}

#[test]
fn trait_calls_check_their_inputs_and_change_nothing_on_error() {
    let inputs = Inputs::from(&pose());
    let mut filter = Filter::new();
    let before = filter.clone();
    // Fully qualified: the inherent methods of the same names take the model's own structs.
    let e = nav_runtime::filter::FilterError::NonFinite;
    // A non-finite image point, terrain height or slope.
    for (z, h, slope) in [
        ([f64::NAN, 0.0], H_GROUND, SLOPE),
        (Z, f64::INFINITY, SLOPE),
        (Z, H_GROUND, [0.0, f64::NAN]),
    ] {
        assert_eq!(
            LandmarkFilter::init_landmark_map_building(&mut filter, 0, &inputs, z, h, slope),
            Err(e),
            "{z:?} {h} {slope:?}"
        );
    }
    assert_eq!(
        LandmarkFilter::init_landmark_map_building(&mut filter, 1, &inputs, Z, H_GROUND, SLOPE),
        Err(nav_runtime::filter::FilterError::BadSlot)
    );
    assert_eq!(filter, before);
}

#[test]
fn integrity_thresholds_come_from_the_model_and_are_valid() {
    let expected = nav_runtime::integrity::IntegrityConfig {
        horizontal_alert_limit_m: ALERT_LIMIT_M,
        landmark_window: LANDMARK_WINDOW,
        landmark_ground_sigma_m: GROUND_SIGMA_M,
        ..nav_runtime::integrity::IntegrityConfig::DEFAULT
    };
    assert_eq!(INTEGRITY, expected);
    assert_eq!(INTEGRITY.validate(), Ok(()));
}
