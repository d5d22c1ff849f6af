//! Shared fixtures of nav-synth's numeric proof tests: loading the shipped models, drawing
//! realistic random operating points (INS pose, satellites, landmarks, first-sight image
//! points), evaluating the model's own expressions with nav-model's AST evaluator (the
//! independent oracle) and evaluating a `Derivation`'s graph nodes by variable name.
//!
//! Each test binary uses a different subset of these helpers, so unused-item warnings are
//! silenced for this module only.
#![allow(dead_code)]

pub mod dense;
pub mod ir;

use std::collections::HashMap;
use std::f64::consts::PI;

use nav_model::expr::{parse, Shape, Value};
use nav_model::Model;
use nav_synth::derive::Derivation;
use nav_synth::graph::{FnEnv, NodeId};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// WGS-84 semi-major axis (m), for placing the receiver and the local origin.
pub const WGS84_A: f64 = 6378137.0;
/// WGS-84 first eccentricity squared.
pub const WGS84_E2: f64 = 0.00669437999014;
/// Radius of a GPS satellite's orbit (m): about 20,200 km above the equatorial radius.
pub const GPS_ORBIT_RADIUS: f64 = WGS84_A + 20_200_000.0;
/// Orbital speed of a GPS satellite (m/s).
pub const GPS_ORBIT_SPEED: f64 = 3874.0;
/// Standard gravity (m/s^2), the size of the specific force of a UAV in cruise.
pub const GRAVITY: f64 = 9.80665;

/// Names of the shipped models (files under `models/`).
pub const SHIPPED_MODELS: [&str; 3] = ["tactical", "navigation", "mems"];

/// Loads `models/<name>.ron`, panicking with the rendered diagnostics if it does not check.
pub fn load(name: &str) -> Model {
    let path = format!("{}/../models/{name}.ron", env!("CARGO_MANIFEST_DIR"));
    nav_model::load_model(&path)
        .unwrap_or_else(|d| panic!("{path} does not check:\n{}", d.render_plain()))
}

/// One satellite seen by the receiver.
#[derive(Clone, Copy, Debug)]
pub struct Satellite {
    /// Position relative to the local origin (ECEF axes), m.
    pub r_sat: [f64; 3],
    /// Velocity (ECEF), m/s.
    pub v_sat: [f64; 3],
}

/// What the runtime supplies when a landmark slot is referenced at first sight.
#[derive(Clone, Copy, Debug)]
pub struct FirstSight {
    /// Normalised image x.
    pub u: f64,
    /// Normalised image y.
    pub v: f64,
    /// Terrain height under the landmark, m.
    pub h_ground: f64,
    /// Terrain gradient under the landmark (dh/dE, dh/dN).
    pub slope: [f64; 2],
}

