//! Build script of the end-to-end tests: generates the filters the tests and benchmarks drive,
//! through `nav_codegen::Builder` (which also proves the Builder works from a build.rs).
//!
//! Generated, one `filter.rs` per subdirectory of `OUT_DIR`:
//! - `tactical_host` (f64, unrolled), `tactical_host_compact` (f64, compact form) and
//!   `tactical_cortex_m4f` (f32, compact form): models/tactical.ron as shipped, 8 landmark
//!   slots, 45 states;
//! - `navigation_host`, `mems_host` (f64, compact form: target `host-compact`) and
//!   `navigation_cortex_m4f`, `mems_cortex_m4f` (f32, compact form): models/navigation.ron and
//!   models/mems.ron as shipped (45 states). Only tactical gets the unrolled host crate (about
//!   3.6 MB of straight-line code and a minute of release compile on 2 cores); the compact
//!   form is proven equal to it by tests/equivalence_compact.rs.

use std::path::{Path, PathBuf};

fn main() {
    if let Err(message) = run() {
        // A build script reports failure by exiting non-zero; the message says why.
        eprintln!("error: {message}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let manifest = PathBuf::from(env_var("CARGO_MANIFEST_DIR")?);
    let out = PathBuf::from(env_var("OUT_DIR")?);
    let models = manifest.join("..").join("models");
    println!("cargo:rerun-if-changed=build.rs");

    for target in ["host", "host-compact", "cortex-m4f"] {
        generate(&models.join("tactical.ron"), target, &out, "tactical")?;
    }
    // navigation and mems: the f64 side in the compact form (proven equal to the unrolled
    // one by equivalence_compact.rs), so that CI compiles one unrolled 45-state crate, not three.
    for class in ["navigation", "mems"] {
        let model = models.join(format!("{class}.ron"));
        generate_as(&model, "host-compact", &out, &format!("{class}_host"))?;
        generate(&model, "cortex-m4f", &out, class)?;
    }
    Ok(())
}

fn env_var(name: &str) -> Result<String, String> {
    std::env::var(name).map_err(|_| format!("{name} is not set"))
}

/// Generates `<out>/<prefix>_<target>/filter.rs` from `model` for `target`.
fn generate(model: &Path, target: &str, out: &Path, prefix: &str) -> Result<(), String> {
    generate_as(
        model,
        target,
        out,
        &format!("{prefix}_{}", target.replace('-', "_")),
    )
}

/// Generates `<out>/<name>/filter.rs` from `model` for `target`.
fn generate_as(model: &Path, target: &str, out: &Path, name: &str) -> Result<(), String> {
    let dir = out.join(name);
    nav_codegen::Builder::new()
        .model(model)
        .target(target)
        .out_dir(&dir)
        .generate()
        .map(|_| ())
        .map_err(|e| format!("{} for {target}: {e}", model.display()))
}
