//! Generates the filters the replay runs: models/static-gnss.ron (static receiver) and
//! models/gnss-pv.ron (moving receiver, position-velocity) for `host-compact` (f64, the
//! reference run) and for `cortex-m4f` (f32, the firmware's arithmetic run on the host), through
//! `nav_codegen::Builder`, into `$OUT_DIR/<model>-<target>/filter.rs`; and models/euroc-mav.ron
//! (the EuRoC MAV's visual-inertial filter) for the same two targets.

use std::path::PathBuf;

fn main() {
    if let Err(message) = run() {
        eprintln!("error: {message}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").map_err(|e| e.to_string())?);
    let out = PathBuf::from(std::env::var("OUT_DIR").map_err(|e| e.to_string())?);
    let models = manifest.join("..").join("models");
    println!("cargo:rerun-if-changed=build.rs");
    for model in ["static-gnss", "gnss-pv", "euroc-mav"] {
        for target in ["host-compact", "cortex-m4f"] {
            nav_codegen::Builder::new()
                .model(models.join(format!("{model}.ron")))
                .target(target)
                .out_dir(out.join(format!("{model}-{target}")))
                .generate()
                .map_err(|e| format!("models/{model}.ron for {target}: {e}"))?;
        }
    }
    Ok(())
}