impl FirstSight {
    /// The values of the map-building initialisation's inputs, by name.
    pub fn inputs(&self) -> [(&'static str, f64); 5] {
        [
            ("u", self.u),
            ("v", self.v),
            ("h_ground", self.h_ground),
            ("slope_e", self.slope[0]),
            ("slope_n", self.slope[1]),
        ]
    }
}

/// A random but realistic operating point of the whole model.
#[derive(Clone, Debug)]
pub struct OperatingPoint {
    /// Every model input (`lat`, `v_n`, `C_bn`, ...) by name.
    pub inputs: HashMap<String, Value>,
    /// Satellites above the horizon (at least one).
    pub satellites: Vec<Satellite>,
    /// One landmark position per landmark slot (relative to the local origin), in front of the
    /// camera at 50-500 m so the collinearity denominator q_z is positive.
    pub landmarks: Vec<[f64; 3]>,
    /// One first-sight record per landmark slot, with the ray hitting the ground 50-500 m away.
    pub first_sights: Vec<FirstSight>,
}

// ---- small vector helpers (row-major 3x3) ---------------------------------------------------

fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}
fn mat_t_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|c| m[0][c] * v[0] + m[1][c] * v[1] + m[2][c] * v[2])
}
fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale(s: f64, a: [f64; 3]) -> [f64; 3] {
    [s * a[0], s * a[1], s * a[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn unit(a: [f64; 3]) -> [f64; 3] {
    scale(1.0 / dot(a, a).sqrt(), a)
}

/// Geodetic (rad, rad, m) to ECEF (m) on WGS-84, written here independently of the model.
pub fn geodetic_to_ecef(lat: f64, lon: f64, h: f64) -> [f64; 3] {
    let n = WGS84_A / (1.0 - WGS84_E2 * lat.sin().powi(2)).sqrt();
    [
        (n + h) * lat.cos() * lon.cos(),
        (n + h) * lat.cos() * lon.sin(),
        (n * (1.0 - WGS84_E2) + h) * lat.sin(),
    ]
}

/// ENU to ECEF rotation (columns east, north, up), written here independently of the model.
pub fn enu_to_ecef(lat: f64, lon: f64) -> [[f64; 3]; 3] {
    let (sl, cl, so, co) = (lat.sin(), lat.cos(), lon.sin(), lon.cos());
    [
        [-so, -sl * co, cl * co],
        [co, -sl * so, cl * so],
        [0.0, cl, sl],
    ]
}

/// Evaluates a closed expression such as `rot_body_to_enu(0.1, 0.2, 0.3)` with nav-model.
fn eval_closed(text: &str) -> Value {
    let e = parse(text).unwrap_or_else(|err| panic!("`{text}`: {err}"));
    e.eval(&|_| None)
        .unwrap_or_else(|err| panic!("`{text}`: {err}"))
}

fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo..hi)
}

/// Draws a realistic operating point for `model` (see the module doc and the brief): latitude
/// in (-70, 70) deg, any longitude, height 0-3000 m, horizontal speed up to 60 m/s, roll and
/// pitch within +-50 / +-40 deg and any yaw (the attitude matrix comes from the model
/// language's own `rot_body_to_enu`), |f_b| about g, |w_b| < 1 rad/s, `r_e` relative to a
/// local origin a few km away, satellites 20,200 km up and above 10 deg elevation, landmarks
/// 50-500 m along a ray through the image, and random clock offset and drift.
pub fn random_operating_point(rng: &mut ChaCha8Rng, model: &Model) -> OperatingPoint {
    let lat = uniform(rng, -70.0, 70.0).to_radians();
    let lon = uniform(rng, -PI, PI);
    let h = uniform(rng, 0.0, 3000.0);
    let speed = uniform(rng, 0.0, 60.0);
    let course = uniform(rng, -PI, PI);
    let v_n = [
        speed * course.sin(),
        speed * course.cos(),
        uniform(rng, -3.0, 3.0),
    ];
    let (roll, pitch, yaw) = (
        uniform(rng, -50.0, 50.0).to_radians(),
        uniform(rng, -40.0, 40.0).to_radians(),
        uniform(rng, -PI, PI),
    );
    let Value::Matrix(c_bn) =
        eval_closed(&format!("rot_body_to_enu({roll:e}, {pitch:e}, {yaw:e})"))
    else {
        panic!("rot_body_to_enu is a matrix")
    };
    // Specific force: gravity reaction (up in ENU) seen in the body, plus manoeuvre.
    let f_up = mat_t_vec(&c_bn, [0.0, 0.0, GRAVITY]);
    let f_b = add(f_up, [0, 1, 2].map(|_| uniform(rng, -1.5, 1.5)));
    let w_b = [0, 1, 2].map(|_| uniform(rng, -0.5, 0.5));
    let r_rx = geodetic_to_ecef(lat, lon, h);
    let c1 = enu_to_ecef(lat, lon);
    // Local origin: on the ellipsoid a few km from the receiver.
    let (de, dn) = (uniform(rng, -5000.0, 5000.0), uniform(rng, -5000.0, 5000.0));
    let origin = geodetic_to_ecef(lat + dn / WGS84_A, lon + de / (WGS84_A * lat.cos()), 0.0);
    let r_e = sub(r_rx, origin);
    let mut inputs = HashMap::new();
    for (name, value) in [
        ("lat", Value::Scalar(lat)),
        ("lon", Value::Scalar(lon)),
        ("h", Value::Scalar(h)),
        ("v_n", Value::Vector(v_n)),
        ("C_bn", Value::Matrix(c_bn)),
        ("f_b", Value::Vector(f_b)),
        ("w_b", Value::Vector(w_b)),
        ("r_e", Value::Vector(r_e)),
        ("clk", Value::Scalar(uniform(rng, -1e5, 1e5))),
        ("clkd", Value::Scalar(uniform(rng, -100.0, 100.0))),
    ] {
        inputs.insert(name.to_string(), value);
    }
    for i in &model.inputs {
        assert!(
            inputs.contains_key(&i.name),
            "the fixture does not know model input `{}`",
            i.name
        );
    }

    // Satellites above 10 deg elevation on a GPS-radius sphere.
    let satellites = (0..8)
        .map(|_| {
            let (az, el) = (uniform(rng, -PI, PI), uniform(rng, 10.0, 85.0).to_radians());
            let los = mat_vec(&c1, [el.cos() * az.sin(), el.cos() * az.cos(), el.sin()]);
            // |r_rx + rho los| = R: rho = -b + sqrt(b^2 - c).
            let b = dot(r_rx, los);
            let c = dot(r_rx, r_rx) - GPS_ORBIT_RADIUS * GPS_ORBIT_RADIUS;
            let rho = -b + (b * b - c).sqrt();
            let sat = add(r_rx, scale(rho, los));
            // Velocity perpendicular to the radius, in a random direction.
            let t = unit(cross(
                sat,
                [
                    uniform(rng, -1.0, 1.0),
                    uniform(rng, -1.0, 1.0),
                    uniform(rng, -1.0, 1.0),
                ],
            ));
            Satellite {
                r_sat: sub(sat, origin),
                v_sat: scale(GPS_ORBIT_SPEED, t),
            }
        })
        .collect();

    // Camera pose from the model's own definitions at zero error (geometry only, not an oracle).
    let n_slots: usize = model.slots.iter().map(|b| b.count as usize).sum();
    let mut landmarks = vec![];
    let mut first_sights = vec![];
    if n_slots > 0 {
        let env = model_values(
            model,
            &inputs,
            &vec![0.0; model.n_states()],
            &vec![0.0; noise_names(model).len()],
        )
        .expect("the model evaluates at the operating point");
        let (Some(Value::Matrix(a_t)), Some(Value::Vector(s_t))) = (env.get("A_t"), env.get("S_t"))
        else {
            panic!("camera definitions A_t and S_t missing")
        };
        let (Some(Value::Matrix(c_t)), Some(Value::Matrix(m))) = (env.get("C_t"), env.get("M"))
        else {
            panic!("definitions C_t and M missing")
        };
        let lever = match env.get("lever") {
            Some(Value::Vector(l)) => *l,
            _ => [0.0; 3],
        };
        for _ in 0..n_slots {
            let ray = [uniform(rng, -0.5, 0.5), uniform(rng, -0.4, 0.4), 1.0];
            landmarks.push(add(
                *s_t,
                scale(uniform(rng, 50.0, 500.0), mat_vec(a_t, ray)),
            ));
            // First sight: a ray pointing down enough to hit flat ground 50-500 m away.
            let sight = loop {
                let (u, v) = (uniform(rng, -0.4, 0.4), uniform(rng, -0.4, 0.4));
                let ray_up = mat_vec(c_t, mat_vec(m, [u, v, 1.0]))[2];
                if ray_up < -0.25 {
                    let cam_h = h + mat_vec(c_t, lever)[2];
                    break FirstSight {
                        u,
                        v,
                        h_ground: cam_h + uniform(rng, 50.0, 500.0) * ray_up,
                        slope: [uniform(rng, -0.1, 0.1), uniform(rng, -0.1, 0.1)],
                    };
                }
            };
            first_sights.push(sight);
        }
    }
    OperatingPoint {
        inputs,
        satellites,
        landmarks,
        first_sights,
    }
}

// ---- the AST oracle -------------------------------------------------------------------------

/// Names of the white-noise components, in the order of the columns of G
/// (`w:<noise>` for a scalar, `w:<noise>.<k>` for a vector), with each component's noise name.
pub fn noise_names(model: &Model) -> Vec<(String, String, usize)> {
    let mut out = vec![];
    for w in &model.noises {
        if w.shape == Shape::Scalar {
            out.push((format!("w:{}", w.name), w.name.clone(), 0));
        } else {
            for k in 0..3 {
                out.push((format!("w:{}.{k}", w.name), w.name.clone(), k));
            }
        }
    }
    out
}

fn lookup(env: &HashMap<String, Value>) -> impl Fn(&str) -> Option<Value> + '_ {
    move |name| env.get(name).copied()
}

