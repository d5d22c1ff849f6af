//! Discretisation, structure of P, and the filter-step programs (predict, sequential scalar
//! updates, slot initialisation and drop), over structural nonzeros only.
//!
//! Discretisation error (F continuous, dt the step, Q~ = G Q G^T):
//! - first order: Phi = I + F dt, Qd = Q~ dt; local error O(dt^2) in both;
//! - second order: Phi = I + F dt + F^2 dt^2 / 2, Qd = Q~ dt + (F Q~ + Q~ F^T) dt^2 / 2; O(dt^3);
//! - Van Loan: the Taylor series of Van Loan's block exponential to seventh order in dt:
//!   Phi = sum F^k dt^k / k!, Qd = sum_k dt^(k+1)/(k+1)! M_k with M_0 = Q~,
//!   M_k = F M_(k-1) + M_(k-1) F^T; local error O(dt^8): at 10 Hz it agrees with the exact
//!   matrix exponential and quadrature of the Qd integral to about 1e-15 relative
//!   (tests/ir_vs_dense.rs measures it).

use std::collections::BTreeMap;

use nav_model::schema::Discretisation;
use nav_model::Model;

use crate::derive::{derive, Derivation, SynthError, SynthOptions};
use crate::graph::{Graph, NodeId, VarId};
use crate::program::Program;
use crate::structure::Pattern;
use crate::synthesis::{FilterFunction, FunctionKind, Structure, Synthesis};

type Mat = Vec<Vec<NodeId>>;

/// Sum of products over the pairs whose factors are both structurally nonzero.
fn mac(g: &mut Graph, pairs: impl IntoIterator<Item = (NodeId, NodeId)>) -> NodeId {
    let pairs: Vec<(NodeId, NodeId)> = pairs.into_iter().collect();
    let live: Vec<(NodeId, NodeId)> = pairs
        .into_iter()
        .filter(|&(a, b)| !g.is_zero(a) && !g.is_zero(b))
        .collect();
    let terms: Vec<NodeId> = live.into_iter().map(|(a, b)| g.mul(a, b)).collect();
    g.sum(terms)
}

fn zeros(g: &mut Graph, r: usize, c: usize) -> Mat {
    let z = g.zero();
    vec![vec![z; c]; r]
}

fn pattern_of(g: &Graph, m: &Mat) -> Pattern {
    let mut p = Pattern::empty(m.len(), m.first().map_or(0, |r| r.len()));
    for (i, row) in m.iter().enumerate() {
        for (j, &e) in row.iter().enumerate() {
            if !g.is_zero(e) {
                p.set(i, j);
            }
        }
    }
    p
}

/// Sparse symbolic product (skips structural zeros).
fn mat_mul(g: &mut Graph, a: &Mat, b: &Mat) -> Mat {
    let (r, k, c) = (a.len(), b.len(), b.first().map_or(0, |r| r.len()));
    let mut out = zeros(g, r, c);
    for i in 0..r {
        let nz: Vec<usize> = (0..k).filter(|&l| !g.is_zero(a[i][l])).collect();
        for j in 0..c {
            out[i][j] = mac(g, nz.iter().map(|&l| (a[i][l], b[l][j])));
        }
    }
    out
}

fn transpose(m: &Mat) -> Mat {
    let (r, c) = (m.len(), m.first().map_or(0, |r| r.len()));
    (0..c).map(|j| (0..r).map(|i| m[i][j]).collect()).collect()
}

fn add(g: &mut Graph, a: &Mat, b: &Mat) -> Mat {
    a.iter()
        .zip(b)
        .map(|(ra, rb)| ra.iter().zip(rb).map(|(&x, &y)| g.add(x, y)).collect())
        .collect()
}

fn scale(g: &mut Graph, a: &Mat, s: NodeId) -> Mat {
    a.iter()
        .map(|r| r.iter().map(|&x| g.mul(x, s)).collect())
        .collect()
}

fn identity(g: &mut Graph, n: usize) -> Mat {
    let mut m = zeros(g, n, n);
    let one = g.one();
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = one;
    }
    m
}

