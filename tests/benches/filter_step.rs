//! Benchmarks the generated tactical filter (host, f64; 8 landmark slots, 45 states) against
//! two dense EKFs on the same model: nalgebra and faer, per predict, per update (pseudorange,
//! landmark) and per 10 Hz cycle (predict + 8 pseudorange + 8 pseudorange-rate + 8 landmark
//! updates); prints the speed-up ratios and the RAM of the generated filter's state.
//!
//! Run: `CARGO_TARGET_DIR=... cargo bench -p navsynth-tests --bench filter_step`. With
//! `FILTER_STEP_LOOP=compact|nalgebra|faer` (and `FILTER_STEP_CYCLES=N`) the binary runs a
//! plain loop of one filter's cycles for a profiler instead (`scripts/count-flops.sh` counts
//! their flops under callgrind).
//!
//! The dense filters are given their numeric F, Q~ = G q G^T, H rows and predicted values for
//! free (evaluated once, outside the timing, from `nav_synth::derive` at one operating point),
//! while the generated filter evaluates its Jacobians and predictions from the INS inputs on
//! every call; so the ratios are lower bounds of the real advantage. Dense predict: Phi and Qd
//! by the model's second-order discretisation and P' = Phi P Phi^T + Qd with preallocated
//! buffers (four n x n x n products); dense update: textbook scalar update P h, s, K, x, rank-1
//! downdate, per component. Each timed call starts from a copy of the same state (copies are
//! made outside the timing by criterion's `iter_batched_ref`). The compact filter's state is
//! its steady state at 10 Hz, holding the previous cycle's covariance downdates, so that a
//! timed cycle applies as many of them as it holds back (`compact_filter`). The generated
//! filters' covariance kernels run compiled with AVX2 where the CPU has it (detected at run
//! time, as nalgebra's and faer's products do; the summary says which).

#[path = "../common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BatchSize, Criterion};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use nalgebra::{DMatrix, DVector};
use nav_model::expr::Value;
use nav_synth::derive::derive;
use nav_synth::SynthOptions;
use navsynth_tests::generated::tactical_host as gen;
use navsynth_tests::generated::tactical_host_compact as compact;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Filter period, s.
const DT: f64 = 0.1;

/// Updates per cycle: 8 pseudoranges, 8 rates, 8 landmarks.
const UPDATES: usize = 24;

/// One scalar measurement row for the dense filters.
#[derive(Clone)]
struct Row {
    h: Vec<f64>,
    predicted: f64,
    r: f64,
    z: f64,
}

/// Everything the three filters need for one 10 Hz cycle.
struct Scenario {
    inputs: gen::Inputs,
    satellites: Vec<common::Satellite>,
    landmarks: Vec<[f64; 3]>,
    /// z of the 8 pseudoranges, 8 rates, 8 landmarks (2 components each).
    z_pr: Vec<f64>,
    z_prr: Vec<f64>,
    z_lm: Vec<[f64; 2]>,
    /// The dense filters' numbers: F, Q~, and the scalar rows of one cycle's updates in order
    /// (pseudoranges, rates, landmark components).
    f: DMatrix<f64>,
    qc: DMatrix<f64>,
    rows_pr: Vec<Row>,
    rows_prr: Vec<Row>,
    rows_lm: Vec<[Row; 2]>,
    /// A generated filter after a few cycles (slots referenced, P realistic).
    filter: gen::Filter,
}

fn vector(v: &Value) -> [f64; 3] {
    match v {
        Value::Vector(a) => *a,
        other => panic!("not a vector: {other:?}"),
    }
}

fn scalar(v: &Value) -> f64 {
    match v {
        Value::Scalar(s) => *s,
        other => panic!("not a scalar: {other:?}"),
    }
}

