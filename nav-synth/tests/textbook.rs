//! The derived matrices equal independent hand derivations (tests/oracles): the INS F equals
//! the textbook phi-angle error model, and the optical H (derived from the collinearity
//! equation) equals the source's four-term error model, as do the GNSS rows; entry by entry,
//! at random operating points.

#![allow(clippy::needless_range_loop)]

mod oracles;

use std::f64::consts::PI;

use nav_synth::derive::{derive, Derivation};
use nav_synth::graph::FnEnv;
use nav_synth::SynthOptions;
use oracles::InsOperatingPoint;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn model() -> nav_model::Model {
    nav_model::load_model(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../models/tactical.ron"
    ))
    .unwrap()
}

fn rotation(rng: &mut ChaCha8Rng) -> [[f64; 3]; 3] {
    let (r, p, y): (f64, f64, f64) = (
        rng.random_range(-0.6..0.6),
        rng.random_range(-0.5..0.5),
        rng.random_range(-PI..PI),
    );
    let (sr, cr, sp, cp, sy, cy) = (r.sin(), r.cos(), p.sin(), p.cos(), y.sin(), y.cos());
    // body (FRD) -> NED, then NED -> ENU
    let ned = [
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp],
    ];
    [ned[1], ned[0], [-ned[2][0], -ned[2][1], -ned[2][2]]]
}

struct Point {
    op: InsOperatingPoint,
    r_e: [f64; 3],
    values: std::collections::HashMap<String, f64>,
}

fn random_point(rng: &mut ChaCha8Rng, m: &nav_model::Model) -> Point {
    let lat = rng.random_range(-70.0f64..70.0).to_radians();
    let lon = rng.random_range(-PI..PI);
    let h = rng.random_range(0.0..3000.0);
    let v_n = [
        rng.random_range(-40.0..40.0),
        rng.random_range(-40.0..40.0),
        rng.random_range(-3.0..3.0),
    ];
    let c_bn = rotation(rng);
    let f_n = [
        rng.random_range(-2.0..2.0),
        rng.random_range(-2.0..2.0),
        9.8 + rng.random_range(-2.0..2.0),
    ];
    let f_b = [0, 1, 2].map(|k| (0..3).map(|r| c_bn[r][k] * f_n[r]).sum::<f64>());
    let w_b = [0, 1, 2].map(|_| rng.random_range(-0.5..0.5));
    let r_e = [0, 1, 2].map(|_| rng.random_range(-3000.0..3000.0));
    let p = |n: &str| m.parameter(n).unwrap();
    let op = InsOperatingPoint {
        lat,
        lon,
        h,
        v_n,
        c_bn,
        f_b,
        w_b,
        a: p("a_wgs84"),
        e2: p("e2_wgs84"),
        omega_ie: p("omega_ie"),
        gyro_bias_tau: p("gyro_bias_tau"),
        accel_bias_tau: p("accel_bias_tau"),
        sf_tau: p("sf_tau"),
    };
    let mut values = std::collections::HashMap::new();
    values.insert("lat".into(), lat);
    values.insert("lon".into(), lon);
    values.insert("h".into(), h);
    for k in 0..3 {
        values.insert(format!("v_n.{k}"), v_n[k]);
        values.insert(format!("f_b.{k}"), f_b[k]);
        values.insert(format!("w_b.{k}"), w_b[k]);
        values.insert(format!("r_e.{k}"), r_e[k]);
        for c in 0..3 {
            values.insert(format!("C_bn.{k}.{c}"), c_bn[k][c]);
        }
    }
    values.insert("clk".into(), rng.random_range(-100.0..100.0));
    values.insert("clkd".into(), rng.random_range(-1.0..1.0));
    Point { op, r_e, values }
}

fn eval(
    d: &Derivation,
    node: nav_synth::graph::NodeId,
    values: &std::collections::HashMap<String, f64>,
) -> f64 {
    let env = FnEnv(|v| values.get(d.graph.var_name(v)).copied());
    d.graph.eval(node, &env).unwrap()
}

fn assert_close(what: &str, derived: f64, oracle: f64, row_scale: f64) {
    let tol = 1e-9 * derived.abs().max(oracle.abs()) + 1e-13 * row_scale;
    assert!(
        (derived - oracle).abs() <= tol,
        "{what}: derived {derived:e}, textbook {oracle:e}"
    );
}

