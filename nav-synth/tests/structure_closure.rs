#![allow(clippy::needless_range_loop)]

//! The structural pattern of P is closed and not trivially full: a model with a decoupled
//! subsystem keeps its cross-covariances structurally zero, and a dense EKF run on the same
//! model keeps exactly those entries at 0.0.

use nav_synth::graph::FnEnv;

const BLOCK: &str = r#"
Block(
    name: "toy",
    parameters: [Parameter(name: "q", value: 0.1), Parameter(name: "s0", value: 1.0)],
    states: [
        State(name: "a", unit: "m/s", sigma: "s0", noise: RandomWalk(density: "q")),
        State(name: "c", unit: "m", sigma: "s0", dynamics: "a"),
        State(name: "b", unit: "1", sigma: "s0", noise: GaussMarkov(sigma: "s0", tau: "10")),
    ],
    measurements: [
        Measurement(name: "pos", h: ["c"], sigma: ["0.5"]),
        Measurement(name: "bias", h: ["b + 0.1 * b^2"], sigma: ["0.2"]),
    ],
)
"#;

const MODEL: &str = r#"Model(name: "toy", includes: [Include(file: "toy.ron")], filter: (rate_hz: 10.0, discretisation: SecondOrder))"#;

#[test]
fn decoupled_subsystem_stays_structurally_zero() {
    let dir = tempfile_dir();
    std::fs::write(dir.join("toy.ron"), BLOCK).unwrap();
    let model = nav_model::load_model_str("model.ron", &dir.join("model.ron"), MODEL)
        .unwrap_or_else(|d| panic!("{}", d.render_plain()));
    let s = nav_synth::synthesize(&model, &nav_synth::SynthOptions::default()).unwrap();
    let (a, c, b) = (0, 1, 2);
    let p = &s.structure.p;
    assert!(
        p.get(a, c) && p.get(c, a),
        "a and c are coupled through the dynamics"
    );
    assert!(!p.get(a, b) && !p.get(c, b), "b is decoupled:\n{p}");
    assert_eq!(p.nnz_upper(), 4);
    // No program reads or writes the structurally zero entries.
    for f in &s.functions {
        for name in f
            .program
            .inputs
            .iter()
            .map(|i| i.name.as_str())
            .chain(f.program.outputs.iter().map(|o| o.name.as_str()))
        {
            assert!(
                !name.ends_with("P0_2") && !name.ends_with("P1_2"),
                "{} touches {name}",
                f.name
            );
        }
    }
    // A dense EKF on the same numbers keeps them exactly zero.
    let d = nav_synth::derive::derive(&model, &nav_synth::SynthOptions::default()).unwrap();
    let env = FnEnv(|_| Some(0.0));
    let f: Vec<Vec<f64>> =
        d.f.iter()
            .map(|r| r.iter().map(|&e| d.graph.eval(e, &env).unwrap()).collect())
            .collect();
    let dt = 0.1;
    let n = 3;
    let mut phi = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..n {
            let f2: f64 = (0..n).map(|k| f[i][k] * f[k][j]).sum();
            phi[i][j] = f64::from(u8::from(i == j)) + f[i][j] * dt + f2 * dt * dt / 2.0;
        }
    }
    let mut pm = vec![vec![0.0; n]; n];
    for (i, row) in pm.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for step in 0..200 {
        // P = Phi P Phi^T + diag noise on a and b
        let mut t = vec![vec![0.0; n]; n];
        for i in 0..n {
            for j in 0..n {
                t[i][j] = (0..n).map(|k| phi[i][k] * pm[k][j]).sum();
            }
        }
        for i in 0..n {
            for j in 0..n {
                pm[i][j] = (0..n).map(|k| t[i][k] * phi[j][k]).sum();
            }
        }
        pm[a][a] += 0.01 * dt;
        pm[b][b] += 0.02 * dt;
        // Alternate the two measurements (rows of H from the derivation).
        let mi = step % 2;
        let h: Vec<f64> = d.measurements[mi].h[0]
            .iter()
            .map(|&e| d.graph.eval(e, &env).unwrap())
            .collect();
        let ph: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| pm[i][j] * h[j]).sum())
            .collect();
        let sv: f64 = (0..n).map(|i| h[i] * ph[i]).sum::<f64>() + d.measurements[mi].r[0];
        for i in 0..n {
            for j in 0..n {
                pm[i][j] -= ph[i] * ph[j] / sv;
            }
        }
        for i in 0..n {
            for j in 0..n {
                if !p.get(i, j) {
                    assert_eq!(pm[i][j], 0.0, "P[{i}][{j}] became nonzero at step {step}");
                }
            }
        }
    }
}

fn tempfile_dir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("navsynth-closure-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
