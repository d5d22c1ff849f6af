//! Proves that the synthesised filter programs (predict, every sequential scalar update, the
//! landmark initialisations and drop), run by the IR interpreter, equal a dense reference EKF
//! written here with nalgebra on the same model and inputs, to 1e-9 relative, over random steps
//! of tactical.ron.
//!
//! The dense side takes numeric F, G, H and h(nominal) from graph-evaluating the `Derivation`
//! (proven against the model's own expressions by `jacobians_fd.rs`) and computes everything
//! else itself: Phi and Qd by the model's discretisation method, P' = Phi P Phi^T + Qd, the
//! textbook sequential scalar update over full dense matrices, and the slot augmentation as a
//! dense T P T^T + E Jn Jn^T E^T. So it checks the IR's structure exploitation, its program
//! generation and naming, and its algebra.
//!
//! Comparison: |ir - dense| <= 1e-9 max(|ir|, |dense|, scale); for a covariance entry (i, j)
//! scale = sqrt(P_ii P_jj) of the prior or of the result, whichever is larger (an update that
//! shrinks a 1e10 m^2 clock variance to 9 m^2 loses the digits of the prior in ANY
//! implementation, so the prior's size is the rounding scale); for a state, sqrt(P_ii); for an
//! innovation, the square root of its variance, plus a rounding floor of 8 eps (|z| + |h|)
//! (an innovation is a difference of two 2e7 m numbers for a pseudorange; the NIS gets the
//! propagated floor 2 |y| floor / s). Each function is compared from the same prior:
//! after every comparison the IR side continues from the dense result, so each check is of one
//! step and differences cannot accumulate.

mod common;

use std::collections::HashMap;

use common::dense::{
    dense_discretise, dense_f_qc, dense_predict, dense_slot_reset, dense_update,
    initial_dense_state, to_dmatrix, DenseState,
};
use common::ir::{apply_ir, run_ir};
use common::{load, measurement_inputs, random_operating_point, OperatingPoint, VarValues};
use nalgebra::{DMatrix, DVector};
use nav_model::schema::Discretisation;
use nav_model::Model;
use nav_synth::derive::{derive, Derivation};
use nav_synth::{synthesize, FilterFunction, FunctionKind, SynthOptions, Synthesis};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Relative tolerance of the brief.
const TOLERANCE: f64 = 1e-9;

/// Everything one test needs: model, derivation (for numeric matrices), synthesis (programs).
struct Fixture {
    model: Model,
    d: Derivation,
    syn: Synthesis,
}

