//! Proves that every Jacobian nav-synth derives for every shipped model (F, G, each
//! measurement's H and predicted value, each landmark slot's initialisation Jacobian J and
//! noise Jacobian) equals central finite differences of the model's OWN expressions, evaluated
//! with nav-model's AST evaluator `Expr::eval` (which shares no code with nav-synth's lowering,
//! differentiation or simplification), at 100 random realistic operating points per model.
//!
//! Metric (the brief's): for every entry, |derived - fd| <= 1e-6 * max(1, row max-abs), the
//! row max-abs taken over both sides of that matrix row. A structural zero of the derivation is
//! exactly 0.0 there, so the same bound proves the finite difference is (numerically) zero too.
//! A second, entrywise check is also asserted: |derived - fd| <= 1e-6 |derived| + floor, where
//! floor = 2^10 eps max|f| / h is the rounding floor of the difference quotient (the margin
//! covers cancellation inside an expression, e.g. `dot(v_sat - v_e_t, u)` sums 4 km/s terms
//! to tens of m/s); it proves the tiny entries (Earth rate, transport rate, scale-factor
//! couplings) that the row metric cannot see.
//!
//! Finite differences: central, with one Richardson step ((4 D(h/2) - D(h)) / 3, O(h^4)); the
//! step is chosen per variable by its unit (0.1 m, 0.01 m/s, 1e-4 rad, 1e-6 rad/s, ...) so that
//! truncation (landmarks 50 m away) and rounding (pseudoranges of 2e7 m) both stay far below
//! the tolerance.

mod common;

use common::{
    dynamics_values, init_position, load, measurement_inputs, measurement_values, model_values,
    noise_names, random_operating_point, richardson, OperatingPoint, VarValues, SHIPPED_MODELS,
};
use nav_model::Model;
use nav_synth::derive::{derive, Derivation};
use nav_synth::SynthOptions;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Random operating points per model (the brief asks for at least 100).
const POINTS: usize = 100;
/// Relative tolerance of the brief.
const TOLERANCE: f64 = 1e-6;
/// Rounding floor of a difference quotient, in units of eps max|f| / h.
const ROUNDING_MARGIN: f64 = 1024.0;

/// Finite-difference step of an error state, from its unit: big enough that rounding of the
/// largest function value (a 2e7 m pseudorange) stays below 1e-7, small enough that the
/// truncation error of the nearest landmark (50 m) does too.
fn state_step(unit: &str) -> f64 {
    match unit {
        "m" => 0.1,
        "m/s" => 0.01,
        "rad" => 1e-4,
        "rad/s" => 1e-6,
        "m/s^2" => 1e-4,
        _ => 1e-4,
    }
}

/// Finite-difference step of a first-sight input (normalised image coordinates, metres).
fn init_input_step(name: &str) -> f64 {
    if name == "h_ground" {
        0.1
    } else {
        1e-4
    }
}

/// Running figures of one comparison (for the failure message and the printed summary).
#[derive(Default)]
struct Tally {
    entries: usize,
    structural_zeros: usize,
    worst_row_metric: f64,
    worst_entrywise: f64,
    failures: Vec<String>,
}