/// Phi and Qd as graph nodes, in terms of `dt`.
pub fn discretise(d: &mut Derivation, method: Discretisation) -> (Mat, Mat) {
    let n = d.n;
    let g = &mut d.graph;
    let dt = g.var("dt");
    // Q~ = G diag(q) G^T
    let mut gq = d.g.clone();
    for row in gq.iter_mut() {
        for (k, e) in row.iter_mut().enumerate() {
            let q = g
                .constant(d.noise[k].spectral_density)
                .unwrap_or_else(|_| g.zero());
            *e = g.mul(*e, q);
        }
    }
    let qc = mat_mul(g, &gq, &transpose(&d.g));
    let id = identity(g, n);
    let order = match method {
        Discretisation::FirstOrder => 1,
        Discretisation::SecondOrder => 2,
        Discretisation::VanLoan => 7,
    };
    let mut phi = id.clone();
    let mut term = id; // F^k dt^k / k!
    let mut qd = zeros(g, n, n);
    let mut mk = qc.clone();
    let mut dt_pow = dt; // dt^(k+1)
    let mut fact = 1.0; // (k+1)!
    for k in 0..order {
        // Qd += dt^(k+1)/(k+1)! M_k
        fact *= (k + 1) as f64;
        let c = g.constant(1.0 / fact).unwrap_or_else(|_| g.zero());
        let coef = g.mul(dt_pow, c);
        let t = scale(g, &mk, coef);
        qd = add(g, &qd, &t);
        // Phi += F^(k+1) dt^(k+1) / (k+1)!
        let kf = g
            .constant(1.0 / (k + 1) as f64)
            .unwrap_or_else(|_| g.zero());
        let fdt = scale(g, &d.f, dt);
        let next = mat_mul(g, &term, &fdt);
        term = scale(g, &next, kf);
        phi = add(g, &phi, &term);
        if k + 1 < order {
            let fm = mat_mul(g, &d.f, &mk);
            let mf = mat_mul(g, &mk, &transpose(&d.f));
            mk = add(g, &fm, &mf);
            dt_pow = g.mul(dt_pow, dt);
        }
    }
    (phi, qd)
}

/// Symbolic covariance: a node per structurally nonzero entry (symmetric lookup).
struct SymCov {
    vars: BTreeMap<(usize, usize), NodeId>,
    zero: NodeId,
}

impl SymCov {
    fn new(g: &mut Graph, p: &Pattern) -> Self {
        let mut vars = BTreeMap::new();
        for i in 0..p.rows() {
            for j in i..p.cols() {
                if p.get(i, j) {
                    vars.insert((i, j), g.var(&cov_name(i, j)));
                }
            }
        }
        Self {
            vars,
            zero: g.zero(),
        }
    }
    fn get(&self, i: usize, j: usize) -> NodeId {
        let key = if i <= j { (i, j) } else { (j, i) };
        self.vars.get(&key).copied().unwrap_or(self.zero)
    }
}

/// Program variable name of covariance entry (i, j), i <= j.
pub fn cov_name(i: usize, j: usize) -> String {
    format!("P{i}_{j}")
}

/// Structural closure of P: the smallest symmetric pattern containing the initial diagonal and
/// closed under predict, every update and every slot initialisation.
fn p_closure(
    n: usize,
    phi: &Pattern,
    qd: &Pattern,
    hs: &[Pattern],
    inits: &[(Vec<usize>, Pattern)],
) -> Pattern {
    let mut p = Pattern::identity(n);
    loop {
        let mut next = phi
            .product(&p)
            .product(&phi.transpose())
            .union(qd)
            .union(&p);
        for h in hs {
            for k in 0..h.rows() {
                // a = P h_k^T: rows i where some P_ij, h_kj are nonzero.
                let a: Vec<usize> = (0..n)
                    .filter(|&i| h.row(k).any(|j| next.get(i, j)))
                    .collect();
                for &i in &a {
                    for &j in &a {
                        next.set(i, j);
                    }
                }
            }
        }
        for (states, j) in inits {
            // Rows of J P (over INS columns) and J P J^T.
            let jp = j.product(&next);
            for (a, &s) in states.iter().enumerate() {
                for c in 0..n {
                    if jp.get(a, c) {
                        next.set(s, c);
                        next.set(c, s);
                    }
                }
                for &t in states {
                    next.set(s, t);
                }
            }
        }
        let next = next.symmetrised();
        if next == p {
            return p;
        }
        p = next;
    }
}

