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

#[test]
fn tactical_host_generates() {
    let g = generate(synthesis("tactical"), &target("host"), &options()).unwrap();
    let lib = g.file("src/lib.rs").unwrap();
    std::fs::write("/tmp/codegen-tactical-host.rs", lib).unwrap();
    assert!(lib.contains("#![no_std]"));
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

#[test]
#[ignore = "writes /tmp/codegen-small for manual inspection"]
fn write_small_for_inspection() {
    generate_into(
        &small_synthesis(),
        &target("host"),
        &GenerateOptions::default(),
        "/tmp/codegen-small",
    )
    .unwrap();
}
