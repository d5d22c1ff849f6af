// The body of the equivalence proof, included by tests/equivalence.rs (unrolled host filter)
// and tests/equivalence_compact.rs (compact host filter); `gen` is the filter under test.

use std::collections::HashMap;

use common::{
    apply_ir, dense_f_qc, dense_predict, dense_slot_reset, dense_update, initial_dense_state,
    measurement_inputs, random_operating_point, run_ir, to_dmatrix, DenseOutcome, DenseState,
    OperatingPoint, VarValues,
};
use nalgebra::{DMatrix, DVector};
use nav_model::expr::Value;
use nav_model::Model;
use nav_runtime::filter::{FilterError, Outcome};
use nav_synth::derive::{derive, Derivation};
use nav_synth::{synthesize, FilterFunction, FunctionKind, SynthOptions, Synthesis};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Relative tolerance of the brief.
const TOLERANCE: f64 = 1e-9;

/// Model, derivation (numeric matrices of the dense side), synthesis (the IR programs).
struct Fixture {
    model: Model,
    d: Derivation,
    syn: Synthesis,
}

fn fixture() -> Fixture {
    let model = common::load("tactical");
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

// ---- the generated filter's side ------------------------------------------------------------

fn scalar(op: &OperatingPoint, name: &str) -> f64 {
    match op.inputs.get(name) {
        Some(Value::Scalar(s)) => *s,
        other => panic!("input {name}: {other:?}"),
    }
}

fn vector(op: &OperatingPoint, name: &str) -> [f64; 3] {
    match op.inputs.get(name) {
        Some(Value::Vector(v)) => *v,
        other => panic!("input {name}: {other:?}"),
    }
}

/// The generated filter's `Inputs` from an operating point's inputs by model name.
fn generated_inputs(op: &OperatingPoint) -> gen::Inputs {
    let Some(Value::Matrix(c_bn)) = op.inputs.get("C_bn") else {
        panic!("C_bn is a matrix input")
    };
    gen::Inputs {
        lat: scalar(op, "lat"),
        lon: scalar(op, "lon"),
        h: scalar(op, "h"),
        v_n: vector(op, "v_n"),
        c_bn: *c_bn,
        f_b: vector(op, "f_b"),
        w_b: vector(op, "w_b"),
        r_e: vector(op, "r_e"),
        clk: scalar(op, "clk"),
        clkd: scalar(op, "clkd"),
    }
}

/// The generated filter's state as a dense state (P unpacked through `cov_index`).
fn unpack(filter: &gen::Filter) -> DenseState {
    let n = gen::N_STATES;
    let packed = filter.packed_covariance();
    DenseState {
        x: DVector::from_column_slice(&filter.error_state()),
        p: DMatrix::from_fn(n, n, |i, j| {
            gen::cov_index(i, j)
                .and_then(|k| packed.get(k).copied())
                .unwrap_or(0.0)
        }),
    }
}

/// Bit patterns of the whole generated filter state, for "unchanged" checks.
fn bits(filter: &gen::Filter) -> Vec<u64> {
    filter
        .error_state()
        .iter()
        .chain(filter.packed_covariance().iter())
        .map(|v| v.to_bits())
        .collect()
}

// ---- the IR side ----------------------------------------------------------------------------

/// The IR's commit rule for an update (docs/filter-ir.md): NIS finite and within the gate and
/// every new value finite.
fn ir_commits(outputs: &HashMap<String, f64>, gate: f64) -> bool {
    let nis = outputs["nis"];
    nis.is_finite()
        && nis <= gate
        && outputs
            .iter()
            .filter(|(k, _)| k.starts_with("new."))
            .all(|(_, v)| v.is_finite())
}

// ---- comparison -----------------------------------------------------------------------------

fn close_with_floor(a: f64, b: f64, scale: f64, floor: f64) -> bool {
    (a - b).abs() <= TOLERANCE * a.abs().max(b.abs()).max(scale) + floor
}

/// Rounding floor of an innovation z - h(nominal) - H x (see the module doc).
fn innovation_floor(z: f64, predicted: f64) -> f64 {
    8.0 * f64::EPSILON * (z.abs() + predicted.abs())
}

/// Compares `a` with `reference` entry by entry (module doc); returns the achieved worst
/// relative difference or the first entry out of tolerance.
fn compare_states(
    label: &str,
    prior: &DenseState,
    a: &DenseState,
    reference: &DenseState,
) -> Result<f64, String> {
    let mut worst = 0.0f64;
    let n = prior.x.len();
    let sd = |s: &DenseState, i: usize| s.p[(i, i)].abs().sqrt();
    let mut check = |what: String, x: f64, y: f64, scale: f64| -> Result<(), String> {
        let bound = x.abs().max(y.abs()).max(scale);
        if bound > 0.0 {
            worst = worst.max((x - y).abs() / bound);
        }
        if close_with_floor(x, y, scale, 0.0) {
            Ok(())
        } else {
            Err(format!(
                "{label}: {what}: {x:e} vs reference {y:e} (scale {scale:e})"
            ))
        }
    };
    for i in 0..n {
        let scale = sd(prior, i).max(sd(reference, i));
        check(format!("x{i}"), a.x[i], reference.x[i], scale)?;
        for j in 0..n {
            let scale = (sd(prior, i) * sd(prior, j)).max(sd(reference, i) * sd(reference, j));
            check(format!("P{i}_{j}"), a.p[(i, j)], reference.p[(i, j)], scale)?;
        }
    }
    Ok(worst)
}

/// Compares an update's outcome from the generated filter and from the IR with the dense one.
fn compare_outcomes<const D: usize>(
    label: &str,
    generated: &Outcome<f64, D>,
    ir: &HashMap<String, f64>,
    dense: &DenseOutcome,
    z: &[f64],
    predicted: &[f64],
) {
    for k in 0..D {
        let floor = innovation_floor(z[k], predicted[k]);
        let sd = dense.variance[k].sqrt();
        for (who, inn, var) in [
            ("generated", generated.innovation[k], generated.variance[k]),
            (
                "IR",
                ir[&format!("innovation.{k}")],
                ir[&format!("variance.{k}")],
            ),
        ] {
            assert!(
                close_with_floor(var, dense.variance[k], 0.0, 0.0),
                "{label}: {who} variance.{k} {var:e} dense {:e}",
                dense.variance[k]
            );
            assert!(
                close_with_floor(inn, dense.innovation[k], sd, floor),
                "{label}: {who} innovation.{k} {inn:e} dense {:e}",
                dense.innovation[k]
            );
        }
    }
    // NIS = sum y^2 / s inherits the innovations' rounding: d(NIS) = sum 2 |y| dy / s.
    let nis_floor: f64 = (0..D)
        .map(|k| {
            2.0 * dense.innovation[k].abs() * innovation_floor(z[k], predicted[k])
                / dense.variance[k]
        })
        .sum();
    for (who, nis) in [("generated", generated.nis), ("IR", ir["nis"])] {
        assert!(
            close_with_floor(nis, dense.nis, 1.0, nis_floor),
            "{label}: {who} nis {nis:e} dense {:e}",
            dense.nis
        );
    }
}

// ---- the random run -------------------------------------------------------------------------

/// What the run did and the worst differences it saw.
#[derive(Default, Debug)]
struct Summary {
    predicts: usize,
    updates: HashMap<String, usize>,
    rejected: usize,
    map_building: usize,
    map_based: usize,
    drops: usize,
    /// Worst relative difference, generated vs dense, per call from the same prior.
    generated_vs_dense: f64,
    /// Worst relative difference, IR vs dense, per call from the same prior.
    ir_vs_dense: f64,
    /// Worst relative difference, generated vs the free-running IR trajectory.
    generated_vs_free_ir: f64,
}

/// One checked call: the generated result, the IR result from the same prior, the dense
/// result from the same prior, and the free IR trajectory; all compared.
struct Check<'a> {
    label: String,
    prior: &'a DenseState,
    summary: &'a mut Summary,
}

