//! Linearisation: the continuous error dynamics F and noise input G, and per measurement the
//! predicted value h(nominal) and the Jacobian H, and per landmark slot the initialisation
//! Jacobians, all as graph nodes evaluated at zero error (true = nominal (+) error).
//!
//! Differentiate first, then simplify: the Jacobian entries come from [`crate::diff`] on the
//! lowered physical expressions, then each distinct nonzero entry is simplified by egg within
//! counted limits.

use nav_model::expr::Shape;
use nav_model::Model;

use crate::diff::diff;
use crate::graph::{Graph, NodeId, VarId};
use crate::lower::{self, lower, state_var, Lowered, Scope};
use crate::simplify::{Limits, OnLimit, Simplifier, SimplifyOptions};

/// Why synthesis failed.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthError {
    /// What went wrong, naming the model item.
    pub message: String,
    /// What to do about it.
    pub help: String,
}

impl std::fmt::Display for SynthError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}\n  help: {}", self.message, self.help)
    }
}

impl std::error::Error for SynthError {}

/// Options of synthesis.
#[derive(Clone, Debug)]
pub struct SynthOptions {
    /// Simplify Jacobian entries with egg.
    pub simplify: bool,
    /// egg limits per entry (counted, never timed).
    pub simplify_limits: Limits,
    /// What to keep when a limit stops egg: the unsimplified entry (the default), or the
    /// cheapest form found so far (sound too: an interrupted e-graph holds only proven
    /// equalities, and counted limits keep it deterministic).
    pub on_limit: OnLimit,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self {
            simplify: true,
            simplify_limits: Limits {
                iterations: 8,
                nodes: 5_000,
            },
            on_limit: OnLimit::FallBack,
        }
    }
}

/// A noise input component of the continuous model.
#[derive(Clone, Debug)]
pub struct NoiseComponent {
    /// Graph variable name (`w:<noise>.<k>`).
    pub var: String,
    /// Spectral density (density squared).
    pub spectral_density: f64,
}

/// One measurement's linearisation.
#[derive(Clone, Debug)]
pub struct MeasurementDerivation {
    /// Predicted value per component, h(nominal).
    pub predicted: Vec<NodeId>,
    /// Jacobian rows (dim x n).
    pub h: Vec<Vec<NodeId>>,
    /// Noise variance per component.
    pub r: Vec<f64>,
    /// Graph variable names of the measurement inputs.
    pub input_vars: Vec<String>,
}

/// One slot's initialisation Jacobians.
#[derive(Clone, Debug)]
pub struct InitDerivation {
    /// Index into `model.slots`.
    pub block: usize,
    /// Slot number (1-based).
    pub slot: u32,
    /// Indices of the slot's states.
    pub states: Vec<usize>,
    /// d(slot error)/d(error state): 3 x n.
    pub j: Vec<Vec<NodeId>>,
    /// d(slot error)/d(noisy input) times the input's sigma: 3 x (noise count).
    pub j_noise: Vec<Vec<NodeId>>,
    /// Graph variable names of the initialisation inputs.
    pub input_vars: Vec<String>,
}

/// Everything linearised, in one graph.
pub struct Derivation {
    /// The graph holding every expression.
    pub graph: Graph,
    /// Number of error states.
    pub n: usize,
    /// The raw (nonlinear) error dynamics f(x, w), one node per state.
    pub dynamics: Vec<NodeId>,
    /// F = df/dx at zero error (n x n).
    pub f: Vec<Vec<NodeId>>,
    /// G = df/dw at zero error (n x noise components).
    pub g: Vec<Vec<NodeId>>,
    /// Noise components (columns of G).
    pub noise: Vec<NoiseComponent>,
    /// Per measurement (model order).
    pub measurements: Vec<MeasurementDerivation>,
    /// Per slot of every slot block that declares an initialisation.
    pub inits: Vec<InitDerivation>,
    /// Graph variables of the error states, in order.
    pub state_vars: Vec<VarId>,
    /// Graph variable names of the per-step inputs.
    pub input_vars: Vec<String>,
    /// Entries simplified / total nonzero entries considered.
    pub simplified: (usize, usize),
}