fn scenario() -> Scenario {
    let model = common::load("tactical");
    let d = derive(&model, &SynthOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut rng = ChaCha8Rng::seed_from_u64(0xbe7c_0001);
    let op = common::random_operating_point(&mut rng, &model);
    let i = &op.inputs;
    let Some(Value::Matrix(c_bn)) = i.get("C_bn") else {
        panic!("C_bn")
    };
    let inputs = gen::Inputs {
        lat: scalar(&i["lat"]),
        lon: scalar(&i["lon"]),
        h: scalar(&i["h"]),
        v_n: vector(&i["v_n"]),
        c_bn: *c_bn,
        f_b: vector(&i["f_b"]),
        w_b: vector(&i["w_b"]),
        r_e: vector(&i["r_e"]),
        clk: scalar(&i["clk"]),
        clkd: scalar(&i["clkd"]),
    };
    let vals = common::VarValues::at_zero_error(&model, &op);
    let (f, qc) = common::dense_f_qc(&d, &vals);
    let n = d.n;
    // Scalar rows of measurement `mi` (satellite `sat`), measured = predicted + `offset`.
    let rows = |mi: usize, sat: usize, offset: f64| -> Vec<Row> {
        let md = &d.measurements[mi];
        let mut mvals = vals.clone();
        for (name, v) in common::measurement_inputs(&model, mi, &op, sat) {
            mvals.insert_value(&name, &v);
        }
        let h = mvals.eval_matrix(&d, &md.h);
        let predicted = mvals.eval(&d, &md.predicted);
        (0..h.len())
            .map(|k| Row {
                h: h[k].clone(),
                predicted: predicted[k],
                r: md.r[k],
                z: predicted[k] + offset,
            })
            .collect()
    };
    let index = |name: &str| {
        model
            .measurements
            .iter()
            .position(|m| m.name == name)
            .unwrap_or_else(|| panic!("no measurement {name}"))
    };
    assert_eq!(n, gen::N_STATES);
    let rows_pr: Vec<Row> = (0..8)
        .map(|s| rows(index("pseudorange"), s, 1.0)[0].clone())
        .collect();
    let rows_prr: Vec<Row> = (0..8)
        .map(|s| rows(index("pseudorange_rate"), s, 0.05)[0].clone())
        .collect();
    let rows_lm: Vec<[Row; 2]> = (1..=8)
        .map(|k| {
            let r = rows(index(&format!("landmark_{k}")), 0, 1e-4);
            [r[0].clone(), r[1].clone()]
        })
        .collect();
    let mut filter = gen::Filter::new();
    for (k, sight) in op.first_sights.iter().enumerate() {
        filter
            .init_landmark_map_building(
                k,
                &inputs,
                &gen::LandmarkInitInputs {
                    u: sight.u,
                    v: sight.v,
                    h_ground: sight.h_ground,
                    slope_e: sight.slope[0],
                    slope_n: sight.slope[1],
                },
            )
            .expect("init");
    }
    let mut s = Scenario {
        inputs,
        satellites: op.satellites.clone(),
        landmarks: op.landmarks.clone(),
        z_pr: rows_pr.iter().map(|r| r.z).collect(),
        z_prr: rows_prr.iter().map(|r| r.z).collect(),
        z_lm: rows_lm.iter().map(|r| [r[0].z, r[1].z]).collect(),
        f,
        qc,
        rows_pr,
        rows_prr,
        rows_lm,
        filter,
    };
    let mut warm = s.filter.clone();
    for _ in 0..20 {
        assert_eq!(generated_cycle(&s, &mut warm), UPDATES, "warm-up");
    }
    s.filter = warm;
    s
}

// ---- the generated filter -------------------------------------------------------------------

/// One 10 Hz cycle; returns how many of its 24 updates were accepted.
fn generated_cycle(s: &Scenario, f: &mut gen::Filter) -> usize {
    let _ = f.predict(&s.inputs, DT);
    let mut accepted = 0;
    for (k, sat) in s.satellites.iter().enumerate() {
        let out = f.update_pseudorange(
            &s.inputs,
            &gen::PseudorangeInputs { r_sat: sat.r_sat },
            [s.z_pr[k]],
        );
        accepted += usize::from(out.is_ok_and(|o| o.accepted));
    }
    for (k, sat) in s.satellites.iter().enumerate() {
        let out = f.update_pseudorange_rate(
            &s.inputs,
            &gen::PseudorangeRateInputs {
                r_sat: sat.r_sat,
                v_sat: sat.v_sat,
            },
            [s.z_prr[k]],
        );
        accepted += usize::from(out.is_ok_and(|o| o.accepted));
    }
    for (k, p) in s.landmarks.iter().enumerate() {
        let out = f.update_landmark(k, &s.inputs, &gen::LandmarkInputs { p: *p }, s.z_lm[k]);
        accepted += usize::from(out.is_ok_and(|o| o.accepted));
    }
    accepted
}

// ---- the generated filter, compact form (host-compact) ------------------------------------

fn compact_inputs(i: &gen::Inputs) -> compact::Inputs {
    compact::Inputs {
        lat: i.lat,
        lon: i.lon,
        h: i.h,
        v_n: i.v_n,
        c_bn: i.c_bn,
        f_b: i.f_b,
        w_b: i.w_b,
        r_e: i.r_e,
        clk: i.clk,
        clkd: i.clkd,
    }
}

/// The compact filter in the state of the scenario's unrolled one (tactical's P pattern is
/// full, so both store the same packed triangle in the same order), then run for two cycles
/// so that it is in its steady state: holding the covariance downdates of the last cycle's
/// landmark updates, which the next predict applies. (Timed from `from_parts` alone, a cycle
/// would leave those for an untimed call: a lower figure that no filter running at 10 Hz
/// sees.)
fn compact_filter(s: &Scenario, inputs: &compact::Inputs) -> compact::Filter {
    assert_eq!(gen::N_COV, compact::N_COV);
    let mut f = compact::Filter::from_parts(s.filter.error_state(), s.filter.packed_covariance());
    for _ in 0..2 {
        // Every update accepted, as in the unrolled filter's cycles: both do the same work.
        assert_eq!(compact_cycle(s, inputs, &mut f), UPDATES, "compact warm-up");
    }
    f
}

/// One 10 Hz cycle; returns how many of its 24 updates were accepted.
fn compact_cycle(s: &Scenario, inputs: &compact::Inputs, f: &mut compact::Filter) -> usize {
    let _ = f.predict(inputs, DT);
    let mut accepted = 0;
    for (k, sat) in s.satellites.iter().enumerate() {
        let out = f.update_pseudorange(
            inputs,
            &compact::PseudorangeInputs { r_sat: sat.r_sat },
            [s.z_pr[k]],
        );
        accepted += usize::from(out.is_ok_and(|o| o.accepted));
    }
    for (k, sat) in s.satellites.iter().enumerate() {
        let out = f.update_pseudorange_rate(
            inputs,
            &compact::PseudorangeRateInputs {
                r_sat: sat.r_sat,
                v_sat: sat.v_sat,
            },
            [s.z_prr[k]],
        );
        accepted += usize::from(out.is_ok_and(|o| o.accepted));
    }
    for (k, p) in s.landmarks.iter().enumerate() {
        let out = f.update_landmark(k, inputs, &compact::LandmarkInputs { p: *p }, s.z_lm[k]);
        accepted += usize::from(out.is_ok_and(|o| o.accepted));
    }
    accepted
}

// ---- dense nalgebra EKF ---------------------------------------------------------------------

/// A dense EKF over nalgebra with preallocated work matrices.
#[derive(Clone)]
struct NalgebraEkf {
    x: DVector<f64>,
    p: DMatrix<f64>,
    fdt: DMatrix<f64>,
    phi: DMatrix<f64>,
    phi_t: DMatrix<f64>,
    qd: DMatrix<f64>,
    a: DMatrix<f64>,
    tmp: DMatrix<f64>,
    ph: DVector<f64>,
    xt: DVector<f64>,
}

impl NalgebraEkf {
    fn new(filter: &gen::Filter) -> Self {
        let n = gen::N_STATES;
        let packed = filter.packed_covariance();
        let p = DMatrix::from_fn(n, n, |i, j| gen::cov_index(i, j).map_or(0.0, |k| packed[k]));
        let z = DMatrix::zeros(n, n);
        Self {
            x: DVector::from_column_slice(&filter.error_state()),
            p,
            fdt: z.clone(),
            phi: z.clone(),
            phi_t: z.clone(),
            qd: z.clone(),
            a: z.clone(),
            tmp: z,
            ph: DVector::zeros(n),
            xt: DVector::zeros(n),
        }
    }

    /// Second-order discretisation, then P' = Phi P Phi^T + Qd.
    fn predict(&mut self, f: &DMatrix<f64>, qc: &DMatrix<f64>, dt: f64) {
        let n = self.x.len();
        self.fdt.copy_from(f);
        self.fdt *= dt;
        self.phi.gemm(0.5, &self.fdt, &self.fdt, 0.0);
        self.phi += &self.fdt;
        for i in 0..n {
            self.phi[(i, i)] += 1.0;
        }
        // Qd = Q~ dt + (F Q~ + Q~ F^T) dt^2 / 2, and F Q~ = (Q~ F^T)^T as Q~ is symmetric.
        self.a.gemm(1.0, f, qc, 0.0);
        self.qd.copy_from(qc);
        self.qd *= dt;
        let half = dt * dt / 2.0;
        for i in 0..n {
            for j in 0..n {
                self.qd[(i, j)] += half * (self.a[(i, j)] + self.a[(j, i)]);
            }
        }
        self.tmp.gemm(1.0, &self.phi, &self.p, 0.0);
        self.phi.transpose_to(&mut self.phi_t);
        self.p.gemm(1.0, &self.tmp, &self.phi_t, 0.0);
        self.p += &self.qd;
        self.xt.gemv(1.0, &self.phi, &self.x, 0.0);
        std::mem::swap(&mut self.x, &mut self.xt);
    }

    /// Scalar update with row `row`.
    fn update(&mut self, row: &Row, h: &DVector<f64>) {
        self.ph.gemv(1.0, &self.p, h, 0.0);
        let s = h.dot(&self.ph) + row.r;
        let y = row.z - row.predicted - h.dot(&self.x);
        self.x.axpy(y / s, &self.ph, 1.0);
        self.p.ger(-1.0 / s, &self.ph, &self.ph, 1.0);
    }
}

/// The nalgebra H rows of the scenario, in cycle order.
struct NalgebraRows {
    pr: Vec<DVector<f64>>,
    prr: Vec<DVector<f64>>,
    lm: Vec<[DVector<f64>; 2]>,
}

fn nalgebra_rows(s: &Scenario) -> NalgebraRows {
    let v = |r: &Row| DVector::from_column_slice(&r.h);
    NalgebraRows {
        pr: s.rows_pr.iter().map(v).collect(),
        prr: s.rows_prr.iter().map(v).collect(),
        lm: s.rows_lm.iter().map(|r| [v(&r[0]), v(&r[1])]).collect(),
    }
}

fn nalgebra_cycle(s: &Scenario, rows: &NalgebraRows, ekf: &mut NalgebraEkf) {
    ekf.predict(&s.f, &s.qc, DT);
    for (r, h) in s.rows_pr.iter().zip(&rows.pr) {
        ekf.update(r, h);
    }
    for (r, h) in s.rows_prr.iter().zip(&rows.prr) {
        ekf.update(r, h);
    }
    for (r, h) in s.rows_lm.iter().zip(&rows.lm) {
        ekf.update(&r[0], &h[0]);
        ekf.update(&r[1], &h[1]);
    }
}

// ---- dense faer EKF -------------------------------------------------------------------------

/// A dense EKF over faer with preallocated work matrices (vectors are n x 1 matrices).
#[derive(Clone)]
struct FaerEkf {
    x: Mat<f64>,
    p: Mat<f64>,
    fdt: Mat<f64>,
    phi: Mat<f64>,
    qd: Mat<f64>,
    a: Mat<f64>,
    tmp: Mat<f64>,
    ph: Mat<f64>,
    xt: Mat<f64>,
}

impl FaerEkf {
    fn new(nalgebra: &NalgebraEkf) -> Self {
        let n = nalgebra.x.len();
        Self {
            x: Mat::from_fn(n, 1, |i, _| nalgebra.x[i]),
            p: Mat::from_fn(n, n, |i, j| nalgebra.p[(i, j)]),
            fdt: Mat::zeros(n, n),
            phi: Mat::zeros(n, n),
            qd: Mat::zeros(n, n),
            a: Mat::zeros(n, n),
            tmp: Mat::zeros(n, n),
            ph: Mat::zeros(n, 1),
            xt: Mat::zeros(n, 1),
        }
    }

    fn predict(&mut self, f: &Mat<f64>, qc: &Mat<f64>, dt: f64) {
        let n = self.x.nrows();
        for j in 0..n {
            for i in 0..n {
                self.fdt[(i, j)] = f[(i, j)] * dt;
            }
        }
        matmul(
            self.phi.as_mut(),
            Accum::Replace,
            self.fdt.as_ref(),
            self.fdt.as_ref(),
            0.5,
            Par::Seq,
        );
        for j in 0..n {
            for i in 0..n {
                self.phi[(i, j)] += self.fdt[(i, j)] + if i == j { 1.0 } else { 0.0 };
            }
        }
        matmul(
            self.a.as_mut(),
            Accum::Replace,
            f.as_ref(),
            qc.as_ref(),
            1.0,
            Par::Seq,
        );
        let half = dt * dt / 2.0;
        for j in 0..n {
            for i in 0..n {
                self.qd[(i, j)] = qc[(i, j)] * dt + half * (self.a[(i, j)] + self.a[(j, i)]);
            }
        }
        matmul(
            self.tmp.as_mut(),
            Accum::Replace,
            self.phi.as_ref(),
            self.p.as_ref(),
            1.0,
            Par::Seq,
        );
        matmul(
            self.p.as_mut(),
            Accum::Replace,
            self.tmp.as_ref(),
            self.phi.as_ref().transpose(),
            1.0,
            Par::Seq,
        );
        for j in 0..n {
            for i in 0..n {
                self.p[(i, j)] += self.qd[(i, j)];
            }
        }
        matmul(
            self.xt.as_mut(),
            Accum::Replace,
            self.phi.as_ref(),
            self.x.as_ref(),
            1.0,
            Par::Seq,
        );
        std::mem::swap(&mut self.x, &mut self.xt);
    }

    fn update(&mut self, row: &Row, h: &Mat<f64>) {
        let n = self.x.nrows();
        matmul(
            self.ph.as_mut(),
            Accum::Replace,
            self.p.as_ref(),
            h.as_ref(),
            1.0,
            Par::Seq,
        );
        let (mut hph, mut hx) = (0.0, 0.0);
        for i in 0..n {
            hph += h[(i, 0)] * self.ph[(i, 0)];
            hx += h[(i, 0)] * self.x[(i, 0)];
        }
        let s = hph + row.r;
        let y = row.z - row.predicted - hx;
        for i in 0..n {
            self.x[(i, 0)] += y / s * self.ph[(i, 0)];
        }
        matmul(
            self.p.as_mut(),
            Accum::Add,
            self.ph.as_ref(),
            self.ph.as_ref().transpose(),
            -1.0 / s,
            Par::Seq,
        );
    }
}

/// The faer H rows and matrices of the scenario.
struct FaerRows {
    f: Mat<f64>,
    qc: Mat<f64>,
    pr: Vec<Mat<f64>>,
    prr: Vec<Mat<f64>>,
    lm: Vec<[Mat<f64>; 2]>,
}

fn faer_rows(s: &Scenario) -> FaerRows {
    let v = |r: &Row| Mat::from_fn(r.h.len(), 1, |i, _| r.h[i]);
    let m = |a: &DMatrix<f64>| Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)]);
    FaerRows {
        f: m(&s.f),
        qc: m(&s.qc),
        pr: s.rows_pr.iter().map(v).collect(),
        prr: s.rows_prr.iter().map(v).collect(),
        lm: s.rows_lm.iter().map(|r| [v(&r[0]), v(&r[1])]).collect(),
    }
}

