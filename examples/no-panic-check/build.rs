//! Build script: generates the navigation filter into `$OUT_DIR/filter.rs` with
//! `nav_codegen::Builder` (the way firmware would), and links with cortex-m-rt's `link.x`.
//!
//! Which filter: the model is `../../models/tactical.ron` unless `NAVSYNTH_MODEL` names
//! another file; the target profile follows the Rust target (`thumbv7em-none-eabihf` ->
//! `cortex-m7`, `thumbv7m-none-eabi` -> `cortex-m3`, `thumbv6m-none-eabi` -> `cortex-m0`)
//! unless `NAVSYNTH_TARGET` names one.

use std::env;
use std::path::PathBuf;
use std::process::ExitCode;

/// The navsynth target profile that matches a Rust target triple, if there is one.
fn profile_for(rust_target: &str) -> Option<&'static str> {
    match rust_target {
        "thumbv7em-none-eabihf" => Some("cortex-m7"),
        "thumbv7m-none-eabi" => Some("cortex-m3"),
        "thumbv6m-none-eabi" => Some("cortex-m0"),
        _ => None,
    }
}

fn main() -> ExitCode {
    println!("cargo:rerun-if-env-changed=NAVSYNTH_MODEL");
    println!("cargo:rerun-if-env-changed=NAVSYNTH_TARGET");
    println!("cargo:rerun-if-changed=memory.x");
    let manifest = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let model = env::var_os("NAVSYNTH_MODEL")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest.join("../../models/tactical.ron"));
    let rust_target = env::var("TARGET").unwrap_or_default();
    let profile = match env::var("NAVSYNTH_TARGET") {
        Ok(name) => name,
        Err(_) => match profile_for(&rust_target) {
            Some(name) => name.to_owned(),
            None => {
                eprintln!(
                    "no-panic-check is a Cortex-M binary: build it with --target \
                     thumbv7em-none-eabihf, thumbv7m-none-eabi or thumbv6m-none-eabi \
                     (got `{rust_target}`), or set NAVSYNTH_TARGET"
                );
                return ExitCode::FAILURE;
            }
        },
    };
    if let Err(e) = nav_codegen::Builder::new()
        .model(&model)
        .target(profile.as_str())
        .generate()
    {
        eprintln!(
            "generating the filter from {} failed:\n{e}",
            model.display()
        );
        return ExitCode::FAILURE;
    }
    // cortex-m-rt's link.x INCLUDEs memory.x, found on the linker search path.
    println!("cargo:rustc-link-search={}", manifest.display());
    println!("cargo:rustc-link-arg-bins=-Tlink.x");
    ExitCode::SUCCESS
}