/// Linearise a model.
pub fn derive(model: &Model, opts: &SynthOptions) -> Result<Derivation, SynthError> {
    let mut graph = Graph::new();
    let internal = |m: String| SynthError {
        message: m,
        help: "this is a bug in navsynth: please report it with the model".into(),
    };
    let scope = lower::model_scope(&mut graph, model).map_err(|e| internal(e.0))?;
    let n = model.n_states();
    let state_vars: Vec<VarId> = (0..n)
        .map(|i| graph.var(&state_var(i)).pipe_var(&graph))
        .collect();

    // Error dynamics, one scalar per state.
    let mut dynamics = vec![graph.zero(); n];
    for group in &model.groups {
        let v = lower(&mut graph, &scope, &group.dynamics)
            .map_err(|e| internal(format!("dynamics of {}: {e}", group.name)))?;
        for (k, &i) in group.states.iter().enumerate() {
            dynamics[i] = v.components()[k];
        }
    }
    let mut noise = vec![];
    for w in &model.noises {
        let comps = if w.shape == Shape::Scalar { 1 } else { 3 };
        for k in 0..comps {
            noise.push(NoiseComponent {
                var: lower::noise_var(&w.name, k, w.shape),
                spectral_density: w.density * w.density,
            });
        }
    }
    let noise_vars: Vec<VarId> = noise
        .iter()
        .map(|c| graph.var(&c.var).pipe_var(&graph))
        .collect();
    let zero = graph.zero();
    let at_zero: Vec<(VarId, NodeId)> = state_vars
        .iter()
        .chain(&noise_vars)
        .map(|&v| (v, zero))
        .collect();

    // f(0, 0) must vanish: the dynamics of an error model are those of the error.
    let f0 = graph.substitute_many(&dynamics, &at_zero);
    for (i, &v) in f0.iter().enumerate() {
        if !graph.is_zero(v) {
            return Err(SynthError {
                message: format!(
                    "the dynamics of `{}` do not vanish at zero error: {}",
                    model.states[i].name,
                    graph.display(v)
                ),
                help: "write the time derivative of the ERROR, so every term contains an error state or a noise".into(),
            });
        }
    }
    let jac = |graph: &mut Graph, outs: &[NodeId], vars: &[VarId]| -> Vec<Vec<NodeId>> {
        outs.iter()
            .map(|&o| {
                let row: Vec<NodeId> = vars.iter().map(|&v| diff(graph, o, v)).collect();
                graph.substitute_many(&row, &at_zero)
            })
            .collect()
    };
    let f = jac(&mut graph, &dynamics, &state_vars);
    let g = jac(&mut graph, &dynamics, &noise_vars);
    // Noise must enter linearly: G may not depend on the states or noises themselves.
    for (i, row) in g.iter().enumerate() {
        for &e in row {
            if graph.support(e).iter().any(|v| noise_vars.contains(v)) {
                return Err(SynthError {
                    message: format!(
                        "noise enters the dynamics of `{}` nonlinearly",
                        model.states[i].name
                    ),
                    help:
                        "write white noise as an additive term (possibly times a matrix of inputs)"
                            .into(),
                });
            }
        }
    }

    // Measurements.
    let mut measurements = vec![];
    for m in &model.measurements {
        let mut ms = scope.clone();
        let mut input_vars = vec![];
        for i in &m.inputs {
            lower::bind_input(&mut graph, &mut ms, i);
            input_vars.extend(lower::input_var_names(&i.name, i.shape));
        }
        for d in &m.definitions {
            let v = lower(&mut graph, &ms, &d.expr)
                .map_err(|e| internal(format!("{}: {e}", m.name)))?;
            ms.bind(&d.name, v);
        }
        let hs: Vec<NodeId> =
            m.h.iter()
                .map(|e| lower(&mut graph, &ms, e).map(|v| v.scalar().unwrap_or(zero)))
                .collect::<Result<_, _>>()
                .map_err(|e| internal(format!("{}: {e}", m.name)))?;
        let predicted = graph.substitute_many(&hs, &at_zero);
        let h = jac(&mut graph, &hs, &state_vars);
        measurements.push(MeasurementDerivation {
            predicted,
            h,
            r: m.sigma.iter().map(|s| s * s).collect(),
            input_vars,
        });
    }

    // Slot initialisations: error = position(nominal) - position(true), so J = -d position/dx.
    let mut inits = vec![];
    for (bi, b) in model.slots.iter().enumerate() {
        let Some(init) = &b.init else { continue };
        for k in 1..=b.count {
            let first = b.first_state + (k as usize - 1) * b.states_per_slot;
            let states: Vec<usize> = (first..first + b.states_per_slot).collect();
            let mut is = scope.clone();
            bind_slot_locals(&mut graph, &mut is, model, b, k);
            let mut input_vars = vec![];
            for i in &init.inputs {
                lower::bind_input(&mut graph, &mut is, i);
                input_vars.extend(lower::input_var_names(&i.name, i.shape));
            }
            for d in &init.definitions {
                let v = lower(&mut graph, &is, &d.expr)
                    .map_err(|e| internal(format!("init of {}: {e}", b.block)))?;
                is.bind(&d.name, v);
            }
            let pos = lower(&mut graph, &is, &init.position)
                .map_err(|e| internal(format!("init of {}: {e}", b.block)))?;
            let pos = pos.components();
            let dpos = jac(&mut graph, &pos, &state_vars);
            let j: Vec<Vec<NodeId>> = dpos
                .iter()
                .map(|row| row.iter().map(|&e| graph.neg(e)).collect())
                .collect();
            let mut noise_vars = vec![];
            let mut sigmas = vec![];
            for (name, sigma) in &init.noise {
                noise_vars.push(graph.var(name).pipe_var(&graph));
                sigmas.push(*sigma);
            }
            let dn = jac(&mut graph, &pos, &noise_vars);
            let j_noise: Vec<Vec<NodeId>> = dn
                .iter()
                .map(|row| {
                    row.iter()
                        .zip(&sigmas)
                        .map(|(&e, &s)| {
                            let c = graph.constant(s).unwrap_or(zero);
                            graph.mul(e, c)
                        })
                        .collect()
                })
                .collect();
            inits.push(InitDerivation {
                block: bi,
                slot: k,
                states,
                j,
                j_noise,
                input_vars,
            });
        }
    }

    let input_vars = model
        .inputs
        .iter()
        .flat_map(|i| lower::input_var_names(&i.name, i.shape))
        .collect();
    let mut d = Derivation {
        graph,
        n,
        dynamics,
        f,
        g,
        noise,
        measurements,
        inits,
        state_vars,
        input_vars,
        simplified: (0, 0),
    };
    if opts.simplify {
        d.simplify(opts);
    }
    Ok(d)
}

