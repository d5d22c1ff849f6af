//! Build script: generates the filter for the firmware's target profile into
//! `$OUT_DIR/filter.rs` with `nav_codegen::Builder` (the way a firmware author would), and
//! links with cortex-m-rt's `link.x` (which includes `memory.x`).
//!
//! Profile: the cargo feature `cortex-m7`, `cortex-m4f` or `cortex-m0` (exactly one). Model:
//! `../../models/tactical.ron` unless `NAVSYNTH_MODEL` names another file (the Cortex-M0
//! measurements use tactical variants with fewer landmark slots).

use std::env;
use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    println!("cargo:rerun-if-env-changed=NAVSYNTH_MODEL");
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
    let manifest = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let profiles: Vec<&str> = ["cortex-m7", "cortex-m4f", "cortex-m0"]
        .into_iter()
        .filter(|p| {
            let var = format!("CARGO_FEATURE_{}", p.replace('-', "_").to_uppercase());
            env::var_os(var).is_some()
        })
        .collect();
    let [profile] = profiles[..] else {
        eprintln!(
            "navsynth-firmware: enable exactly one of the features cortex-m7, cortex-m4f, \
             cortex-m0 (got {profiles:?}), e.g. `cargo build --release --target \
             thumbv7em-none-eabihf --features cortex-m7`"
        );
        return ExitCode::FAILURE;
    };
    let model = env::var_os("NAVSYNTH_MODEL")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest.join("../../models/tactical.ron"));
    if let Err(e) = nav_codegen::Builder::new()
        .model(&model)
        .target(profile)
        .generate()
    {
        eprintln!(
            "generating the filter from {} for {profile} failed:\n{e}",
            model.display()
        );
        return ExitCode::FAILURE;
    }
    println!("cargo:rustc-env=NAVSYNTH_PROFILE={profile}");
    let name = model.file_stem().map(|s| s.to_string_lossy().into_owned());
    println!(
        "cargo:rustc-env=NAVSYNTH_MODEL_NAME={}",
        name.unwrap_or_default()
    );
    println!("cargo:rustc-link-search={}", manifest.display());
    println!("cargo:rustc-link-arg-bins=-Tlink.x");
    ExitCode::SUCCESS
}