/// Evaluates every model definition in order with nav-model's AST evaluator, from parameters,
/// inputs, the error state `x` and the noise components `w` (G's column order); returns the
/// whole environment (parameters, inputs, states, groups, noises, definitions).
pub fn model_values(
    model: &Model,
    inputs: &HashMap<String, Value>,
    x: &[f64],
    w: &[f64],
) -> Result<HashMap<String, Value>, String> {
    let mut env: HashMap<String, Value> = HashMap::new();
    for p in &model.parameters {
        env.insert(p.name.clone(), Value::Scalar(p.value));
    }
    for i in &model.inputs {
        let v = inputs
            .get(&i.name)
            .ok_or_else(|| format!("no value for input `{}`", i.name))?;
        env.insert(i.name.clone(), *v);
    }
    for s in &model.states {
        env.insert(s.name.clone(), Value::Scalar(x[s.index]));
    }
    for g in &model.groups {
        if g.shape == Shape::Vector {
            env.insert(
                g.name.clone(),
                Value::Vector([x[g.states[0]], x[g.states[1]], x[g.states[2]]]),
            );
        }
    }
    let names = noise_names(model);
    for wi in &model.noises {
        let comps: Vec<f64> = names
            .iter()
            .zip(w)
            .filter(|((_, n, _), _)| *n == wi.name)
            .map(|(_, &v)| v)
            .collect();
        let v = if wi.shape == Shape::Scalar {
            Value::Scalar(comps[0])
        } else {
            Value::Vector([comps[0], comps[1], comps[2]])
        };
        env.insert(wi.name.clone(), v);
    }
    for d in &model.definitions {
        let v = d
            .expr
            .eval(&lookup(&env))
            .map_err(|e| format!("definition {}: {e}", d.name))?;
        env.insert(d.name.clone(), v);
    }
    Ok(env)
}