/// Bind a slot block's own states (unsuffixed names) to slot `k`'s states, so slot
/// expressions written with bare names lower for that slot.
fn bind_slot_locals(
    graph: &mut Graph,
    scope: &mut Scope,
    model: &Model,
    b: &nav_model::SlotBlock,
    k: u32,
) {
    let suffix = format!("_{k}");
    for g in model
        .groups
        .iter()
        .filter(|g| g.block == b.block && g.slot == Some(k))
    {
        let base = g.name.strip_suffix(&suffix).unwrap_or(&g.name);
        let nodes: Vec<NodeId> = g.states.iter().map(|&i| graph.var(&state_var(i))).collect();
        if g.shape == Shape::Vector {
            scope.bind(base, Lowered::Vector([nodes[0], nodes[1], nodes[2]]));
        }
        for &i in &g.states {
            let s = &model.states[i];
            let base = s.name.strip_suffix(&suffix).unwrap_or(&s.name);
            let v = graph.var(&state_var(i));
            scope.bind(base, Lowered::Scalar(v));
        }
    }
}

impl Derivation {
    /// Simplify every distinct nonzero Jacobian entry with egg (counted limits; a result is
    /// kept only when cheaper, and per `opts.on_limit` when a limit stopped the run).
    fn simplify(&mut self, opts: &SynthOptions) {
        let simplifier = Simplifier::new(SimplifyOptions {
            limits: opts.simplify_limits,
            on_limit: OnLimit::UseBest,
        });
        let mut roots: Vec<NodeId> = vec![];
        let push = |m: &Vec<Vec<NodeId>>, roots: &mut Vec<NodeId>| {
            for row in m {
                roots.extend(row.iter().copied());
            }
        };
        push(&self.f, &mut roots);
        push(&self.g, &mut roots);
        for m in &self.measurements {
            push(&m.h, &mut roots);
            roots.extend(m.predicted.iter().copied());
        }
        for i in &self.inits {
            push(&i.j, &mut roots);
            push(&i.j_noise, &mut roots);
        }
        let mut distinct: Vec<NodeId> = roots
            .into_iter()
            .filter(|&r| self.graph.as_const(r).is_none() && self.graph.as_var(r).is_none())
            .collect();
        distinct.sort();
        distinct.dedup();
        let (new, reports) = simplifier.simplify_each(&mut self.graph, &distinct);
        let changed = distinct.iter().zip(&new).filter(|(a, b)| a != b).count();
        self.simplified = (changed, distinct.len());
        let _ = reports;
        let map: std::collections::HashMap<NodeId, NodeId> =
            distinct.into_iter().zip(new).collect();
        let fix = |m: &mut Vec<Vec<NodeId>>| {
            for row in m.iter_mut() {
                for e in row.iter_mut() {
                    if let Some(&n) = map.get(e) {
                        *e = n;
                    }
                }
            }
        };
        fix(&mut self.f);
        fix(&mut self.g);
        for m in &mut self.measurements {
            fix(&mut m.h);
            for e in &mut m.predicted {
                if let Some(&n) = map.get(e) {
                    *e = n;
                }
            }
        }
        for i in &mut self.inits {
            fix(&mut i.j);
            fix(&mut i.j_noise);
        }
    }
}

/// `graph.var(name)` returns a node; this gets the variable behind it.
trait PipeVar {
    fn pipe_var(self, graph: &Graph) -> VarId;
}
impl PipeVar for NodeId {
    fn pipe_var(self, graph: &Graph) -> VarId {
        graph.as_var(self).expect("var() returns a variable node")
    }
}
