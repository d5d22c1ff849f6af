//! Tests of whole-crate generation on the shipped models: snapshots, determinism, bad input,
//! and building the generated crate with cargo.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use super::*;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Synthesis of a shipped model, computed once per test binary.
fn synthesis(model: &str) -> &'static Synthesis {
    static CACHE: OnceLock<std::sync::Mutex<Vec<(String, &'static Synthesis)>>> = OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    let mut cache = cache.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, s)) = cache.iter().find(|(m, _)| m == model) {
        return s;
    }
    let loaded = nav_model::load_model(workspace().join("models").join(format!("{model}.ron")))
        .unwrap_or_else(|e| panic!("{model}: {e}"));
    let s = nav_synth::synthesize(&loaded, &nav_synth::SynthOptions::default())
        .unwrap_or_else(|e| panic!("{model}: {e}"));
    let s: &'static Synthesis = Box::leak(Box::new(s));
    cache.push((model.to_owned(), s));
    s
}

fn target(name: &str) -> Target {
    nav_model::find_target(name).unwrap()
}

fn options() -> GenerateOptions {
    GenerateOptions {
        runtime: RuntimeDependency::Path(PathBuf::from("../nav-runtime")),
        ..GenerateOptions::default()
    }
}

/// Snapshots of the generated lib.rs for every shipped model and the three reference
/// targets; review changes with `cargo insta review`.
#[test]
fn snapshots_of_every_shipped_model_and_target() {
    for model in ["tactical", "navigation", "mems"] {
        for target_name in ["host", "cortex-m7", "cortex-m0"] {
            let g = generate(synthesis(model), &target(target_name), &options()).unwrap();
            let lib = g.file("src/lib.rs").unwrap();
            assert!(lib.starts_with("//! # Error-state Kalman filter"));
            for attr in [
                "#![no_std]",
                "#![forbid(unsafe_code)]",
                "#![deny(missing_docs)]",
            ] {
                assert!(lib.contains(attr), "{model}/{target_name}: {attr}");
            }
            let real = if target_name == "host" { "f64" } else { "f32" };
            assert!(lib.contains(&format!("pub type Real = {real};")));
            // The module form has no inner attributes or inner docs.
            let module = g.file("filter.rs").unwrap();
            assert!(!module.contains("#!") && !module.contains("//!"));
            insta::assert_snapshot!(format!("{model}-{target_name}"), lib);
        }
    }
}

#[test]
fn fma_follows_the_target_and_the_option() {
    let s = small_synthesis();
    // By default nothing is fused (libm's fmaf is software on ARM); `Target` follows the profile.
    let by_target = GenerateOptions {
        fma: FmaMode::Target,
        ..options()
    };
    assert!(!generate(&s, &target("cortex-m7"), &options())
        .unwrap()
        .file("src/lib.rs")
        .unwrap()
        .contains("fmaf("));
    let m7 = generate(&s, &target("cortex-m7"), &by_target).unwrap();
    let m0 = generate(&s, &target("cortex-m0"), &by_target).unwrap();
    assert!(m7.file("src/lib.rs").unwrap().contains("libm::fmaf("));
    assert!(!m0.file("src/lib.rs").unwrap().contains("libm::fmaf("));
    let off = GenerateOptions {
        fma: FmaMode::Off,
        ..options()
    };
    let m7_off = generate(&s, &target("cortex-m7"), &off).unwrap();
    assert!(!m7_off.file("src/lib.rs").unwrap().contains("fmaf("));
    // Fusion only merges operations: fewer emitted, none lost.
    let ops = |g: &GeneratedCrate| {
        g.stats
            .functions
            .iter()
            .map(|f| (f.1, f.2))
            .collect::<Vec<_>>()
    };
    for ((fused_ops, fused), (plain_ops, none)) in ops(&m7).into_iter().zip(ops(&m7_off)) {
        assert_eq!(none, 0);
        assert_eq!(fused_ops + fused, plain_ops);
    }
}

