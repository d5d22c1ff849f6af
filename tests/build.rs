//! Build script of the end-to-end tests: generates the filters the tests and benchmarks drive,
//! through `nav_codegen::Builder` (which also proves the Builder works from a build.rs).
//!
//! Generated, one `filter.rs` per subdirectory of `OUT_DIR`:
//! - `tactical_host` (f64, unrolled), `tactical_host_compact` (f64, compact form) and
//!   `tactical_cortex_m4f` (f32, compact form): models/tactical.ron as shipped, 8 landmark
//!   slots, 45 states;
//! - `navigation_host`, `navigation_cortex_m4f`, `mems_host`, `mems_cortex_m4f`: the
//!   navigation and mems models with their landmark block repeated 2 times instead of 8
//!   (27 states). Why: each unrolled 45-state host crate is ~3.6 MB of straight-line code and
//!   about a minute of release compile on 2 cores; more of them would blow this crate's build
//!   budget.
//!   The f32-vs-f64 test is about the numerical behaviour of each INS class's noise figures,
//!   which the number of identical landmark slots does not change.

use std::fs;
use std::path::{Path, PathBuf};

/// Landmark slots kept in the reduced navigation and mems models.
const REDUCED_SLOTS: u32 = 2;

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
    for class in ["navigation", "mems"] {
        let reduced = reduced_model(&models, class, &out)?;
        // Rerun when the shipped model changes (the reduced copy is derived from it).
        println!(
            "cargo:rerun-if-changed={}",
            models.join(format!("{class}.ron")).display()
        );
        for target in ["host", "cortex-m4f"] {
            generate(&reduced, target, &out, class)?;
        }
    }
    Ok(())
}

fn env_var(name: &str) -> Result<String, String> {
    std::env::var(name).map_err(|_| format!("{name} is not set"))
}

/// Generates `<out>/<prefix>_<target>/filter.rs` from `model` for `target`.
fn generate(model: &Path, target: &str, out: &Path, prefix: &str) -> Result<(), String> {
    let dir = out.join(format!("{prefix}_{}", target.replace('-', "_")));
    nav_codegen::Builder::new()
        .model(model)
        .target(target)
        .out_dir(&dir)
        .generate()
        .map(|_| ())
        .map_err(|e| format!("{} for {target}: {e}", model.display()))
}

/// Writes `<out>/models/<class>.ron`: the shipped model with its landmark block repeated
/// [`REDUCED_SLOTS`] times, include paths made absolute so the copy resolves the shipped
/// blocks.
fn reduced_model(models: &Path, class: &str, out: &Path) -> Result<PathBuf, String> {
    let source = models.join(format!("{class}.ron"));
    let text = fs::read_to_string(&source).map_err(|e| format!("{}: {e}", source.display()))?;
    let slots_from = "Include(file: \"blocks/landmarks.ron\", repeat: 8)";
    if !text.contains(slots_from) {
        return Err(format!(
            "{} no longer includes `{slots_from}`; update build.rs",
            source.display()
        ));
    }
    let blocks = models.join("blocks");
    let blocks = blocks.display().to_string().replace('\\', "/");
    let reduced = text
        .replace(
            slots_from,
            &format!("Include(file: \"blocks/landmarks.ron\", repeat: {REDUCED_SLOTS})"),
        )
        .replace("file: \"blocks/", &format!("file: \"{blocks}/"));
    let dir = out.join("models");
    fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let path = dir.join(format!("{class}.ron"));
    fs::write(&path, reduced).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path)
}