impl Tally {
    /// Compares one matrix (rows of derived values vs finite differences).
    fn compare(
        &mut self,
        label: &str,
        derived: &[Vec<f64>],
        zero: &[Vec<bool>],
        fd: &[Vec<f64>],
        floor: &[Vec<f64>],
    ) {
        for (i, row) in derived.iter().enumerate() {
            let row_max = row.iter().chain(&fd[i]).fold(0.0f64, |m, v| m.max(v.abs()));
            let scale = row_max.max(1.0);
            for (j, &d) in row.iter().enumerate() {
                let f = fd[i][j];
                let err = (d - f).abs();
                self.entries += 1;
                if zero[i][j] {
                    self.structural_zeros += 1;
                    if d != 0.0 {
                        self.failures.push(format!(
                            "{label}[{i}][{j}] is a structural zero but evaluates to {d:e}"
                        ));
                    }
                }
                let row_metric = err / scale;
                self.worst_row_metric = self.worst_row_metric.max(row_metric);
                if row_metric.is_nan() || row_metric > TOLERANCE {
                    self.failures.push(format!(
                        "{label}[{i}][{j}]: derived {d:e}, finite difference {f:e}, error {err:e} > {TOLERANCE:e} * {scale:e}"
                    ));
                }
                let bound = TOLERANCE * d.abs() + floor[i][j];
                if bound > 0.0 {
                    self.worst_entrywise = self.worst_entrywise.max(err / bound);
                }
                if err.is_nan() || err > bound {
                    self.failures.push(format!(
                        "{label}[{i}][{j}] entrywise: derived {d:e}, finite difference {f:e}, error {err:e} > {bound:e}"
                    ));
                }
            }
        }
    }
}

/// The model's own outputs at error state `x` (dynamics, then every measurement's components,
/// then every slot's referenced position), all by the AST evaluator.
fn all_outputs(model: &Model, op: &OperatingPoint, sat: usize, x: &[f64], w: &[f64]) -> Vec<f64> {
    let env = model_values(model, &op.inputs, x, w).unwrap_or_else(|e| panic!("{e}"));
    let mut out = dynamics_values(model, &env).unwrap_or_else(|e| panic!("{e}"));
    for (mi, m) in model.measurements.iter().enumerate() {
        let inputs = measurement_inputs(model, mi, op, sat);
        out.extend(measurement_values(m, &env, &inputs).unwrap_or_else(|e| panic!("{e}")));
    }
    for (bi, b) in model.slots.iter().enumerate() {
        if b.init.is_some() {
            for k in 1..=b.count {
                let p = init_position(model, bi, k, &env, op.first_sights[k as usize - 1])
                    .unwrap_or_else(|e| panic!("{e}"));
                out.extend(p);
            }
        }
    }
    out
}

fn is_zero_matrix(d: &Derivation, m: &[Vec<nav_synth::graph::NodeId>]) -> Vec<Vec<bool>> {
    m.iter()
        .map(|r| r.iter().map(|&e| d.graph.is_zero(e)).collect())
        .collect()
}