impl Check<'_> {
    fn states(
        self,
        generated: &gen::Filter,
        ir: &DenseState,
        dense: &DenseState,
        free_ir: &DenseState,
    ) {
        let g = unpack(generated);
        let s = self.summary;
        let e = compare_states(
            &format!("{} generated vs dense", self.label),
            self.prior,
            &g,
            dense,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        s.generated_vs_dense = s.generated_vs_dense.max(e);
        let e = compare_states(
            &format!("{} IR vs dense", self.label),
            self.prior,
            ir,
            dense,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        s.ir_vs_dense = s.ir_vs_dense.max(e);
        let e = compare_states(
            &format!("{} generated vs free IR", self.label),
            self.prior,
            &g,
            free_ir,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        s.generated_vs_free_ir = s.generated_vs_free_ir.max(e);
    }
}

/// Runs `steps` random steps of tactical.ron through the three implementations.
fn run_random_steps(fx: &Fixture, steps: usize, seed: u64) -> Summary {
    let model = &fx.model;
    let method = model.filter.discretisation;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut filter = gen::Filter::new();
    let mut free_ir = initial_dense_state(model);
    let mut summary = Summary::default();
    assert_eq!(
        unpack(&filter).p,
        free_ir.p,
        "the generated initial P is the model's"
    );
    let slots = model.slots.first().expect("tactical has landmark slots");
    for step in 0..steps {
        let op = random_operating_point(&mut rng, model);
        let vals = VarValues::at_zero_error(model, &op);
        let inputs = generated_inputs(&op);

        // Predict.
        let dt = rng.random_range(0.01..0.2);
        let prior = unpack(&filter);
        filter
            .predict(&inputs, dt)
            .unwrap_or_else(|e| panic!("step {step}: predict: {e}"));
        let (f, qc) = dense_f_qc(&fx.d, &vals);
        let dense = dense_predict(method, &f, &qc, dt, &prior);
        let func = fx.function(&FunctionKind::Predict);
        let mut extra = vals.clone();
        extra.0.insert("dt".into(), dt);
        let ir = apply_ir(func, &prior, &run_ir(func, &fx.syn.structure.p, &prior, &extra));
        free_ir = apply_ir(func, &free_ir, &run_ir(func, &fx.syn.structure.p, &free_ir, &extra));
        Check {
            label: format!("step {step} predict"),
            prior: &prior,
            summary: &mut summary,
        }
        .states(&filter, &ir, &dense, &free_ir);
        summary.predicts += 1;

        // A slot action on a random slot.
        let k = rng.random_range(1..=slots.count);
        let first = slots.first_state + (k as usize - 1) * slots.states_per_slot;
        let slot: Vec<usize> = (first..first + slots.states_per_slot).collect();
        let action: f64 = rng.random();
        let prior = unpack(&filter);
        let slot_call = if action < 0.2 {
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
            let jn = to_dmatrix(
                &ivals.eval_matrix(&fx.d, &init.j_noise),
                init.j_noise[0].len(),
            );
            filter
                .init_landmark_map_building(
                    k as usize - 1,
                    &inputs,
                    &gen::LandmarkInitInputs {
                        u: sight.u,
                        v: sight.v,
                        h_ground: sight.h_ground,
                        slope_e: sight.slope[0],
                        slope_n: sight.slope[1],
                    },
                )
                .unwrap_or_else(|e| panic!("step {step}: map-building init: {e}"));
            summary.map_building += 1;
            Some((
                dense_slot_reset(&slot, &j, &(&jn * jn.transpose()), &prior),
                FunctionKind::InitMapBuilding { block: 0, slot: k },
                ivals,
            ))
        } else if action < 0.27 {
            let sigma_map: f64 = rng.random_range(0.5..20.0);
            let added = DMatrix::<f64>::identity(slot.len(), slot.len()) * (sigma_map * sigma_map);
            let zero_rows = DMatrix::zeros(slot.len(), fx.d.n);
            filter
                .init_landmark_map_based(k as usize - 1, sigma_map)
                .unwrap_or_else(|e| panic!("step {step}: map-based init: {e}"));
            summary.map_based += 1;
            let mut extra = VarValues::default();
            extra.0.insert("sigma_map".into(), sigma_map);
            Some((
                dense_slot_reset(&slot, &zero_rows, &added, &prior),
                FunctionKind::InitMapBased { block: 0, slot: k },
                extra,
            ))
        } else if action < 0.32 {
            let added = DMatrix::from_diagonal(&DVector::from_iterator(
                slot.len(),
                slots.unused_sigma.iter().map(|s| s * s),
            ));
            let zero_rows = DMatrix::zeros(slot.len(), fx.d.n);
            filter
                .drop_landmark(k as usize - 1)
                .unwrap_or_else(|e| panic!("step {step}: drop: {e}"));
            summary.drops += 1;
            Some((
                dense_slot_reset(&slot, &zero_rows, &added, &prior),
                FunctionKind::Drop { block: 0, slot: k },
                VarValues::default(),
            ))
        } else {
            None
        };
        if let Some((dense, kind, extra)) = slot_call {
            let func = fx.function(&kind);
            let ir = apply_ir(func, &prior, &run_ir(func, &fx.syn.structure.p, &prior, &extra));
            free_ir = apply_ir(func, &free_ir, &run_ir(func, &fx.syn.structure.p, &free_ir, &extra));
            Check {
                label: format!("step {step} {}", func.name),
                prior: &prior,
                summary: &mut summary,
            }
            .states(&filter, &ir, &dense, &free_ir);
        }

        // Updates: a random selection of measurements in random order; some with a huge
        // innovation, which the gate must reject.
        let mut chosen: Vec<usize> = (0..model.measurements.len())
            .filter(|_| rng.random_bool(0.4))
            .collect();
        if chosen.is_empty() {
            chosen.push(rng.random_range(0..model.measurements.len()));
        }
        for i in (1..chosen.len()).rev() {
            chosen.swap(i, rng.random_range(0..=i));
        }
        for mi in chosen {
            update_step(
                fx,
                &mut rng,
                step,
                mi,
                &op,
                &vals,
                &inputs,
                &mut filter,
                &mut free_ir,
                &mut summary,
            );
        }

        // Every 10th step: bad calls must leave the filter bit for bit unchanged.
        if step % 10 == 0 {
            bad_calls_change_nothing(&mut filter, &inputs, &op, &mut rng);
        }
    }
    summary
}

/// One update of measurement `mi` through the three implementations, compared.
#[allow(clippy::too_many_arguments)]
fn update_step(
    fx: &Fixture,
    rng: &mut ChaCha8Rng,
    step: usize,
    mi: usize,
    op: &OperatingPoint,
    vals: &VarValues,
    inputs: &gen::Inputs,
    filter: &mut gen::Filter,
    free_ir: &mut DenseState,
    summary: &mut Summary,
) {
    let model = &fx.model;
    let m = &model.measurements[mi];
    let md = &fx.d.measurements[mi];
    let sat = rng.random_range(0..op.satellites.len());
    let mut mvals = vals.clone();
    let minputs = measurement_inputs(model, mi, op, sat);
    for (name, v) in &minputs {
        mvals.insert_value(name, v);
    }
    let prior = unpack(filter);
    let h = to_dmatrix(&mvals.eval_matrix(&fx.d, &md.h), fx.d.n);
    let predicted = mvals.eval(&fx.d, &md.predicted);
    // z = h(nominal) + H x + an innovation of up to 2 sigma (accepted), or 1000 sigma
    // (rejected by any gate).
    let outlier = rng.random_bool(0.05);
    let z: Vec<f64> = (0..m.h.len())
        .map(|k| {
            let hk = h.row(k);
            let spread = ((hk * &prior.p * hk.transpose())[0] + md.r[k]).sqrt();
            let size = if outlier {
                1000.0
            } else {
                rng.random_range(-2.0..2.0)
            };
            predicted[k] + (hk * &prior.x)[0] + spread * size
        })
        .collect();
    let (updated, dense_outcome) = dense_update(&h, &predicted, &md.r, &z, &prior);
    let gate = m.gate.threshold;
    let dense_accepts = dense_outcome.nis <= gate;
    // Outliers are always rejected; an in-range draw usually passes (for a landmark, the
    // sequential NIS uses conditional variances, so correlated components can exceed the gate).
    assert!(
        !(outlier && dense_accepts),
        "step {step} {}: test premise",
        m.name
    );
    let dense = if dense_accepts {
        updated
    } else {
        prior.clone()
    };

    let func = fx.function(&FunctionKind::Update { measurement: mi });
    for (k, &zk) in z.iter().enumerate() {
        mvals.0.insert(format!("z.{k}"), zk);
    }
    let ir_out = run_ir(func, &fx.syn.structure.p, &prior, &mvals);
    let ir = if ir_commits(&ir_out, gate) {
        apply_ir(func, &prior, &ir_out)
    } else {
        prior.clone()
    };
    let free_out = run_ir(func, &fx.syn.structure.p, free_ir, &mvals);
    if ir_commits(&free_out, gate) {
        *free_ir = apply_ir(func, free_ir, &free_out);
    }

    let label = format!("step {step} {}", m.name);
    let before = bits(filter);
    let vec3 = |name: &str| match minputs.iter().find(|(n, _)| n == name) {
        Some((_, Value::Vector(v))) => *v,
        other => panic!("{label}: measurement input {name}: {other:?}"),
    };
    let accepted = match (m.kind.as_str(), m.slot) {
        ("pseudorange", None) => {
            let out = filter
                .update_pseudorange(
                    inputs,
                    &gen::PseudorangeInputs {
                        r_sat: vec3("r_sat"),
                    },
                    [z[0]],
                )
                .unwrap_or_else(|e| panic!("{label}: {e}"));
            compare_outcomes(&label, &out, &ir_out, &dense_outcome, &z, &predicted);
            out.accepted
        }
        ("pseudorange_rate", None) => {
            let out = filter
                .update_pseudorange_rate(
                    inputs,
                    &gen::PseudorangeRateInputs {
                        r_sat: vec3("r_sat"),
                        v_sat: vec3("v_sat"),
                    },
                    [z[0]],
                )
                .unwrap_or_else(|e| panic!("{label}: {e}"));
            compare_outcomes(&label, &out, &ir_out, &dense_outcome, &z, &predicted);
            out.accepted
        }
        ("landmark", Some(k)) => {
            let out = filter
                .update_landmark(
                    k as usize - 1,
                    inputs,
                    &gen::LandmarkInputs { p: vec3("P") },
                    [z[0], z[1]],
                )
                .unwrap_or_else(|e| panic!("{label}: {e}"));
            compare_outcomes(&label, &out, &ir_out, &dense_outcome, &z, &predicted);
            out.accepted
        }
        (kind, slot) => panic!("{label}: unexpected measurement kind {kind} slot {slot:?}"),
    };
    assert_eq!(accepted, dense_accepts, "{label}: accepted");
    if !accepted {
        assert_eq!(
            bits(filter),
            before,
            "{label}: a rejected update changed the filter"
        );
        summary.rejected += 1;
    }
    Check {
        label,
        prior: &prior,
        summary,
    }
    .states(filter, &ir, &dense, free_ir);
    *summary.updates.entry(m.kind.clone()).or_default() += 1;
}

/// Calls every entry point with one NaN input (and predict with bad time steps, slot calls with
/// a bad slot): each must return the documented error and leave the filter bit for bit as it
/// was.
fn bad_calls_change_nothing(
    filter: &mut gen::Filter,
    inputs: &gen::Inputs,
    op: &OperatingPoint,
    rng: &mut ChaCha8Rng,
) {
    let before = bits(filter);
    let mut nan_inputs = *inputs;
    // A NaN in an input every function reads (latitude, or the attitude for predict).
    nan_inputs.lat = f64::NAN;
    let mut nan_attitude = *inputs;
    nan_attitude.c_bn[rng.random_range(0..3)][rng.random_range(0..3)] = f64::NAN;
    let sat = op.satellites[0];
    let pr = gen::PseudorangeInputs { r_sat: sat.r_sat };
    let prr = gen::PseudorangeRateInputs {
        r_sat: sat.r_sat,
        v_sat: sat.v_sat,
    };
    let lm = gen::LandmarkInputs { p: op.landmarks[0] };
    let sight = op.first_sights[0];
    let init = gen::LandmarkInitInputs {
        u: sight.u,
        v: sight.v,
        h_ground: sight.h_ground,
        slope_e: sight.slope[0],
        slope_n: sight.slope[1],
    };
    let nan_z = [f64::NAN];
    let results: Vec<(&str, Result<(), FilterError>, FilterError)> = vec![
        (
            "predict NaN lat",
            filter.predict(&nan_inputs, 0.1),
            FilterError::NonFinite,
        ),
        (
            "predict NaN C_bn",
            filter.predict(&nan_attitude, 0.1),
            FilterError::NonFinite,
        ),
        (
            "predict NaN dt",
            filter.predict(inputs, f64::NAN),
            FilterError::NonFinite,
        ),
        (
            "predict dt 0",
            filter.predict(inputs, 0.0),
            FilterError::BadTimeStep,
        ),
        (
            "predict dt < 0",
            filter.predict(inputs, -0.1),
            FilterError::BadTimeStep,
        ),
        (
            "predict dt > MAX_DT",
            filter.predict(inputs, gen::MAX_DT * 1.5),
            FilterError::BadTimeStep,
        ),
        (
            "pseudorange NaN lat",
            filter
                .update_pseudorange(&nan_inputs, &pr, [2.0e7])
                .map(|_| ()),
            FilterError::NonFinite,
        ),
        (
            "pseudorange NaN z",
            filter.update_pseudorange(inputs, &pr, nan_z).map(|_| ()),
            FilterError::NonFinite,
        ),
        (
            "pseudorange NaN r_sat",
            filter
                .update_pseudorange(
                    inputs,
                    &gen::PseudorangeInputs {
                        r_sat: [f64::NAN, 0.0, 0.0],
                    },
                    [2.0e7],
                )
                .map(|_| ()),
            FilterError::NonFinite,
        ),
        (
            "pseudorange innovation NaN",
            filter
                .update_pseudorange_innovation(inputs, &pr, nan_z)
                .map(|_| ()),
            FilterError::NonFinite,
        ),
        (
            "pseudorange rate NaN lat",
            filter
                .update_pseudorange_rate(&nan_inputs, &prr, [0.0])
                .map(|_| ()),
            FilterError::NonFinite,
        ),
        (
            "pseudorange rate NaN z",
            filter
                .update_pseudorange_rate(inputs, &prr, nan_z)
                .map(|_| ()),
            FilterError::NonFinite,
        ),
        (
            "landmark NaN C_bn",
            filter
                .update_landmark(0, &nan_attitude, &lm, [0.0, 0.0])
                .map(|_| ()),
            FilterError::NonFinite,
        ),
        (
            "landmark NaN z",
            filter
                .update_landmark(0, inputs, &lm, [0.0, f64::NAN])
                .map(|_| ()),
            FilterError::NonFinite,
        ),
        (
            "landmark bad slot",
            filter
                .update_landmark(8, inputs, &lm, [0.0, 0.0])
                .map(|_| ()),
            FilterError::BadSlot,
        ),
        (
            "map-building NaN lat",
            filter.init_landmark_map_building(0, &nan_inputs, &init),
            FilterError::NonFinite,
        ),
        (
            "map-building NaN u",
            filter.init_landmark_map_building(
                0,
                inputs,
                &gen::LandmarkInitInputs {
                    u: f64::NAN,
                    ..init
                },
            ),
            FilterError::NonFinite,
        ),
        (
            "map-building bad slot",
            filter.init_landmark_map_building(8, inputs, &init),
            FilterError::BadSlot,
        ),
        (
            "map-based NaN sigma",
            filter.init_landmark_map_based(0, f64::NAN),
            FilterError::NonFinite,
        ),
        (
            "map-based bad slot",
            filter.init_landmark_map_based(8, 1.0),
            FilterError::BadSlot,
        ),
        (
            "drop bad slot",
            filter.drop_landmark(8),
            FilterError::BadSlot,
        ),
    ];
    for (what, result, expected) in results {
        assert_eq!(result, Err(expected), "{what}");
    }
    assert_eq!(bits(filter), before, "a failed call changed the filter");
}

/// The brief's proof: >= 1000 random steps, every call compared, at 1e-9 relative.
#[test]
fn generated_f64_filter_equals_ir_and_dense_ekf() {
    let fx = fixture();
    let summary = run_random_steps(&fx, 1000, 0x9e4e_2a7e);
    println!("{summary:#?}");
    assert!(summary.generated_vs_dense <= TOLERANCE, "{summary:?}");
    assert!(summary.ir_vs_dense <= TOLERANCE, "{summary:?}");
    assert!(summary.generated_vs_free_ir <= TOLERANCE, "{summary:?}");
    // The run exercised every kind of call.
    assert_eq!(summary.predicts, 1000);
    assert!(
        summary.map_building > 100 && summary.map_based > 30 && summary.drops > 20,
        "{summary:?}"
    );
    assert!(summary.rejected > 50, "{summary:?}");
    for kind in ["pseudorange", "pseudorange_rate", "landmark"] {
        assert!(
            summary.updates.get(kind).copied().unwrap_or(0) > 200,
            "{kind}: {summary:?}"
        );
    }
}

/// Negative control: the comparison rejects an entry off by 2e-9 of its scale and accepts one
/// off by 0.5e-9, so the proof above cannot pass vacuously.
#[test]
fn comparison_rejects_small_differences() {
    let n = 4;
    let s = DenseState {
        x: DVector::from_element(n, 0.5),
        p: DMatrix::from_fn(n, n, |i, j| if i == j { 4.0 + i as f64 } else { 0.3 }),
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
    off.x[3] += 2e-9 * s.p[(3, 3)].sqrt();
    assert!(compare_states("x", &s, &off, &s).is_err());
}

/// Negative control of the unpacking: a filter built from parts reads back entry by entry,
/// symmetric, through `cov_index` (so `unpack` is not the identity on anything).
#[test]
fn unpack_reads_every_packed_entry() {
    let n = gen::N_STATES;
    let mut p = [0.0; gen::N_COV];
    for (k, v) in p.iter_mut().enumerate() {
        *v = k as f64 + 1.0;
    }
    let mut x = [0.0; gen::N_STATES];
    x[3] = 7.0;
    let s = unpack(&gen::Filter::from_parts(x, p));
    assert_eq!(s.x[3], 7.0);
    let mut seen = vec![false; gen::N_COV];
    for i in 0..n {
        for j in 0..n {
            assert_eq!(s.p[(i, j)], s.p[(j, i)]);
            let k = gen::cov_index(i, j).expect("tactical's pattern is full");
            assert_eq!(s.p[(i, j)], k as f64 + 1.0);
            seen[k] = true;
        }
    }
    assert!(seen.iter().all(|&b| b), "every packed entry is some (i, j)");
    assert_eq!(gen::cov_index(n, 0), None);
}