#[test]
fn bad_programs_are_errors_not_panics() {
    let good = small_synthesis();
    let host = target("host");
    let mut s = good.clone();
    s.functions[0].program.inputs[0].name = "bogus.7".into();
    let err = generate(&s, &host, &options()).unwrap_err();
    assert!(
        matches!(err, CodegenError::UnknownInput { .. }) || err.to_string().contains("bogus"),
        "{err}"
    );
    let mut s = good.clone();
    let update = s
        .functions
        .iter_mut()
        .find(|f| matches!(f.kind, nav_synth::FunctionKind::Update { .. }))
        .unwrap();
    update.program.outputs.retain(|o| o.name != "nis");
    let err = generate(&s, &host, &options()).unwrap_err();
    assert!(matches!(err, CodegenError::MissingOutput { .. }), "{err}");
    let mut s = good.clone();
    s.functions[0].program.outputs[0].name = "gain.0".into();
    assert!(matches!(
        generate(&s, &host, &options()),
        Err(CodegenError::UnknownOutput { .. })
    ));
    let mut s = good.clone();
    s.functions
        .retain(|f| f.kind != nav_synth::FunctionKind::Predict);
    assert!(matches!(
        generate(&s, &host, &options()),
        Err(CodegenError::MissingFunction { .. })
    ));
    let mut s = good;
    s.structure.p = nav_synth::structure::Pattern::identity(s.n);
    let err = generate(&s, &host, &options()).unwrap_err();
    assert!(matches!(err, CodegenError::OutsidePattern { .. }), "{err}");
}

#[test]
fn bad_files_give_their_diagnostics() {
    let model = workspace().join("models/tactical.ron");
    let err = generate_from_files(&model, "cortex-m8", &options()).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("unknown target `cortex-m8`") && text.contains("cortex-m7"),
        "{text}"
    );
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("broken.ron");
    std::fs::write(
        &broken,
        "Model(name: \"x\", includes: [Include(file: \"nope.ron\")])",
    )
    .unwrap();
    let err = generate_from_files(&broken, "host", &options()).unwrap_err();
    assert!(matches!(err, CodegenError::Model(_)), "{err}");
    assert!(err.to_string().contains("nope.ron"), "{err}");
}

/// A small model (tactical with one landmark slot) loaded from text, for the slow tests.
fn small_synthesis() -> Synthesis {
    let path = workspace().join("models/tactical.ron");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("repeat: 8", "repeat: 1");
    let model = nav_model::load_model_str("tactical-1.ron", &path, &text).unwrap();
    assert_eq!(model.n_states(), 24);
    nav_synth::synthesize(&model, &nav_synth::SynthOptions::default()).unwrap()
}

#[test]
fn generation_is_deterministic() {
    let a = generate(&small_synthesis(), &target("cortex-m7"), &options()).unwrap();
    let b = generate(&small_synthesis(), &target("cortex-m7"), &options()).unwrap();
    assert_eq!(a, b);
}

#[test]
fn generated_crate_builds_and_is_clippy_clean() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("filter");
    let options = GenerateOptions::default();
    let generated = generate_into(&small_synthesis(), &target("host"), &options, &out).unwrap();
    let toml = generated.file("Cargo.toml").unwrap();
    assert!(
        toml.contains("path = \"") && !toml.contains(&dir.path().display().to_string()),
        "runtime path is relative: {toml}"
    );
    let target_dir = dir.path().join("target");
    for args in [
        &["build", "--quiet"][..],
        &["clippy", "--quiet", "--", "-D", "warnings"][..],
    ] {
        let output = std::process::Command::new(env!("CARGO"))
            .args(args)
            .current_dir(&out)
            .env("CARGO_TARGET_DIR", &target_dir)
            .env_remove("RUSTFLAGS")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(output.status.success(), "cargo {args:?} failed:\n{stderr}");
        assert!(
            !stderr.contains("warning"),
            "cargo {args:?} warned:\n{stderr}"
        );
    }
}

