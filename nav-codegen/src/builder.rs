//! [`Builder`]: generate a filter from a firmware crate's `build.rs`, like prost-build, and
//! tell cargo which model files to watch.

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

use crate::{generate_from_files, CodegenError, GenerateOptions, GeneratedCrate};

/// Generates `filter.rs` from a model at build time.
///
/// ```no_run
/// // in build.rs's main:
/// nav_codegen::Builder::new()
///     .model("models/tactical.ron")
///     .target("cortex-m7")
///     .generate()
///     .unwrap_or_else(|e| panic!("{e}"));
/// ```
///
/// and in the firmware:
///
/// ```ignore
/// /// The navigation filter generated from models/tactical.ron.
/// pub mod filter {
///     include!(concat!(env!("OUT_DIR"), "/filter.rs"));
/// }
/// ```
///
/// `filter.rs` is the generated `lib.rs` without its crate-level attributes, so it can sit
/// inside a module; it needs `nav-runtime` (default features off) and `libm` as dependencies
/// of the including crate.
#[derive(Clone, Debug, Default)]
pub struct Builder {
    model: Option<PathBuf>,
    target: Option<String>,
    out_dir: Option<PathBuf>,
    options: GenerateOptions,
    print_rerun: bool,
}

impl Builder {
    /// A builder with no model, target `host`, out dir `$OUT_DIR`, and cargo rerun lines on.
    pub fn new() -> Self {
        Self {
            print_rerun: true,
            ..Self::default()
        }
    }

    /// The model file.
    pub fn model(mut self, path: impl AsRef<Path>) -> Self {
        self.model = Some(path.as_ref().to_path_buf());
        self
    }

    /// The target profile: a shipped name (`cortex-m7`) or a path to a target `.ron`.
    pub fn target(mut self, name: impl Into<String>) -> Self {
        self.target = Some(name.into());
        self
    }

    /// Where `filter.rs` goes (default: the `OUT_DIR` cargo gives build scripts).
    pub fn out_dir(mut self, dir: impl AsRef<Path>) -> Self {
        self.out_dir = Some(dir.as_ref().to_path_buf());
        self
    }

    /// Generation options.
    pub fn options(mut self, options: GenerateOptions) -> Self {
        self.options = options;
        self
    }

    /// Whether to print `cargo:rerun-if-changed` lines (on by default).
    pub fn emit_rerun_if_changed(mut self, on: bool) -> Self {
        self.print_rerun = on;
        self
    }

    /// The `cargo:rerun-if-changed` lines for the model, every file it includes, and a target
    /// given by path.
    pub fn rerun_lines(&self) -> Vec<String> {
        let mut files: Vec<PathBuf> = self.model.as_deref().map(model_files).unwrap_or_default();
        if let Some(t) = &self.target {
            if t.ends_with(".ron") {
                files.push(PathBuf::from(t));
            }
        }
        files
            .iter()
            .map(|f| format!("cargo:rerun-if-changed={}", f.display()))
            .collect()
    }

    /// Generates and writes `<out_dir>/filter.rs` (atomically: temp file, then rename);
    /// returns the whole generated crate.
    pub fn generate(&self) -> Result<GeneratedCrate, CodegenError> {
        if self.print_rerun {
            // Printed first, so cargo reruns after the user fixes a broken model.
            for line in self.rerun_lines() {
                println!("{line}");
            }
        }
        let model = self
            .model
            .as_deref()
            .ok_or_else(|| CodegenError::Internal {
                message: "Builder needs a model: call .model(path)".into(),
            })?;
        let target = self.target.as_deref().unwrap_or("host");
        let out_dir = match &self.out_dir {
            Some(d) => d.clone(),
            None => std::env::var_os("OUT_DIR")
                .map(PathBuf::from)
                .ok_or_else(|| CodegenError::Internal {
                    message: "OUT_DIR is not set (not in a build script?): call .out_dir(dir)"
                        .into(),
                })?,
        };
        let mut options = self.options.clone();
        if options.command.is_none() {
            options.command = Some(format!(
                "nav_codegen::Builder (model {}, target {target})",
                model.display()
            ));
        }
        let (_, _, generated) = generate_from_files(model, target, &options)?;
        let text = generated.file("filter.rs").unwrap_or_default();
        fs::create_dir_all(&out_dir).map_err(|source| CodegenError::Io {
            path: out_dir.clone(),
            source,
        })?;
        let final_path = out_dir.join("filter.rs");
        let staging = out_dir.join(format!(".filter.rs.navsynth-tmp-{}", std::process::id()));
        let write = fs::write(&staging, text).and_then(|()| fs::rename(&staging, &final_path));
        if let Err(source) = write {
            let _ = fs::remove_file(&staging);
            return Err(CodegenError::Io {
                path: final_path,
                source,
            });
        }
        Ok(generated)
    }
}

