//! Generates the filters the simulator drives: the three shipped class profiles
//! (models/navigation.ron, tactical.ron, mems.ron) for the `host-compact` target (f64, the
//! compact form: proven equal to the unrolled one and to the dense EKF, and seconds to compile
//! instead of minutes), through `nav_codegen::Builder`, into `$OUT_DIR/<class>/filter.rs`.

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
    for class in ["navigation", "tactical", "mems"] {
        nav_codegen::Builder::new()
            .model(models.join(format!("{class}.ron")))
            .target("host-compact")
            .out_dir(out.join(class))
            .generate()
            .map_err(|e| format!("models/{class}.ron for host-compact: {e}"))?;
    }
    Ok(())
}