fn fixture(discretisation: Option<Discretisation>) -> Fixture {
    let mut model = load("tactical");
    if let Some(m) = discretisation {
        model.filter.discretisation = m;
    }
    let d = derive(&model, &SynthOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let syn = synthesize(&model, &SynthOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    Fixture { model, d, syn }
}

impl Fixture {
    fn function(&self, kind: &FunctionKind) -> &FilterFunction {
        self.syn
            .functions
            .iter()
            .find(|f| &f.kind == kind)
            .unwrap_or_else(|| panic!("no function {kind:?}"))
    }
}

// ---- the IR side ----------------------------------------------------------------------------

// ---- comparison -----------------------------------------------------------------------------

fn close(a: f64, b: f64, scale: f64) -> bool {
    close_with_floor(a, b, scale, 0.0)
}

/// Like [`close`], plus an absolute rounding floor.
fn close_with_floor(a: f64, b: f64, scale: f64, floor: f64) -> bool {
    (a - b).abs() <= TOLERANCE * a.abs().max(b.abs()).max(scale) + floor
}

/// Rounding floor of an innovation z - h(nominal) - H x: a difference of numbers of size |z|
/// (2e7 m for a pseudorange), so any two correct implementations differ by a few eps |z|.
fn innovation_floor(z: f64, predicted: f64) -> f64 {
    8.0 * f64::EPSILON * (z.abs() + predicted.abs())
}

/// Compares the IR result with the dense one; `prior` gives the rounding scale. Returns the
/// worst |ir - dense| / (tolerance bound / TOLERANCE), i.e. the achieved relative error.
fn compare_states(
    label: &str,
    prior: &DenseState,
    ir: &DenseState,
    dense: &DenseState,
) -> Result<f64, String> {
    let mut worst = 0.0f64;
    let mut track = |a: f64, b: f64, scale: f64| {
        let bound = a.abs().max(b.abs()).max(scale);
        if bound > 0.0 {
            worst = worst.max((a - b).abs() / bound);
        }
    };
    let n = prior.x.len();
    let sd = |s: &DenseState, i: usize| s.p[(i, i)].abs().sqrt();
    for i in 0..n {
        let scale = sd(prior, i).max(sd(dense, i));
        track(ir.x[i], dense.x[i], scale);
        if !close(ir.x[i], dense.x[i], scale) {
            return Err(format!(
                "{label}: x{i} ir {:e} dense {:e}",
                ir.x[i], dense.x[i]
            ));
        }
        for j in 0..n {
            let scale = (sd(prior, i) * sd(prior, j)).max(sd(dense, i) * sd(dense, j));
            track(ir.p[(i, j)], dense.p[(i, j)], scale);
            if !close(ir.p[(i, j)], dense.p[(i, j)], scale) {
                return Err(format!(
                    "{label}: P{i}_{j} ir {:e} dense {:e} (scale {scale:e})",
                    ir.p[(i, j)],
                    dense.p[(i, j)]
                ));
            }
        }
    }
    Ok(worst)
}

/// Per-step inputs by name: the model inputs of the operating point.
fn step_values(fx: &Fixture, op: &OperatingPoint) -> VarValues {
    VarValues::at_zero_error(&fx.model, op)
}

/// What one random step did, for the summary.
#[derive(Default, Debug)]
struct Counts {
    predicts: usize,
    updates: HashMap<String, usize>,
    map_building: usize,
    map_based: usize,
    drops: usize,
    /// Worst achieved relative error of x and P over all compared functions.
    worst_relative: f64,
}

/// Runs `steps` random steps (predict, random slot actions, random updates), comparing every
/// function's IR result with the dense reference from the same prior.
fn run_random_steps(fx: &Fixture, steps: usize, seed: u64) -> Counts {
    let model = &fx.model;
    let method = model.filter.discretisation;
    let pattern = &fx.syn.structure.p;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut state = initial_dense_state(model);
    let mut counts = Counts::default();
    let slot_block = model.slots.first().expect("tactical has landmark slots");
    for step in 0..steps {
        let op = random_operating_point(&mut rng, model);
        let vals = step_values(fx, &op);

        // Predict.
        let dt = rng.random_range(0.01..0.2);
        let (f, qc) = dense_f_qc(&fx.d, &vals);
        let dense = dense_predict(method, &f, &qc, dt, &state);
        let func = fx.function(&FunctionKind::Predict);
        let mut extra = vals.clone();
        extra.0.insert("dt".into(), dt);
        let ir = apply_ir(func, &state, &run_ir(func, pattern, &state, &extra));
        let e = compare_states(&format!("step {step} predict"), &state, &ir, &dense)
            .unwrap_or_else(|e| panic!("{e}"));
        counts.worst_relative = counts.worst_relative.max(e);
        // Entries predict cannot change are copied bit for bit by the dense product too.
        let unchanged = &fx.syn.structure.p_predict_changes;
        for i in 0..fx.d.n {
            for j in 0..fx.d.n {
                if !unchanged.get(i, j) {
                    assert_eq!(
                        dense.p[(i, j)],
                        state.p[(i, j)],
                        "step {step}: predict changed P{i}_{j}, outside p_predict_changes"
                    );
                }
            }
        }
        state = dense;
        counts.predicts += 1;

        // Slot actions.
        let k = rng.random_range(1..=slot_block.count);
        let first = slot_block.first_state + (k as usize - 1) * slot_block.states_per_slot;
        let slot: Vec<usize> = (first..first + slot_block.states_per_slot).collect();
        let action: f64 = rng.random();
        if action < 0.2 {
            // Map-building: J and Jn from the derivation at the operating point.
            let init =
                fx.d.inits
                    .iter()
                    .find(|i| i.block == 0 && i.slot == k)
                    .expect("init derivation");
            let sight = op.first_sights[k as usize - 1];
            let mut ivals = vals.clone();
            for (name, v) in sight.inputs() {
                ivals.0.insert(name.into(), v);
            }
            let j = to_dmatrix(&ivals.eval_matrix(&fx.d, &init.j), fx.d.n);
            for a in 0..slot.len() {
                for &c in &slot {
                    assert_eq!(
                        j[(a, c)],
                        0.0,
                        "the referenced position does not depend on the slot's own error"
                    );
                }
            }
            let jn = to_dmatrix(
                &ivals.eval_matrix(&fx.d, &init.j_noise),
                init.j_noise[0].len(),
            );
            let dense = dense_slot_reset(&slot, &j, &(&jn * jn.transpose()), &state);
            let func = fx.function(&FunctionKind::InitMapBuilding { block: 0, slot: k });
            let ir = apply_ir(func, &state, &run_ir(func, pattern, &state, &ivals));
            let e = compare_states(&format!("step {step} {}", func.name), &state, &ir, &dense)
                .unwrap_or_else(|e| panic!("{e}"));
            counts.worst_relative = counts.worst_relative.max(e);
            state = dense;
            counts.map_building += 1;
        } else if action < 0.27 {
            let sigma_map: f64 = rng.random_range(0.5..20.0);
            let zero_rows = DMatrix::zeros(slot.len(), fx.d.n);
            let added = DMatrix::<f64>::identity(slot.len(), slot.len()) * (sigma_map * sigma_map);
            let dense = dense_slot_reset(&slot, &zero_rows, &added, &state);
            let func = fx.function(&FunctionKind::InitMapBased { block: 0, slot: k });
            let mut extra = VarValues::default();
            extra.0.insert("sigma_map".into(), sigma_map);
            let ir = apply_ir(func, &state, &run_ir(func, pattern, &state, &extra));
            let e = compare_states(&format!("step {step} {}", func.name), &state, &ir, &dense)
                .unwrap_or_else(|e| panic!("{e}"));
            counts.worst_relative = counts.worst_relative.max(e);
            state = dense;
            counts.map_based += 1;
        } else if action < 0.32 {
            let zero_rows = DMatrix::zeros(slot.len(), fx.d.n);
            let added = DMatrix::from_diagonal(&DVector::from_iterator(
                slot.len(),
                slot_block.unused_sigma.iter().map(|s| s * s),
            ));
            let dense = dense_slot_reset(&slot, &zero_rows, &added, &state);
            let func = fx.function(&FunctionKind::Drop { block: 0, slot: k });
            let ir = apply_ir(
                func,
                &state,
                &run_ir(func, pattern, &state, &VarValues::default()),
            );
            let e = compare_states(&format!("step {step} {}", func.name), &state, &ir, &dense)
                .unwrap_or_else(|e| panic!("{e}"));
            counts.worst_relative = counts.worst_relative.max(e);
            state = dense;
            counts.drops += 1;
        }

        // Updates: a random selection of measurements, in random order.
        let mut chosen: Vec<usize> = (0..model.measurements.len())
            .filter(|_| rng.random_bool(0.4))
            .collect();
        if chosen.is_empty() {
            chosen.push(rng.random_range(0..model.measurements.len()));
        }
        for mi in chosen {
            let m = &model.measurements[mi];
            let md = &fx.d.measurements[mi];
            let sat = rng.random_range(0..op.satellites.len());
            let mut mvals = vals.clone();
            for (name, v) in measurement_inputs(model, mi, &op, sat) {
                mvals.insert_value(&name, &v);
            }
            let h = to_dmatrix(&mvals.eval_matrix(&fx.d, &md.h), fx.d.n);
            let predicted = mvals.eval(&fx.d, &md.predicted);
            // A measurement near the prediction: z = h(nominal) + H x + noise of about the
            // innovation's size.
            let z: Vec<f64> = (0..m.h.len())
                .map(|k| {
                    let hk = h.row(k);
                    let spread = ((hk * &state.p * hk.transpose())[0] + md.r[k]).sqrt();
                    predicted[k] + (hk * &state.x)[0] + spread * rng.random_range(-2.0..2.0)
                })
                .collect();
            let (dense, outcome) = dense_update(&h, &predicted, &md.r, &z, &state);
            let func = fx.function(&FunctionKind::Update { measurement: mi });
            for (k, &zk) in z.iter().enumerate() {
                mvals.0.insert(format!("z.{k}"), zk);
            }
            let outs = run_ir(func, pattern, &state, &mvals);
            let ir = apply_ir(func, &state, &outs);
            let label = format!("step {step} {}", func.name);
            let e = compare_states(&label, &state, &ir, &dense).unwrap_or_else(|e| panic!("{e}"));
            counts.worst_relative = counts.worst_relative.max(e);
            for k in 0..m.h.len() {
                let (inn, var) = (
                    outs[&format!("innovation.{k}")],
                    outs[&format!("variance.{k}")],
                );
                assert!(
                    close(var, outcome.variance[k], 0.0),
                    "{label}: variance.{k} ir {var:e} dense {:e}",
                    outcome.variance[k]
                );
                assert!(
                    close_with_floor(
                        inn,
                        outcome.innovation[k],
                        outcome.variance[k].sqrt(),
                        innovation_floor(z[k], predicted[k])
                    ),
                    "{label}: innovation.{k} ir {inn:e} dense {:e}",
                    outcome.innovation[k]
                );
            }
            // NIS = sum y^2 / s inherits the innovations' rounding: d(NIS) = sum 2 |y| dy / s.
            let nis_floor: f64 = (0..m.h.len())
                .map(|k| {
                    2.0 * outcome.innovation[k].abs() * innovation_floor(z[k], predicted[k])
                        / outcome.variance[k]
                })
                .sum();
            assert!(
                close_with_floor(outs["nis"], outcome.nis, 1.0, nis_floor),
                "{label}: nis ir {:e} dense {:e}",
                outs["nis"],
                outcome.nis
            );
            state = dense;
            *counts.updates.entry(m.kind.clone()).or_default() += 1;
        }
    }
    counts
}

#[test]
fn ir_steps_equal_dense_ekf_tactical_second_order() {
    let fx = fixture(None);
    assert_eq!(
        fx.model.filter.discretisation,
        Discretisation::SecondOrder,
        "tactical.ron ships second order"
    );
    let counts = run_random_steps(&fx, 200, 0x1e57_0200);
    println!("second order: {counts:?}");
    assert!(counts.worst_relative <= TOLERANCE, "{counts:?}");
    assert!(
        counts.map_building > 10 && counts.map_based > 3 && counts.drops > 3,
        "{counts:?}"
    );
    for kind in ["pseudorange", "pseudorange_rate", "landmark"] {
        assert!(
            counts.updates.get(kind).copied().unwrap_or(0) > 20,
            "{kind}: {counts:?}"
        );
    }
}

#[test]
fn ir_steps_equal_dense_ekf_first_order_and_van_loan() {
    for (method, seed) in [
        (Discretisation::FirstOrder, 0x1e57_0001),
        (Discretisation::VanLoan, 0x1e57_0005),
    ] {
        let fx = fixture(Some(method));
        let counts = run_random_steps(&fx, 40, seed);
        println!("{method:?}: {counts:?}");
    }
}

/// Gauss-Legendre nodes and weights on [-1, 1] (Newton on the Legendre recurrence).
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                // P_n(x) and P_n'(x) by the three-term recurrence.
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let step = p1 / dp;
                x -= step;
                if step.abs() < 1e-16 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// The seven-term series of the Van Loan discretisation equals the exact discretisation at
/// 10 Hz-class steps: Phi = exp(F dt) by nalgebra's Pade-based `exp`, and
/// Qd = integral_0^dt exp(F s) Q~ exp(F s)^T ds by 12-point Gauss-Legendre quadrature (the
/// integrand is entire and the quadrature exact to degree 23, so its error is far below the
/// series'). Reported per entry relative to sqrt(Qd_ii Qd_jj).
///
/// Measured with the earlier five-term series: Qd's truncation error reached 1.5e-8 of
/// sqrt(Qd_ii Qd_jj) (horizontal position variances at dt = 0.17 s); six terms gave 5e-10 and
/// seven 2e-15, so nav-synth uses seven. The bound asserted is 1e-12 at dt < 0.2 s.
#[test]
fn van_loan_series_matches_exact_discretisation() {
    let fx = fixture(Some(Discretisation::VanLoan));
    let n = fx.d.n;
    let nodes = gauss_legendre(12);
    let weight_sum: f64 = nodes.iter().map(|w| w.1).sum();
    assert!(
        (weight_sum - 2.0).abs() < 1e-14,
        "Gauss-Legendre weights sum to 2"
    );
    let mut rng = ChaCha8Rng::seed_from_u64(0x7a11_0a11);
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..20 {
        let op = random_operating_point(&mut rng, &fx.model);
        let (f, qc) = dense_f_qc(&fx.d, &step_values(&fx, &op));
        let dt = rng.random_range(0.01..0.2);
        let (phi, qd) = dense_discretise(Discretisation::VanLoan, &f, &qc, dt);
        let phi_exact = (&f * dt).exp();
        let mut qd_exact = DMatrix::<f64>::zeros(n, n);
        for &(x, w) in &nodes {
            let s = 0.5 * dt * (x + 1.0);
            let e = (&f * s).exp();
            qd_exact += &e * &qc * e.transpose() * (0.5 * dt * w);
        }
        for i in 0..n {
            for j in 0..n {
                let phi_err =
                    (phi[(i, j)] - phi_exact[(i, j)]).abs() / phi_exact[(i, j)].abs().max(1.0);
                let q_scale = (qd_exact[(i, i)].abs() * qd_exact[(j, j)].abs())
                    .sqrt()
                    .max(1e-300);
                let qd_err = (qd[(i, j)] - qd_exact[(i, j)]).abs() / q_scale;
                worst = (worst.0.max(phi_err), worst.1.max(qd_err));
            }
        }
    }
    println!(
        "Van Loan series vs exact: worst Phi error {:.2e}, worst Qd error {:.2e}",
        worst.0, worst.1
    );
    assert!(worst.0 <= 1e-12 && worst.1 <= 1e-12, "{worst:?}");
}

/// The structural pattern of P is closed: over a long dense run (predict, updates, slot
/// actions) every entry outside `structure.p` stays exactly zero, and the pattern contains the
/// diagonal. (For tactical.ron the measurements couple every state, so the pattern is full and
/// this is checked on the dense run as a sanity bound; the count of excluded entries is
/// printed.)
#[test]
fn entries_outside_the_pattern_of_p_stay_zero() {
    let fx = fixture(None);
    let model = &fx.model;
    let pattern = &fx.syn.structure.p;
    let n = fx.d.n;
    for i in 0..n {
        assert!(pattern.get(i, i), "the diagonal is in the pattern");
        for j in 0..n {
            assert_eq!(
                pattern.get(i, j),
                pattern.get(j, i),
                "the pattern is symmetric"
            );
        }
    }
    let outside: Vec<(usize, usize)> = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .filter(|&(i, j)| !pattern.get(i, j))
        .collect();
    println!(
        "tactical: pattern of P has {} of {} entries; {} outside",
        pattern.nnz(),
        n * n,
        outside.len()
    );
    let mut rng = ChaCha8Rng::seed_from_u64(0xc105_ed00);
    let mut state = initial_dense_state(model);
    let slot_block = &model.slots[0];
    for step in 0..300 {
        let op = random_operating_point(&mut rng, model);
        let vals = step_values(&fx, &op);
        let (f, qc) = dense_f_qc(&fx.d, &vals);
        state = dense_predict(
            model.filter.discretisation,
            &f,
            &qc,
            rng.random_range(0.01..0.2),
            &state,
        );
        if rng.random_bool(0.2) {
            let k = rng.random_range(1..=slot_block.count);
            let init = fx.d.inits.iter().find(|i| i.slot == k).expect("init");
            let sight = op.first_sights[k as usize - 1];
            let mut ivals = vals.clone();
            for (name, v) in sight.inputs() {
                ivals.0.insert(name.into(), v);
            }
            let j = to_dmatrix(&ivals.eval_matrix(&fx.d, &init.j), n);
            let jn = to_dmatrix(
                &ivals.eval_matrix(&fx.d, &init.j_noise),
                init.j_noise[0].len(),
            );
            state = dense_slot_reset(&init.states, &j, &(&jn * jn.transpose()), &state);
        }
        let mi = rng.random_range(0..model.measurements.len());
        let md = &fx.d.measurements[mi];
        let mut mvals = vals.clone();
        for (name, v) in measurement_inputs(model, mi, &op, step) {
            mvals.insert_value(&name, &v);
        }
        let h = to_dmatrix(&mvals.eval_matrix(&fx.d, &md.h), n);
        let predicted = mvals.eval(&fx.d, &md.predicted);
        let z: Vec<f64> = predicted
            .iter()
            .map(|p| p + rng.random_range(-1e-3..1e-3))
            .collect();
        state = dense_update(&h, &predicted, &md.r, &z, &state).0;
        for &(i, j) in &outside {
            assert_eq!(
                state.p[(i, j)],
                0.0,
                "step {step}: P{i}_{j} outside the pattern became nonzero"
            );
        }
    }
    // The run really filled the pattern: every in-pattern off-diagonal block was touched.
    let filled = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .filter(|&(i, j)| pattern.get(i, j) && state.p[(i, j)] != 0.0)
        .count();
    println!(
        "tactical: {filled} of {} in-pattern entries nonzero after the run",
        pattern.nnz()
    );
    assert!(filled * 2 > pattern.nnz(), "the run exercised the pattern");
}

/// Negative control: the state comparison rejects a covariance entry or a state off by 2e-9
/// of its scale, accepts one off by 0.5e-9, and accepts an identical state.
#[test]
fn state_comparison_rejects_small_differences() {
    let n = 4;
    let p = DMatrix::from_fn(n, n, |i, j| if i == j { 4.0 + i as f64 } else { 0.3 });
    let s = DenseState {
        x: DVector::from_element(n, 0.5),
        p,
    };
    assert_eq!(compare_states("same", &s, &s, &s), Ok(0.0));
    let scale = (s.p[(1, 1)] * s.p[(2, 2)]).sqrt();
    let shifted = |delta: f64| {
        let mut off = s.clone();
        off.p[(1, 2)] += delta * scale;
        off.p[(2, 1)] = off.p[(1, 2)];
        off
    };
    assert!(compare_states("P", &s, &shifted(2e-9), &s).is_err());
    assert!(compare_states("P", &s, &shifted(0.5e-9), &s).is_ok());
    let mut off = s.clone();
    off.p[(0, 0)] *= 1.0 + 2e-9;
    assert!(compare_states("P diagonal", &s, &off, &s).is_err());
    let mut off = s.clone();
    off.x[3] += 2e-9 * s.p[(3, 3)].sqrt();
    assert!(compare_states("x", &s, &off, &s).is_err());
}
