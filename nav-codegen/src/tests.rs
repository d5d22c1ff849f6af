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