fn faer_cycle(s: &Scenario, rows: &FaerRows, ekf: &mut FaerEkf) {
    ekf.predict(&rows.f, &rows.qc, DT);
    for (r, h) in s.rows_pr.iter().zip(&rows.pr) {
        ekf.update(r, h);
    }
    for (r, h) in s.rows_prr.iter().zip(&rows.prr) {
        ekf.update(r, h);
    }
    for (r, h) in s.rows_lm.iter().zip(&rows.lm) {
        ekf.update(&r[0], &h[0]);
        ekf.update(&r[1], &h[1]);
    }
}

// ---- benchmarks -----------------------------------------------------------------------------

fn benches(c: &mut Criterion, s: &Scenario) {
    let nrows = nalgebra_rows(s);
    let frows = faer_rows(s);
    let na = NalgebraEkf::new(&s.filter);
    let fa = FaerEkf::new(&na);
    let batch = BatchSize::SmallInput;

    let mut g = c.benchmark_group("predict");
    g.bench_function("generated", |b| {
        b.iter_batched_ref(
            || s.filter.clone(),
            |f| f.predict(black_box(&s.inputs), DT),
            batch,
        )
    });
    g.bench_function("nalgebra", |b| {
        b.iter_batched_ref(|| na.clone(), |e| e.predict(&s.f, &s.qc, DT), batch)
    });
    g.bench_function("faer", |b| {
        b.iter_batched_ref(|| fa.clone(), |e| e.predict(&frows.f, &frows.qc, DT), batch)
    });
    g.finish();

    let mut g = c.benchmark_group("update_pseudorange");
    let sat = s.satellites[0];
    g.bench_function("generated", |b| {
        b.iter_batched_ref(
            || s.filter.clone(),
            |f| {
                f.update_pseudorange(
                    black_box(&s.inputs),
                    &gen::PseudorangeInputs { r_sat: sat.r_sat },
                    [s.z_pr[0]],
                )
            },
            batch,
        )
    });
    g.bench_function("nalgebra", |b| {
        b.iter_batched_ref(
            || na.clone(),
            |e| e.update(&s.rows_pr[0], &nrows.pr[0]),
            batch,
        )
    });
    g.bench_function("faer", |b| {
        b.iter_batched_ref(
            || fa.clone(),
            |e| e.update(&s.rows_pr[0], &frows.pr[0]),
            batch,
        )
    });
    g.finish();

    let mut g = c.benchmark_group("update_landmark");
    g.bench_function("generated", |b| {
        b.iter_batched_ref(
            || s.filter.clone(),
            |f| {
                f.update_landmark(
                    0,
                    black_box(&s.inputs),
                    &gen::LandmarkInputs { p: s.landmarks[0] },
                    s.z_lm[0],
                )
            },
            batch,
        )
    });
    g.bench_function("nalgebra", |b| {
        b.iter_batched_ref(
            || na.clone(),
            |e| {
                e.update(&s.rows_lm[0][0], &nrows.lm[0][0]);
                e.update(&s.rows_lm[0][1], &nrows.lm[0][1]);
            },
            batch,
        )
    });
    g.bench_function("faer", |b| {
        b.iter_batched_ref(
            || fa.clone(),
            |e| {
                e.update(&s.rows_lm[0][0], &frows.lm[0][0]);
                e.update(&s.rows_lm[0][1], &frows.lm[0][1]);
            },
            batch,
        )
    });
    g.finish();

    let mut g = c.benchmark_group("cycle_10hz");
    g.bench_function("generated", |b| {
        b.iter_batched_ref(
            || s.filter.clone(),
            |f| generated_cycle(black_box(s), f),
            batch,
        )
    });
    let ci = compact_inputs(&s.inputs);
    let cf = compact_filter(s, &ci);
    g.bench_function("compact", |b| {
        b.iter_batched_ref(
            || cf.clone(),
            |f| compact_cycle(black_box(s), &ci, f),
            batch,
        )
    });
    g.bench_function("nalgebra", |b| {
        b.iter_batched_ref(|| na.clone(), |e| nalgebra_cycle(s, &nrows, e), batch)
    });
    g.bench_function("faer", |b| {
        b.iter_batched_ref(|| fa.clone(), |e| faer_cycle(s, &frows, e), batch)
    });
    g.finish();
}