/// Synthesise a filter from a checked model.
pub fn synthesize(model: &Model, opts: &SynthOptions) -> Result<Synthesis, SynthError> {
    let mut d = derive(model, opts)?;
    let n = d.n;
    let (phi, qd) = discretise(&mut d, model.filter.discretisation);
    let g_ref = &d.graph;
    let f_pat = pattern_of(g_ref, &d.f);
    let phi_pat = pattern_of(g_ref, &phi);
    let qd_pat = pattern_of(g_ref, &qd);
    let q_pat = {
        let gp = pattern_of(g_ref, &d.g);
        gp.product(&gp.transpose())
    };
    let h_pats: Vec<Pattern> = d
        .measurements
        .iter()
        .map(|m| pattern_of(g_ref, &m.h))
        .collect();
    let init_pats: Vec<(Vec<usize>, Pattern)> = d
        .inits
        .iter()
        .map(|i| (i.states.clone(), pattern_of(g_ref, &i.j)))
        .collect();
    let p_pat = p_closure(n, &phi_pat, &qd_pat, &h_pats, &init_pats);

    let cov = SymCov::new(&mut d.graph, &p_pat);
    let xs: Vec<NodeId> = (0..n).map(|i| d.graph.var_node(d.state_vars[i])).collect();
    let mut functions = vec![];

    // Common inputs of every function: x, P entries, step inputs.
    let mut base_inputs: Vec<VarId> = d.state_vars.clone();
    base_inputs.extend(
        cov.vars
            .values()
            .map(|&v| d.graph.as_var(v).expect("covariance entries are variables")),
    );
    let step_vars: Vec<VarId> = d
        .input_vars
        .iter()
        .filter_map(|name| d.graph.var_id(name))
        .collect();
    base_inputs.extend(step_vars.iter().copied());

    // ---- predict
    {
        let g = &mut d.graph;
        let dt = g.var("dt");
        let dt_var = g.as_var(dt).expect("dt is a variable");
        let mut outputs = vec![];
        for i in 0..n {
            let v = mac(g, (0..n).map(|j| (phi[i][j], xs[j])));
            if v != xs[i] {
                outputs.push((format!("new.x{i}"), v));
            }
        }
        // A = Phi P, then P' = A Phi^T + Qd on the upper triangle of the pattern.
        let mut a = vec![vec![cov.zero; n]; n];
        for i in 0..n {
            let nz: Vec<usize> = (0..n).filter(|&l| !g.is_zero(phi[i][l])).collect();
            for k in 0..n {
                let terms: Vec<NodeId> = nz
                    .iter()
                    .filter(|&&l| p_pat.get(l, k))
                    .map(|&l| g.mul(phi[i][l], cov.get(l, k)))
                    .collect();
                a[i][k] = g.sum(terms);
            }
        }
        for (&(i, j), &old) in &cov.vars {
            let nz: Vec<usize> = (0..n)
                .filter(|&k| !g.is_zero(phi[j][k]) && !g.is_zero(a[i][k]))
                .collect();
            let mut terms: Vec<NodeId> = nz.iter().map(|&k| g.mul(a[i][k], phi[j][k])).collect();
            terms.push(qd[i][j]);
            let v = g.sum(terms);
            if v != old {
                outputs.push((format!("new.{}", cov_name(i, j)), v));
            }
        }
        let mut inputs = base_inputs.clone();
        inputs.push(dt_var);
        let program = Program::new(g, &inputs, &outputs).map_err(program_error)?;
        functions.push(FilterFunction {
            name: "predict".into(),
            kind: FunctionKind::Predict,
            program,
        });
    }
    let mut p_predict_changes = Pattern::empty(n, n);
    for o in &functions[0].program.outputs {
        if let Some((i, j)) = o.name.strip_prefix("new.P").and_then(parse_ij) {
            p_predict_changes.set(i, j);
            p_predict_changes.set(j, i);
        }
    }

    // ---- measurement updates (sequential scalar, symmetric form)
    for (mi, m) in model.measurements.iter().enumerate() {
        let md = &d.measurements[mi];
        let g = &mut d.graph;
        let mut x: Vec<NodeId> = xs.clone();
        let mut p: BTreeMap<(usize, usize), NodeId> = cov.vars.clone();
        let get = |p: &BTreeMap<(usize, usize), NodeId>, i: usize, j: usize| {
            let key = if i <= j { (i, j) } else { (j, i) };
            p.get(&key).copied().unwrap_or(cov.zero)
        };
        let mut outputs = vec![];
        let mut extra_inputs = vec![];
        for name in &md.input_vars {
            extra_inputs.push(g.var(name));
        }
        let mut nis = g.zero();
        let mut earlier: Vec<(Vec<NodeId>, NodeId)> = vec![]; // (a_m, 1/s_m)
        for (k, hrow) in md.h.iter().enumerate() {
            let z = g.var(&format!("z.{k}"));
            extra_inputs.push(z);
            let support: Vec<usize> = (0..n).filter(|&j| !g.is_zero(hrow[j])).collect();
            // Prior innovation and prior variance (reported), sequential ones (used).
            let hx_prior: Vec<NodeId> = support.iter().map(|&j| g.mul(hrow[j], xs[j])).collect();
            let hx_prior = g.sum(hx_prior);
            let pred = g.add(md.predicted[k], hx_prior);
            let y_prior = g.sub(z, pred);
            let hx: Vec<NodeId> = support.iter().map(|&j| g.mul(hrow[j], x[j])).collect();
            let hx = g.sum(hx);
            let pred_seq = g.add(md.predicted[k], hx);
            let y = g.sub(z, pred_seq);
            let a: Vec<NodeId> = (0..n)
                .map(|i| {
                    let terms: Vec<NodeId> = support
                        .iter()
                        .filter(|&&j| p_pat.get(i, j))
                        .map(|&j| g.mul(get(&p, i, j), hrow[j]))
                        .collect();
                    g.sum(terms)
                })
                .collect();
            let ha: Vec<NodeId> = support.iter().map(|&j| g.mul(hrow[j], a[j])).collect();
            let r = g.constant(md.r[k]).unwrap_or(cov.zero);
            let hph = g.sum(ha);
            let s = g.add(hph, r);
            let one = g.one();
            let inv_s = g.div(one, s);
            // Prior variance of component k: s + sum over earlier components (h_k a_m)^2 / s_m.
            let mut prior_var = s;
            for (am, inv_sm) in &earlier {
                let t: Vec<NodeId> = support.iter().map(|&j| g.mul(hrow[j], am[j])).collect();
                let hk_am = g.sum(t);
                let sq = g.mul(hk_am, hk_am);
                let t = g.mul(sq, *inv_sm);
                prior_var = g.add(prior_var, t);
            }
            outputs.push((format!("innovation.{k}"), y_prior));
            outputs.push((format!("variance.{k}"), prior_var));
            let ys = g.mul(y, inv_s);
            let t = g.mul(y, ys);
            nis = g.add(nis, t);
            let gain: Vec<NodeId> = a.iter().map(|&ai| g.mul(ai, inv_s)).collect();
            for i in 0..n {
                if !g.is_zero(gain[i]) {
                    let t = g.mul(gain[i], y);
                    x[i] = g.add(x[i], t);
                }
            }
            let keys: Vec<(usize, usize)> = p.keys().copied().collect();
            for (i, j) in keys {
                if !g.is_zero(a[i]) && !g.is_zero(a[j]) {
                    let t = g.mul(gain[i], a[j]);
                    let old = p[&(i, j)];
                    p.insert((i, j), g.sub(old, t));
                }
            }
            earlier.push((a, inv_s));
        }
        outputs.push(("nis".into(), nis));
        for i in 0..n {
            if x[i] != xs[i] {
                outputs.push((format!("new.x{i}"), x[i]));
            }
        }
        for (&(i, j), &v) in &p {
            if v != cov.vars[&(i, j)] {
                outputs.push((format!("new.{}", cov_name(i, j)), v));
            }
        }
        let mut inputs = base_inputs.clone();
        inputs.extend(extra_inputs.iter().map(|&v| g.as_var(v).expect("variable")));
        let program = Program::new(g, &inputs, &outputs).map_err(program_error)?;
        functions.push(FilterFunction {
            name: format!("update_{}", m.name),
            kind: FunctionKind::Update { measurement: mi },
            program,
        });
    }

    // ---- slot initialisation and drop
    for (bi, b) in model.slots.iter().enumerate() {
        for k in 1..=b.count {
            let first = b.first_state + (k as usize - 1) * b.states_per_slot;
            let slot_states: Vec<usize> = (first..first + b.states_per_slot).collect();
            let in_slot = |i: usize| slot_states.contains(&i);
            let g = &mut d.graph;
            let z = g.zero();
            // map-based and drop: constants/inputs only.
            let sigma_map = g.var("sigma_map");
            for (kind, name) in [
                (
                    FunctionKind::InitMapBased { block: bi, slot: k },
                    format!("init_{}_{k}_map_based", b.slot),
                ),
                (
                    FunctionKind::Drop { block: bi, slot: k },
                    format!("drop_{}_{k}", b.slot),
                ),
            ] {
                let mut outputs = vec![];
                for &(i, j) in cov.vars.keys() {
                    if in_slot(i) || in_slot(j) {
                        let v = if i == j {
                            match kind {
                                FunctionKind::InitMapBased { .. } => g.mul(sigma_map, sigma_map),
                                _ => {
                                    let s = b.unused_sigma[i - first];
                                    g.constant(s * s).unwrap_or(z)
                                }
                            }
                        } else {
                            z
                        };
                        outputs.push((format!("new.{}", cov_name(i, j)), v));
                    }
                }
                for &i in &slot_states {
                    outputs.push((format!("new.x{i}"), z));
                }
                let mut inputs = vec![];
                if matches!(kind, FunctionKind::InitMapBased { .. }) {
                    inputs.push(g.as_var(sigma_map).expect("variable"));
                }
                let program = Program::new(g, &inputs, &outputs).map_err(program_error)?;
                functions.push(FilterFunction {
                    name,
                    kind,
                    program,
                });
            }
            // map-building
            if let Some(init) = d.inits.iter().find(|i| i.block == bi && i.slot == k) {
                let mut outputs = vec![];
                let jrows = &init.j;
                let others: Vec<usize> = (0..n).filter(|&c| !in_slot(c)).collect();
                // J P over the non-slot columns.
                let mut jp = vec![vec![z; n]; slot_states.len()];
                for a in 0..slot_states.len() {
                    let nzj: Vec<usize> = others
                        .iter()
                        .copied()
                        .filter(|&l| !g.is_zero(jrows[a][l]))
                        .collect();
                    for &c in &others {
                        let terms: Vec<NodeId> = nzj
                            .iter()
                            .filter(|&&l| p_pat.get(l, c))
                            .map(|&l| g.mul(jrows[a][l], cov.get(l, c)))
                            .collect();
                        jp[a][c] = g.sum(terms);
                    }
                }
                for (a, &s) in slot_states.iter().enumerate() {
                    for &c in &others {
                        let key = if s <= c { (s, c) } else { (c, s) };
                        if cov.vars.contains_key(&key) {
                            outputs.push((format!("new.{}", cov_name(key.0, key.1)), jp[a][c]));
                        }
                    }
                    for (bb, &t) in slot_states.iter().enumerate().skip(a) {
                        let nzj: Vec<usize> = others
                            .iter()
                            .copied()
                            .filter(|&l| !g.is_zero(jrows[bb][l]))
                            .collect();
                        let mut terms: Vec<NodeId> =
                            nzj.iter().map(|&l| g.mul(jp[a][l], jrows[bb][l])).collect();
                        for (na, nb) in init.j_noise[a].iter().zip(&init.j_noise[bb]) {
                            terms.push(g.mul(*na, *nb));
                        }
                        let v = g.sum(terms);
                        outputs.push((format!("new.{}", cov_name(s, t)), v));
                    }
                    let v = mac(g, others.iter().map(|&l| (jrows[a][l], xs[l])));
                    outputs.push((format!("new.x{s}"), v));
                }
                let mut inputs = base_inputs.clone();
                inputs.extend(init.input_vars.iter().filter_map(|name| g.var_id(name)));
                let program = Program::new(g, &inputs, &outputs).map_err(program_error)?;
                functions.push(FilterFunction {
                    name: format!("init_{}_{k}_map_building", b.slot),
                    kind: FunctionKind::InitMapBuilding { block: bi, slot: k },
                    program,
                });
            }
        }
    }

    let compact = crate::compact::compact(&mut d, model, &phi, &qd, &step_vars)
        .map_err(|e| format!("{}: {}", e.message, e.help));
    let structure = Structure {
        f: f_pat,
        phi: phi_pat,
        q: q_pat,
        qd: qd_pat,
        h: h_pats,
        p: p_pat,
        p_predict_changes,
    };
    Ok(Synthesis {
        model: model.clone(),
        n,
        structure,
        functions,
        compact,
    })
}

fn parse_ij(s: &str) -> Option<(usize, usize)> {
    let (i, j) = s.split_once('_')?;
    Some((i.parse().ok()?, j.parse().ok()?))
}

fn program_error(e: crate::program::ProgramError) -> SynthError {
    SynthError {
        message: format!("building a filter program failed: {e:?}"),
        help: "this is a bug in navsynth: please report it with the model".into(),
    }
}