/// Checks every Jacobian of one model at `POINTS` random operating points.
fn check_model(name: &str, seed: u64) {
    let model = load(name);
    let d = derive(&model, &SynthOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
    let n = model.n_states();
    let noises = noise_names(&model);
    assert_eq!(d.noise.len(), noises.len(), "{name}: noise components");
    for (c, (var, _, _)) in d.noise.iter().zip(&noises) {
        assert_eq!(&c.var, var, "{name}: G's columns follow the model's noises");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut tally = Tally::default();
    let zero_x = vec![0.0; n];
    let zero_w = vec![0.0; noises.len()];
    let (f_zero, g_zero) = (is_zero_matrix(&d, &d.f), is_zero_matrix(&d, &d.g));
    for point in 0..POINTS {
        let op = random_operating_point(&mut rng, &model);
        let sat = point % op.satellites.len();
        let base = VarValues::at_zero_error(&model, &op);

        // Finite differences of every output over every error state: one column each.
        let outputs0 = all_outputs(&model, &op, sat, &zero_x, &zero_w);
        let rows = outputs0.len();
        let mut fd = vec![vec![0.0; n]; rows];
        let mut floor = vec![vec![0.0; n]; rows];
        for j in 0..n {
            let h = state_step(&model.states[j].unit);
            let mut f = |t: f64| {
                let mut x = zero_x.clone();
                x[j] = t;
                all_outputs(&model, &op, sat, &x, &zero_w)
            };
            let (col, mag) = richardson(&mut f, h);
            for r in 0..rows {
                fd[r][j] = col[r];
                floor[r][j] = ROUNDING_MARGIN * f64::EPSILON * mag[r] / h;
            }
        }
        // The dynamics of an error model vanish at zero error.
        for (i, v) in outputs0[..n].iter().enumerate() {
            assert!(
                v.abs() <= 1e-300,
                "{name}: dynamics of state {i} at zero error = {v:e}"
            );
        }

        // F against the dynamics rows.
        let f_derived = base.eval_matrix(&d, &d.f);
        tally.compare(
            &format!("{name} F"),
            &f_derived,
            &f_zero,
            &fd[..n],
            &floor[..n],
        );

        // G against differences over each noise component.
        let mut g_fd = vec![vec![0.0; noises.len()]; n];
        let mut g_floor = vec![vec![0.0; noises.len()]; n];
        for k in 0..noises.len() {
            let h = 1e-3;
            let mut f = |t: f64| {
                let mut w = zero_w.clone();
                w[k] = t;
                let env =
                    model_values(&model, &op.inputs, &zero_x, &w).unwrap_or_else(|e| panic!("{e}"));
                dynamics_values(&model, &env).unwrap_or_else(|e| panic!("{e}"))
            };
            let (col, mag) = richardson(&mut f, h);
            for i in 0..n {
                g_fd[i][k] = col[i];
                g_floor[i][k] = ROUNDING_MARGIN * f64::EPSILON * mag[i] / h;
            }
        }
        tally.compare(
            &format!("{name} G"),
            &base.eval_matrix(&d, &d.g),
            &g_zero,
            &g_fd,
            &g_floor,
        );

        // H and the predicted value of every measurement (its own inputs bound).
        let mut row = n;
        for (mi, m) in model.measurements.iter().enumerate() {
            let md = &d.measurements[mi];
            let mut vals = base.clone();
            for (iname, v) in measurement_inputs(&model, mi, &op, sat) {
                vals.insert_value(&iname, &v);
            }
            let dim = m.h.len();
            let label = format!("{name} H[{}]", m.name);
            tally.compare(
                &label,
                &vals.eval_matrix(&d, &md.h),
                &is_zero_matrix(&d, &md.h),
                &fd[row..row + dim],
                &floor[row..row + dim],
            );
            let predicted = vals.eval(&d, &md.predicted);
            for k in 0..dim {
                let expected = outputs0[row + k];
                let err = (predicted[k] - expected).abs();
                assert!(
                    err <= 1e-9 * expected.abs().max(1.0),
                    "{label}: predicted[{k}] {:e} vs h(nominal) {expected:e}",
                    predicted[k]
                );
            }
            row += dim;
        }

        // Slot initialisation: J = -d position / dx and the noise Jacobian d position / d input
        // times the input's sigma.
        for init in &d.inits {
            let b = &model.slots[init.block];
            let Some(info) = &b.init else {
                panic!("{name}: an init derivation without an init")
            };
            let label = format!("{name} J[{}_{}]", b.slot, init.slot);
            let neg: Vec<Vec<f64>> = fd[row..row + 3]
                .iter()
                .map(|r| r.iter().map(|v| -v).collect())
                .collect();
            let mut vals = base.clone();
            let sight = op.first_sights[init.slot as usize - 1];
            for (iname, v) in sight.inputs() {
                vals.0.insert(iname.to_string(), v);
            }
            tally.compare(
                &label,
                &vals.eval_matrix(&d, &init.j),
                &is_zero_matrix(&d, &init.j),
                &neg,
                &floor[row..row + 3],
            );

            // Noise Jacobian, one column per noisy first-sight input.
            let env = model_values(&model, &op.inputs, &zero_x, &zero_w)
                .unwrap_or_else(|e| panic!("{e}"));
            let mut jn_fd = vec![vec![0.0; info.noise.len()]; 3];
            let mut jn_floor = vec![vec![0.0; info.noise.len()]; 3];
            for (c, (input, sigma)) in info.noise.iter().enumerate() {
                let h = init_input_step(input);
                let mut f = |t: f64| {
                    let mut s = sight;
                    match input.as_str() {
                        "u" => s.u += t,
                        "v" => s.v += t,
                        "h_ground" => s.h_ground += t,
                        other => panic!("unknown noisy init input {other}"),
                    }
                    init_position(&model, init.block, init.slot, &env, s)
                        .unwrap_or_else(|e| panic!("{e}"))
                        .to_vec()
                };
                let (col, mag) = richardson(&mut f, h);
                for r in 0..3 {
                    jn_fd[r][c] = col[r] * sigma;
                    jn_floor[r][c] = ROUNDING_MARGIN * f64::EPSILON * mag[r] / h * sigma;
                }
            }
            tally.compare(
                &format!("{name} Jn[{}_{}]", b.slot, init.slot),
                &vals.eval_matrix(&d, &init.j_noise),
                &is_zero_matrix(&d, &init.j_noise),
                &jn_fd,
                &jn_floor,
            );
            row += 3;
        }
        assert_eq!(row, rows, "{name}: every output was compared");
        if tally.failures.len() > 20 {
            break;
        }
    }
    println!(
        "{name}: {} entries at {POINTS} points ({} structural zeros); worst |d - fd| / max(1, row max) = {:.2e}, worst entrywise error / bound = {:.2e}",
        tally.entries, tally.structural_zeros, tally.worst_row_metric, tally.worst_entrywise
    );
    assert!(
        tally.failures.is_empty(),
        "{name}: {} failures, first ones:\n{}",
        tally.failures.len(),
        tally.failures[..tally.failures.len().min(20)].join("\n")
    );
}

#[test]
fn tactical_jacobians_equal_finite_differences() {
    check_model(SHIPPED_MODELS[0], 0x7ac7_1ca1);
}

#[test]
fn navigation_jacobians_equal_finite_differences() {
    check_model(SHIPPED_MODELS[1], 0x0a71_9a7e);
}

#[test]
fn mems_jacobians_equal_finite_differences() {
    check_model(SHIPPED_MODELS[2], 0x3e35_0001);
}

/// The EuRoC MAV's model adds the vertical channel (its dynamics and the altimeter), the
/// zero-velocity update and the landmarks seen with a 3-D position error.
#[test]
fn euroc_mav_jacobians_equal_finite_differences() {
    check_model("euroc-mav", 0x00e0_c0a1);
}

/// Negative controls: the comparison rejects an entry off by 1e-5 relative, a structural zero
/// where the finite difference is clearly nonzero, and accepts an exact match.
#[test]
fn comparison_rejects_wrong_jacobians() {
    let fd = vec![vec![2.0, 0.0, -3.0e-5], vec![1.0e-7, 5.0, 0.0]];
    let floor = vec![vec![1e-12; 3]; 2];
    let zero = vec![vec![false, true, false], vec![false, false, true]];
    let mut exact = Tally::default();
    exact.compare("exact", &fd, &zero, &fd, &floor);
    assert!(exact.failures.is_empty(), "{:?}", exact.failures);
    assert_eq!(exact.structural_zeros, 2);

    let mut off = fd.clone();
    off[0][0] *= 1.0 + 1e-5;
    let mut t = Tally::default();
    t.compare("off", &off, &zero, &fd, &floor);
    assert!(
        !t.failures.is_empty(),
        "a 1e-5 relative error must fail the row metric"
    );

    // A small entry wrong by 1 % passes the row metric but not the entrywise one.
    let mut small = fd.clone();
    small[0][2] *= 1.01;
    let mut t = Tally::default();
    t.compare("small", &small, &zero, &fd, &floor);
    assert!(
        t.failures.iter().all(|f| f.contains("entrywise")) && t.failures.len() == 1,
        "{:?}",
        t.failures
    );

    // Derived claims a zero where the finite difference is 1e-3.
    let mut fd_nonzero = fd.clone();
    fd_nonzero[0][1] = 1e-3;
    let mut derived = fd_nonzero.clone();
    derived[0][1] = 0.0;
    let mut t = Tally::default();
    t.compare("zero", &derived, &zero, &fd_nonzero, &floor);
    assert!(!t.failures.is_empty(), "a missed nonzero must fail");
}