/// Mean time of `run` on a fresh copy of `state`: the best of 7 rounds of `reps` calls
/// (copies made outside the timed region).
fn time_per_call<S: Clone>(state: &S, reps: usize, mut run: impl FnMut(&mut S)) -> Duration {
    let mut best = Duration::MAX;
    for _ in 0..7 {
        let mut copies: Vec<S> = (0..reps).map(|_| state.clone()).collect();
        let start = Instant::now();
        for c in &mut copies {
            run(black_box(c));
        }
        best = best.min(start.elapsed() / reps as u32);
    }
    best
}

/// Prints the per-cycle ratios and the RAM of the generated filter.
fn print_summary(s: &Scenario) {
    let nrows = nalgebra_rows(s);
    let frows = faer_rows(s);
    let na = NalgebraEkf::new(&s.filter);
    let fa = FaerEkf::new(&na);
    let reps = 200;
    let rows: [(&str, Duration, Duration, Duration); 4] = [
        (
            "predict",
            time_per_call(&s.filter, reps, |f| {
                let _ = f.predict(&s.inputs, DT);
            }),
            time_per_call(&na, reps, |e| e.predict(&s.f, &s.qc, DT)),
            time_per_call(&fa, reps, |e| e.predict(&frows.f, &frows.qc, DT)),
        ),
        (
            "update_pseudorange",
            time_per_call(&s.filter, reps, |f| {
                let _ = f.update_pseudorange(
                    &s.inputs,
                    &gen::PseudorangeInputs {
                        r_sat: s.satellites[0].r_sat,
                    },
                    [s.z_pr[0]],
                );
            }),
            time_per_call(&na, reps, |e| e.update(&s.rows_pr[0], &nrows.pr[0])),
            time_per_call(&fa, reps, |e| e.update(&s.rows_pr[0], &frows.pr[0])),
        ),
        (
            "update_landmark",
            time_per_call(&s.filter, reps, |f| {
                let _ = f.update_landmark(
                    0,
                    &s.inputs,
                    &gen::LandmarkInputs { p: s.landmarks[0] },
                    s.z_lm[0],
                );
            }),
            time_per_call(&na, reps, |e| {
                e.update(&s.rows_lm[0][0], &nrows.lm[0][0]);
                e.update(&s.rows_lm[0][1], &nrows.lm[0][1]);
            }),
            time_per_call(&fa, reps, |e| {
                e.update(&s.rows_lm[0][0], &frows.lm[0][0]);
                e.update(&s.rows_lm[0][1], &frows.lm[0][1]);
            }),
        ),
        (
            "cycle_10hz",
            time_per_call(&s.filter, reps, |f| {
                generated_cycle(s, f);
            }),
            time_per_call(&na, reps, |e| nalgebra_cycle(s, &nrows, e)),
            time_per_call(&fa, reps, |e| faer_cycle(s, &frows, e)),
        ),
    ];
    println!("\nfilter_step summary (tactical, 45 states, 8 slots; best of 7 x {reps} calls):");
    println!(
        "{:<20} {:>12} {:>12} {:>12} {:>10} {:>10}",
        "call", "generated", "nalgebra", "faer", "x nalgebra", "x faer"
    );
    for &(name, g, n, f) in &rows {
        println!(
            "{name:<20} {:>10.2}us {:>10.2}us {:>10.2}us {:>10.1} {:>10.1}",
            g.as_secs_f64() * 1e6,
            n.as_secs_f64() * 1e6,
            f.as_secs_f64() * 1e6,
            n.as_secs_f64() / g.as_secs_f64(),
            f.as_secs_f64() / g.as_secs_f64()
        );
    }
    let ci = compact_inputs(&s.inputs);
    let cf = compact_filter(s, &ci);
    let compact_predict = time_per_call(&cf, reps, |f| {
        let _ = f.predict(&ci, DT);
    });
    // The first landmark update of a cycle, after its predict has applied the held terms (from
    // the steady state it would first make room for its own).
    let mut after_predict = cf.clone();
    let _ = after_predict.predict(&ci, DT);
    let compact_landmark = time_per_call(&after_predict, reps, |f| {
        let _ = f.update_landmark(
            0,
            &ci,
            &compact::LandmarkInputs { p: s.landmarks[0] },
            s.z_lm[0],
        );
    });
    let compact = time_per_call(&cf, reps, |f| {
        compact_cycle(s, &ci, f);
    });
    let (na_cycle, fa_cycle) = (rows[3].2, rows[3].3);
    println!(
        "compact form (host-compact): predict {:.2}us, update_landmark {:.2}us, cycle_10hz {:.2}us = {:.1}x nalgebra, {:.1}x faer",
        compact_predict.as_secs_f64() * 1e6,
        compact_landmark.as_secs_f64() * 1e6,
        compact.as_secs_f64() * 1e6,
        na_cycle.as_secs_f64() / compact.as_secs_f64(),
        fa_cycle.as_secs_f64() / compact.as_secs_f64()
    );
    println!("targets per 10 Hz cycle: >= 10x nalgebra, >= 4x faer");
    println!(
        "covariance kernels: {}",
        if nav_runtime::packed::host_kernels_use_avx2() {
            "compiled with AVX2 (this CPU has it: detected at run time)"
        } else {
            "as compiled for the build's target (no std feature, not x86-64, or no AVX2)"
        }
    );
    let bytes = |real: usize| (gen::N_STATES + gen::N_COV) * real;
    println!(
        "RAM of the generated filter state (x + packed P): host f64 {} bytes ({} + {}), \
         cortex-m4f f32 {} bytes; size_of::<Filter>() = {} (f64), {} (f32)",
        bytes(8),
        gen::N_STATES * 8,
        gen::N_COV * 8,
        bytes(4),
        std::mem::size_of::<gen::Filter>(),
        std::mem::size_of::<navsynth_tests::generated::tactical_cortex_m4f::Filter>()
    );
}