/// The model's error dynamics f(x, w), one scalar per state, from each group's `dynamics`.
pub fn dynamics_values(model: &Model, env: &HashMap<String, Value>) -> Result<Vec<f64>, String> {
    let mut out = vec![f64::NAN; model.n_states()];
    for g in &model.groups {
        let v = g
            .dynamics
            .eval(&lookup(env))
            .map_err(|e| format!("dynamics of {}: {e}", g.name))?;
        let comps = components(&v);
        for (k, &i) in g.states.iter().enumerate() {
            out[i] = comps[k];
        }
    }
    Ok(out)
}

/// A value's components, row-major.
pub fn components(v: &Value) -> Vec<f64> {
    match v {
        Value::Scalar(s) => vec![*s],
        Value::Vector(a) => a.to_vec(),
        Value::Matrix(m) => m.iter().flatten().copied().collect(),
    }
}

/// The per-measurement inputs of measurement `mi` at `op` by input name: `r_sat`/`v_sat` from
/// satellite `sat`, `P` from the measurement's slot's landmark.
pub fn measurement_inputs(
    model: &Model,
    mi: usize,
    op: &OperatingPoint,
    sat: usize,
) -> Vec<(String, Value)> {
    let m = &model.measurements[mi];
    let s = op.satellites[sat % op.satellites.len()];
    m.inputs
        .iter()
        .map(|i| {
            let v = match i.name.as_str() {
                "r_sat" => Value::Vector(s.r_sat),
                "v_sat" => Value::Vector(s.v_sat),
                "P" => Value::Vector(
                    op.landmarks[m.slot.expect("landmark measurements have a slot") as usize - 1],
                ),
                other => panic!(
                    "the fixture does not know measurement input `{other}` of {}",
                    m.name
                ),
            };
            (i.name.clone(), v)
        })
        .collect()
}

/// The measurement's physical function h (one value per component), from the model
/// environment plus the measurement's inputs and its own definitions, by the AST evaluator.
pub fn measurement_values(
    m: &nav_model::MeasurementInfo,
    env: &HashMap<String, Value>,
    inputs: &[(String, Value)],
) -> Result<Vec<f64>, String> {
    let mut env = env.clone();
    for (name, v) in inputs {
        env.insert(name.clone(), *v);
    }
    for d in &m.definitions {
        let v = d
            .expr
            .eval(&lookup(&env))
            .map_err(|e| format!("{}: {}: {e}", m.name, d.name))?;
        env.insert(d.name.clone(), v);
    }
    m.h.iter()
        .map(|e| match e.eval(&lookup(&env)) {
            Ok(Value::Scalar(s)) => Ok(s),
            Ok(other) => Err(format!("{}: h is not a scalar: {other:?}", m.name)),
            Err(err) => Err(format!("{}: {err}", m.name)),
        })
        .collect()
}

