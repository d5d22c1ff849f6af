//! The dense reference EKF of the numeric proofs (nav-synth's IR against dense maths, and the
//! generated filters against it in the end-to-end tests): numeric F and Q~ of a derivation,
//! Phi/Qd by the model's discretisation, P' = Phi P Phi^T + Qd, the textbook sequential scalar
//! update, and the slot reset T P T^T + E A E^T, all in nalgebra.

use nav_model::Model;
use nav_synth::derive::Derivation;

use super::VarValues;
use nalgebra::{DMatrix, DVector};
use nav_model::schema::Discretisation;

/// A filter state of the dense reference: error-state estimate and full covariance.
#[derive(Clone, Debug)]
pub struct DenseState {
    /// Error state.
    pub x: DVector<f64>,
    /// Covariance (full, symmetric).
    pub p: DMatrix<f64>,
}

/// The model's initial state: zero estimate, diagonal covariance of the states' sigmas.
pub fn initial_dense_state(model: &Model) -> DenseState {
    let n = model.n_states();
    let mut p = DMatrix::zeros(n, n);
    for s in &model.states {
        p[(s.index, s.index)] = s.sigma * s.sigma;
    }
    DenseState {
        x: DVector::zeros(n),
        p,
    }
}

/// A matrix from rows of numbers.
pub fn to_dmatrix(rows: &[Vec<f64>], cols: usize) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), cols, |i, j| rows[i][j])
}

/// Phi and Qd from numeric F and Q~ = G diag(q) G^T by `method`, written out here.
pub fn dense_discretise(
    method: Discretisation,
    f: &DMatrix<f64>,
    qc: &DMatrix<f64>,
    dt: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = f.nrows();
    let id = DMatrix::<f64>::identity(n, n);
    let fdt = f * dt;
    match method {
        Discretisation::FirstOrder => (&id + &fdt, qc * dt),
        Discretisation::SecondOrder => {
            let phi = &id + &fdt + &fdt * &fdt * 0.5;
            let qd = qc * dt + (f * qc + qc * f.transpose()) * (dt * dt / 2.0);
            (phi, qd)
        }
        Discretisation::VanLoan => {
            // Phi = sum_{k<=7} (F dt)^k / k!; Qd = sum_{k<7} dt^(k+1)/(k+1)! M_k,
            // M_0 = Q~, M_k = F M_(k-1) + M_(k-1) F^T.
            let mut phi = id.clone();
            let mut term = id;
            let mut qd = DMatrix::zeros(n, n);
            let mut m = qc.clone();
            let mut coef = 1.0;
            for k in 0..7 {
                coef *= dt / (k + 1) as f64;
                qd += &m * coef;
                m = f * &m + &m * f.transpose();
                term = &term * &fdt / (k + 1) as f64;
                phi += &term;
            }
            (phi, qd)
        }
    }
}

/// Numeric F and Q~ = G diag(q) G^T of derivation `d` at the values `vals`.
pub fn dense_f_qc(d: &Derivation, vals: &VarValues) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = d.n;
    let f = to_dmatrix(&vals.eval_matrix(d, &d.f), n);
    let g = to_dmatrix(&vals.eval_matrix(d, &d.g), d.noise.len());
    let q = DMatrix::from_diagonal(&DVector::from_iterator(
        d.noise.len(),
        d.noise.iter().map(|c| c.spectral_density),
    ));
    let qc = &g * q * g.transpose();
    (f, qc)
}

/// Dense predict: x' = Phi x, P' = Phi P Phi^T + Qd.
pub fn dense_predict(
    method: Discretisation,
    f: &DMatrix<f64>,
    qc: &DMatrix<f64>,
    dt: f64,
    s: &DenseState,
) -> DenseState {
    let (phi, qd) = dense_discretise(method, f, qc, dt);
    DenseState {
        x: &phi * &s.x,
        p: &phi * &s.p * phi.transpose() + qd,
    }
}

/// What a dense update computed: prior innovations and variances, joint NIS.
#[derive(Clone, Debug)]
pub struct DenseOutcome {
    /// z - h(nominal) - H x of the prior, per component.
    pub innovation: Vec<f64>,
    /// H P H^T + R of the prior, per component.
    pub variance: Vec<f64>,
    /// Joint normalised innovation squared of the sequential updates.
    pub nis: f64,
}

/// Textbook sequential scalar EKF update over dense matrices (always applied; the caller
/// decides about the gate).
pub fn dense_update(
    h: &DMatrix<f64>,
    predicted: &[f64],
    r: &[f64],
    z: &[f64],
    prior: &DenseState,
) -> (DenseState, DenseOutcome) {
    let mut s = prior.clone();
    let mut nis = 0.0;
    let mut innovation = vec![];
    let mut variance = vec![];
    for k in 0..h.nrows() {
        let hk = h.row(k).clone_owned();
        innovation.push(z[k] - predicted[k] - (&hk * &prior.x)[0]);
        variance.push((&hk * &prior.p * hk.transpose())[0] + r[k]);
        let y = z[k] - predicted[k] - (&hk * &s.x)[0];
        let sk = (&hk * &s.p * hk.transpose())[0] + r[k];
        let gain = &s.p * hk.transpose() / sk;
        s.x += &gain * y;
        s.p -= &gain * gain.transpose() * sk;
        s.p = (&s.p + s.p.transpose()) * 0.5;
        nis += y * y / sk;
    }
    (
        s,
        DenseOutcome {
            innovation,
            variance,
            nis,
        },
    )
}

/// Dense slot reset: the slot's rows of T are `slot_rows` (3 x n), the rest identity;
/// P' = T P T^T + E added E^T, x' = T x.
pub fn dense_slot_reset(
    slot: &[usize],
    slot_rows: &DMatrix<f64>,
    added: &DMatrix<f64>,
    s: &DenseState,
) -> DenseState {
    let n = s.x.len();
    let mut t = DMatrix::<f64>::identity(n, n);
    let mut e = DMatrix::<f64>::zeros(n, slot.len());
    for (a, &i) in slot.iter().enumerate() {
        t.set_row(i, &slot_rows.row(a));
        e[(i, a)] = 1.0;
    }
    DenseState {
        x: &t * &s.x,
        p: &t * &s.p * t.transpose() + &e * added * e.transpose(),
    }
}