/// A filter whose cycles [`cycle_loop`] runs.
#[derive(Clone, Copy)]
enum Profiled {
    Compact,
    Nalgebra,
    Faer,
}

impl Profiled {
    /// The filter named `compact`, `nalgebra` or `faer`.
    fn parse(name: &str) -> Option<Self> {
        match name {
            "compact" => Some(Self::Compact),
            "nalgebra" => Some(Self::Nalgebra),
            "faer" => Some(Self::Faer),
            _ => None,
        }
    }
}

/// Runs `cycles` 10 Hz cycles of `filter`, each from a copy of the same state, for a
/// profiler: `scripts/count-flops.sh` runs it under callgrind, collecting inside
/// [`profiled_cycle`] only, so neither the set-up (the compact filter's warm-up cycles among
/// it) nor the copies are counted.
fn cycle_loop(s: &Scenario, filter: Profiled, cycles: usize) {
    match filter {
        Profiled::Compact => {
            let ci = compact_inputs(&s.inputs);
            let start = compact_filter(s, &ci);
            for _ in 0..cycles {
                profiled_cycle(&mut start.clone(), |f| {
                    black_box(compact_cycle(s, &ci, f));
                });
            }
        }
        Profiled::Nalgebra => {
            let rows = nalgebra_rows(s);
            let start = NalgebraEkf::new(&s.filter);
            for _ in 0..cycles {
                profiled_cycle(&mut start.clone(), |e| nalgebra_cycle(s, &rows, e));
            }
        }
        Profiled::Faer => {
            let rows = faer_rows(s);
            let start = FaerEkf::new(&NalgebraEkf::new(&s.filter));
            for _ in 0..cycles {
                profiled_cycle(&mut start.clone(), |e| faer_cycle(s, &rows, e));
            }
        }
    }
}