/// The referenced position of slot `k` (1-based) of slot block `bi` from the block's
/// `init.position`, with the slot's own names bound unsuffixed, the first-sight inputs and the
/// init definitions, by the AST evaluator.
pub fn init_position(
    model: &Model,
    bi: usize,
    k: u32,
    env: &HashMap<String, Value>,
    sight: FirstSight,
) -> Result<[f64; 3], String> {
    let b = &model.slots[bi];
    let init = b.init.as_ref().ok_or("the block has no initialisation")?;
    let mut env = env.clone();
    let suffix = format!("_{k}");
    for g in model
        .groups
        .iter()
        .filter(|g| g.block == b.block && g.slot == Some(k))
    {
        let base = g.name.strip_suffix(&suffix).unwrap_or(&g.name).to_string();
        if let Some(v) = env.get(&g.name).copied() {
            env.insert(base, v);
        }
        for &i in &g.states {
            let s = &model.states[i];
            let base = s.name.strip_suffix(&suffix).unwrap_or(&s.name).to_string();
            if let Some(v) = env.get(&s.name).copied() {
                env.insert(base, v);
            }
        }
    }
    for i in &init.inputs {
        let Some(&(_, v)) = sight.inputs().iter().find(|(name, _)| *name == i.name) else {
            return Err(format!("the fixture does not know init input `{}`", i.name));
        };
        env.insert(i.name.clone(), Value::Scalar(v));
    }
    for d in &init.definitions {
        let v = d
            .expr
            .eval(&lookup(&env))
            .map_err(|e| format!("init {}: {e}", d.name))?;
        env.insert(d.name.clone(), v);
    }
    let position = init.position.eval(&lookup(&env));
    match position {
        Ok(Value::Vector(p)) => Ok(p),
        Ok(other) => Err(format!("init position is not a vector: {other:?}")),
        Err(e) => Err(format!("init position: {e}")),
    }
}

// ---- graph evaluation by variable name ------------------------------------------------------

/// Graph-variable values by name (`lat`, `v_n.0`, `C_bn.1.2`, `r_sat.0`, `u`, `x3`, `w:w_a.1`,
/// ...), following the naming of `docs/filter-ir.md`.
#[derive(Clone, Debug, Default)]
pub struct VarValues(pub HashMap<String, f64>);

impl VarValues {
    /// Adds a named value's components under the IR's component names.
    pub fn insert_value(&mut self, name: &str, v: &Value) {
        match v {
            Value::Scalar(s) => {
                self.0.insert(name.to_string(), *s);
            }
            Value::Vector(a) => {
                for (k, x) in a.iter().enumerate() {
                    self.0.insert(format!("{name}.{k}"), *x);
                }
            }
            Value::Matrix(m) => {
                for (r, row) in m.iter().enumerate() {
                    for (c, x) in row.iter().enumerate() {
                        self.0.insert(format!("{name}.{r}.{c}"), *x);
                    }
                }
            }
        }
    }

    /// Values at zero error for every model input, state and noise, plus the given extras.
    pub fn at_zero_error(model: &Model, op: &OperatingPoint) -> Self {
        let mut vals = VarValues::default();
        for (name, v) in &op.inputs {
            vals.insert_value(name, v);
        }
        for i in 0..model.n_states() {
            vals.0.insert(format!("x{i}"), 0.0);
        }
        for (var, _, _) in noise_names(model) {
            vals.0.insert(var, 0.0);
        }
        vals
    }

    /// Evaluates graph nodes of `d`; every variable they read must have a value.
    pub fn eval(&self, d: &Derivation, roots: &[NodeId]) -> Vec<f64> {
        let env = FnEnv(|var| self.0.get(d.graph.var_name(var)).copied());
        d.graph
            .eval_many(roots, &env)
            .unwrap_or_else(|e| panic!("graph evaluation: {e}"))
    }

    /// Evaluates a matrix of graph nodes.
    pub fn eval_matrix(&self, d: &Derivation, m: &[Vec<NodeId>]) -> Vec<Vec<f64>> {
        let flat: Vec<NodeId> = m.iter().flatten().copied().collect();
        let vals = self.eval(d, &flat);
        let cols = m.first().map_or(0, |r| r.len());
        vals.chunks(cols.max(1))
            .map(|c| c.to_vec())
            .take(m.len())
            .collect()
    }
}

/// Central difference with one Richardson extrapolation step:
/// (4 D(h/2) - D(h)) / 3, error O(h^4); `f` returns a vector, the result is one derivative per
/// component, and beside it the largest |f| seen for that component (for the rounding floor).
pub fn richardson(f: &mut dyn FnMut(f64) -> Vec<f64>, h: f64) -> (Vec<f64>, Vec<f64>) {
    let (p1, m1, p2, m2) = (f(h), f(-h), f(h / 2.0), f(-h / 2.0));
    (0..p1.len())
        .map(|k| {
            let biggest = p1[k]
                .abs()
                .max(m1[k].abs())
                .max(p2[k].abs())
                .max(m2[k].abs());
            let d1 = (p1[k] - m1[k]) / (2.0 * h);
            let d2 = (p2[k] - m2[k]) / h;
            ((4.0 * d2 - d1) / 3.0, biggest)
        })
        .unzip()
}
