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
        let path = models.join(format!("{class}.ron"));
        nav_codegen::Builder::new()
            .model(&path)
            .target("host-compact")
            .out_dir(out.join(class))
            .generate()
            .map_err(|e| format!("models/{class}.ron for host-compact: {e}"))?;
        // The fingerprint of the model the filter came from: `navsynth simulate` refuses a
        // model file that says something else (an edit without a rebuild).
        let model = nav_model::load_model(&path)
            .map_err(|e| format!("models/{class}.ron: {}", e.render(false)))?;
        std::fs::write(
            out.join(class).join("fingerprint.rs"),
            format!(
                "/// Fingerprint (`nav_model::Model::fingerprint`) of the model this filter was generated from.\npub const MODEL_FINGERPRINT: u64 = {:#018x};\n",
                model.fingerprint()
            ),
        )
        .map_err(|e| format!("writing the fingerprint of {class}: {e}"))?;
    }
    Ok(())
}