/// One cycle of [`cycle_loop`]: never inlined, so that a profiler can collect inside it.
#[inline(never)]
fn profiled_cycle<S>(state: &mut S, cycle: impl FnOnce(&mut S)) {
    cycle(black_box(state));
    black_box(state);
}

fn main() {
    // `FILTER_STEP_LOOP=compact|nalgebra|faer [FILTER_STEP_CYCLES=N]`: a plain loop of cycles
    // for a profiler instead of the benchmarks (checked before the scenario is built).
    if let Ok(name) = std::env::var("FILTER_STEP_LOOP") {
        let Some(filter) = Profiled::parse(&name) else {
            eprintln!("FILTER_STEP_LOOP={name}: expected compact, nalgebra or faer");
            std::process::exit(2);
        };
        let cycles = match std::env::var("FILTER_STEP_CYCLES") {
            Err(_) => 1000,
            Ok(v) => v.parse().unwrap_or_else(|_| {
                eprintln!("FILTER_STEP_CYCLES={v}: expected a number of cycles");
                std::process::exit(2);
            }),
        };
        cycle_loop(&scenario(), filter, cycles);
        return;
    }
    let s = scenario();
    let mut c = Criterion::default().configure_from_args();
    benches(&mut c, &s);
    c.final_summary();
    print_summary(&s);
}