/// The model file and every block file it includes, transitively (each once, in discovery
/// order). Unreadable files are still listed (cargo then reruns when they appear); includes
/// are found by scanning for `file: "..."` outside comments.
pub fn model_files(model: &Path) -> Vec<PathBuf> {
    let mut seen = BTreeSet::new();
    let mut order = Vec::new();
    let mut queue = vec![model.to_path_buf()];
    while let Some(path) = queue.pop() {
        if !seen.insert(path.clone()) {
            continue;
        }
        order.push(path.clone());
        let Ok(text) = fs::read_to_string(&path) else {
            continue;
        };
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let mut found: Vec<PathBuf> = include_files(&text)
            .into_iter()
            .map(|f| dir.join(f))
            .collect();
        found.reverse(); // keep file order when popping
        queue.extend(found);
    }
    order
}

/// The `file: "..."` strings of a RON text, comments skipped.
fn include_files(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in text.lines() {
        // Strip a `//` comment that is not inside a string.
        let mut in_string = false;
        let mut code = String::new();
        let mut chars = line.chars().peekable();
        while let Some(c) = chars.next() {
            if c == '"' {
                in_string = !in_string;
            }
            if !in_string && c == '/' && chars.peek() == Some(&'/') {
                break;
            }
            code.push(c);
        }
        let mut rest = code.as_str();
        while let Some(at) = rest.find("file:") {
            rest = rest[at + 5..].trim_start();
            if let Some(body) = rest.strip_prefix('"') {
                if let Some(end) = body.find('"') {
                    out.push(body[..end].to_owned());
                    rest = &body[end + 1..];
                    continue;
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_includes_transitively_and_skips_comments() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        fs::create_dir_all(d.join("blocks")).unwrap();
        fs::write(
            d.join("m.ron"),
            "// Include(file: \"blocks/ignored.ron\")\nModel(includes: [Include(file: \"blocks/a.ron\"), Include(file: \"blocks/b.ron\", repeat: 2)])\n",
        )
        .unwrap();
        fs::write(
            d.join("blocks/a.ron"),
            "Block(includes: [Include(file: \"c.ron\")])",
        )
        .unwrap();
        fs::write(
            d.join("blocks/b.ron"),
            "Block(includes: [Include(file: \"c.ron\")])",
        )
        .unwrap();
        fs::write(d.join("blocks/c.ron"), "Block(name: \"c\")").unwrap();
        let files = model_files(&d.join("m.ron"));
        let names: Vec<String> = files
            .iter()
            .map(|f| f.strip_prefix(d).unwrap().display().to_string())
            .collect();
        assert_eq!(
            names,
            ["m.ron", "blocks/a.ron", "blocks/c.ron", "blocks/b.ron"]
        );
    }

    #[test]
    fn shipped_model_lists_its_blocks() {
        let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/tactical.ron");
        let lines = Builder::new()
            .model(&model)
            .target("cortex-m7")
            .rerun_lines();
        for block in [
            "ins-19.ron",
            "gnss-clock.ron",
            "landmarks.ron",
            "camera.ron",
        ] {
            assert!(
                lines.iter().any(|l| l.ends_with(block)),
                "{block} missing from {lines:?}"
            );
        }
        assert!(lines
            .iter()
            .all(|l| l.starts_with("cargo:rerun-if-changed=")));
    }

    #[test]
    fn builder_errors_are_values() {
        let dir = tempfile::tempdir().unwrap();
        let err = Builder::new()
            .emit_rerun_if_changed(false)
            .out_dir(dir.path())
            .generate()
            .unwrap_err();
        assert!(err.to_string().contains("needs a model"), "{err}");
        let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/tactical.ron");
        let err = Builder::new()
            .emit_rerun_if_changed(false)
            .model(&model)
            .target("cortex-m8")
            .out_dir(dir.path())
            .generate()
            .unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("unknown target") && text.contains("cortex-m7"),
            "{text}"
        );
        let err = Builder::new()
            .emit_rerun_if_changed(false)
            .model(dir.path().join("missing.ron"))
            .out_dir(dir.path())
            .generate()
            .unwrap_err();
        assert!(matches!(err, CodegenError::Model(_)), "{err}");
    }
}