#[test]
fn ins_f_is_the_textbook_phi_angle_model() {
    let m = model();
    let d = derive(&m, &SynthOptions::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..100 {
        let pt = random_point(&mut rng, &m);
        let oracle = oracles::ins_f(&pt.op);
        for i in 0..19 {
            let row: Vec<f64> = (0..19).map(|j| eval(&d, d.f[i][j], &pt.values)).collect();
            let scale = oracle[i].iter().fold(0.0f64, |a, b| a.max(b.abs()));
            for j in 0..19 {
                assert_close(
                    &format!("F[{}][{}]", m.states[i].name, m.states[j].name),
                    row[j],
                    oracle[i][j],
                    scale,
                );
            }
            // The INS rows do not couple to clock or landmark states.
            for j in 19..m.n_states() {
                assert!(
                    d.graph.is_zero(d.f[i][j]),
                    "F[{i}][{j}] should be structurally zero"
                );
            }
        }
    }
}

#[test]
fn optical_h_is_the_sources_error_model() {
    let m = model();
    let d = derive(&m, &SynthOptions::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    // Nadir camera: camera x = body y, camera y = -body x, camera z = body z (M0 = rot_z(pi/2)).
    let m_cb = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
    let slot = 3usize;
    let mi = m
        .measurements
        .iter()
        .position(|x| x.name == format!("landmark_{slot}"))
        .unwrap();
    let first = m.slots[0].first_state + 3 * (slot - 1);
    let mut checked = 0;
    while checked < 100 {
        let pt = random_point(&mut rng, &m);
        // A landmark 50-500 m in front of the camera, expressed in ECEF.
        let q_cam = [
            rng.random_range(-0.4..0.4),
            rng.random_range(-0.4..0.4),
            1.0,
        ];
        let range = rng.random_range(50.0..500.0);
        let c1 = oracles::enu_to_ecef(pt.op.lat, pt.op.lon);
        let a = mm(&c1, &mm(&pt.op.c_bn, &m_cb));
        let dir = mv(&a, &q_cam);
        let p_ref = [0, 1, 2].map(|k| pt.r_e[k] + range * dir[k]);
        let mut values = pt.values.clone();
        for k in 0..3 {
            values.insert(format!("P.{k}"), p_ref[k]);
        }
        let oracle = oracles::landmark_h(&pt.op, &pt.r_e, &p_ref, &m_cb, &[0.0; 3]);
        for (c, orow) in oracle.iter().enumerate() {
            let hrow = &d.measurements[mi].h[c];
            let scale = orow.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            let map = |j: usize| if j < 21 { j } else { first + j - 21 };
            for (j, &o) in orow.iter().enumerate() {
                let dj = eval(&d, hrow[map(j)], &values);
                assert_close(
                    &format!("H[landmark {c}][{}]", m.states[map(j)].name),
                    dj,
                    o,
                    scale,
                );
            }
            // Other landmark slots do not enter.
            for j in 21..m.n_states() {
                if !(first..first + 3).contains(&j) {
                    assert!(d.graph.is_zero(hrow[j]));
                }
            }
        }
        checked += 1;
    }
}

#[test]
fn gnss_rows_are_the_textbook_rows() {
    let m = model();
    let d = derive(&m, &SynthOptions::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let pr = m
        .measurements
        .iter()
        .position(|x| x.name == "pseudorange")
        .unwrap();
    let prr = m
        .measurements
        .iter()
        .position(|x| x.name == "pseudorange_rate")
        .unwrap();
    for _ in 0..100 {
        let pt = random_point(&mut rng, &m);
        let c1 = oracles::enu_to_ecef(pt.op.lat, pt.op.lon);
        let az: f64 = rng.random_range(-PI..PI);
        let el: f64 = rng.random_range(0.2..1.5);
        let up_dir = [el.cos() * az.sin(), el.cos() * az.cos(), el.sin()];
        let dir = mv(&c1, &up_dir);
        let r_sat = [0, 1, 2].map(|k| pt.r_e[k] + 2.2e7 * dir[k]);
        let v_sat = [0, 1, 2].map(|_| rng.random_range(-3000.0..3000.0));
        let mut values = pt.values.clone();
        for k in 0..3 {
            values.insert(format!("r_sat.{k}"), r_sat[k]);
            values.insert(format!("v_sat.{k}"), v_sat[k]);
        }
        let o1 = oracles::pseudorange_h(&pt.op, &pt.r_e, &r_sat);
        let o2 = oracles::pseudorange_rate_h(&pt.op, &pt.r_e, &r_sat, &v_sat);
        for (mi, orow) in [(pr, &o1), (prr, &o2)] {
            let scale = orow.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            for (j, &o) in orow.iter().enumerate() {
                let dj = eval(&d, d.measurements[mi].h[0][j], &values);
                assert_close(
                    &format!("H[{}][{}]", m.measurements[mi].name, m.states[j].name),
                    dj,
                    o,
                    scale,
                );
            }
        }
    }
}

fn mm(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

fn mv(a: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}