/// The generated filter implements nav-runtime's `LandmarkFilter` and carries the model's
/// integrity settings: a one-slot crate is generated, an integration test
/// (`src/testdata/landmark_trait.rs`) is added to it, and `cargo test` runs it there. The
/// test drives the filter through the trait and the runtime's landmark manager and checks
/// the map-building covariance against finite differences of the runtime's own reference.
#[test]
fn generated_filter_is_a_landmark_filter_the_manager_can_drive() {
    let mut synthesis = small_synthesis();
    // Non-default integrity settings, so the test sees the model's values, not the defaults.
    synthesis.model.integrity.horizontal_alert_limit_m = 25.0;
    synthesis.model.integrity.landmark_window = 7;
    let model = &synthesis.model;
    let parameter = |name: &str| {
        model
            .parameter(name)
            .unwrap_or_else(|| panic!("the model has no parameter `{name}`"))
    };
    let constants = format!(
        "const SIGMA_IMAGE: f64 = {:?};\nconst SIGMA_TERRAIN: f64 = {:?};\nconst ALERT_LIMIT_M: f64 = {:?};\nconst LANDMARK_WINDOW: u32 = {};\nconst GROUND_SIGMA_M: f64 = {:?};\n\n",
        parameter("sigma_px") / parameter("focal_px"),
        parameter("sigma_terrain"),
        model.integrity.horizontal_alert_limit_m,
        model.integrity.landmark_window,
        model.integrity.landmark_ground_sigma_m,
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("filter");
    let options = GenerateOptions {
        crate_name: Some("generated-filter".into()),
        ..GenerateOptions::default()
    };
    let generated = generate_into(&synthesis, &target("host"), &options, &out).unwrap();
    let lib = generated.file("src/lib.rs").unwrap();
    assert!(lib.contains("impl LandmarkFilter for Filter"), "no impl");
    assert!(
        lib.contains("Implements: ErrorStateFilter, InsErrorFilter, GnssFilter, LandmarkFilter.")
    );
    std::fs::create_dir_all(out.join("tests")).unwrap();
    let test = format!("{constants}{}", include_str!("testdata/landmark_trait.rs"));
    std::fs::write(out.join("tests/landmark_trait.rs"), test).unwrap();
    let output = std::process::Command::new(env!("CARGO"))
        .args(["test", "--quiet"])
        .current_dir(&out)
        .env("CARGO_TARGET_DIR", dir.path().join("target"))
        .env_remove("RUSTFLAGS")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "cargo test failed:\n{stdout}\n{stderr}"
    );
    // All three tests ran (a filter or a typo must not make it pass vacuously).
    assert!(stdout.contains("3 passed"), "{stdout}");
}

/// The integrity constant carries the model's values, with the target's float type not
/// leaking into it (thresholds are f64 everywhere); a value no literal can hold is an error.
#[test]
fn integrity_constant_mirrors_the_model_settings() {
    let mut s = small_synthesis();
    s.model.integrity.gnss_false_alarm = 2.5e-6;
    s.model.integrity.gnss_min_satellites = 6;
    let g = generate(&s, &target("cortex-m0"), &options()).unwrap();
    let lib = g.file("src/lib.rs").unwrap();
    let start = lib.find("pub const INTEGRITY").expect("INTEGRITY emitted");
    let item = &lib[start..start + lib[start..].find("};").unwrap()];
    assert!(item.contains("gnss_false_alarm: 2.5e-6_f64"), "{item}");
    assert!(item.contains("gnss_min_satellites: 6,"), "{item}");
    assert!(item.contains("landmark_false_alarm: 0.001_f64"), "{item}");
    s.model.integrity.horizontal_alert_limit_m = f64::NAN;
    assert!(matches!(
        generate(&s, &target("host"), &options()),
        Err(CodegenError::ConstantOutOfRange { .. })
    ));
}

/// The compact form groups the updates outside landmark slots over the states they depend
/// on: the GNSS measurements' six for tactical.ron (x1, x2, x3, x4, d_clk, d_clkd), none for
/// a target that holds fewer downdates than that or a receiver model whose measurements span
/// all its states.
#[test]
fn compact_form_groups_the_measurements_outside_slots() {
    let g = generate(synthesis("tactical"), &target("cortex-m7"), &options()).unwrap();
    let lib = g.file("src/lib.rs").unwrap();
    assert!(lib.contains("pub const N_GROUPED: usize = 6;"));
    assert!(lib.contains("pub const GROUPED_STATES: [u16; N_GROUPED] = [0, 1, 2, 3, 19, 20];"));
    assert_eq!(
        lib.matches("packed::gated_update_grouped(").count(),
        4,
        "pr and rate, z and innovation forms"
    );
    let readme = g.file("README.md").unwrap();
    assert!(
        readme.contains("block of 6 grouped states: 1433 + 8 columns of scratch: 1440 + 2 sine and cosine memos: 48)"),
        "{readme}"
    );
    // The Cortex-M0 holds 4 downdates, fewer than the 6 states: no grouping.
    let m0 = generate(synthesis("tactical"), &target("cortex-m0"), &options()).unwrap();
    assert!(m0
        .file("src/lib.rs")
        .unwrap()
        .contains("pub const N_GROUPED: usize = 0;"));
    let receiver = generate(synthesis("gnss-pv"), &target("cortex-m7"), &options()).unwrap();
    let lib = receiver.file("src/lib.rs").unwrap();
    assert!(lib.contains("pub const N_GROUPED: usize = 0;"));
    assert!(!lib.contains("packed::gated_update_grouped("));
}
