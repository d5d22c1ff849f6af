//! # nav-codegen
//!
//! Turns the filter-step IR from `nav-synth` (see `docs/filter-ir.md`) into a standalone
//! `no_std` Rust crate for one target profile: unrolled straight-line code over the structural
//! nonzeros of P only, the symmetric P stored once and packed, no heap, no panics, `f32` or
//! `f64` per target, and nav-runtime's filter traits implemented where the model has the
//! pieces.
//!
//! ```no_run
//! let model = nav_model::load_model("models/tactical.ron").unwrap();
//! let target = nav_model::find_target("cortex-m7").unwrap();
//! let synthesis = nav_synth::synthesize(&model, &nav_synth::SynthOptions::default()).unwrap();
//! let generated = nav_codegen::generate(&synthesis, &target, &nav_codegen::GenerateOptions::default()).unwrap();
//! nav_codegen::write_crate(&generated, "out/tactical-cortex-m7").unwrap();
//! ```
//!
//! For a firmware's `build.rs`, [`Builder`] does the same at build time, like prost-build.
#![forbid(unsafe_code)]

mod builder;
mod crate_gen;
pub mod emit;
pub mod layout;
pub mod names;
mod write;

use std::path::{Path, PathBuf};

pub use builder::{model_files, Builder};
pub use crate_gen::CodeStats;
pub use write::{relative_path, write_crate};

/// Why code generation failed.
#[derive(Debug, thiserror::Error)]
pub enum CodegenError {
    /// The model did not load; nav-model's diagnostics say why.
    #[error("the model has problems:\n{0}")]
    Model(nav_model::Diagnostics),
    /// The target profile is unknown or invalid; the diagnostics list the known ones.
    #[error("{0}")]
    Target(nav_model::Diagnostics),
    /// Synthesis failed.
    #[error("synthesis failed: {}", .0.iter().map(|e| e.to_string()).collect::<Vec<_>>().join("\n"))]
    Synthesis(Vec<nav_synth::SynthError>),
    /// A program reads a variable the generator cannot bind.
    #[error("function `{function}` reads `{name}`, which is no state, covariance entry, input or measured value (see docs/filter-ir.md)")]
    UnknownInput {
        /// Filter function.
        function: String,
        /// Variable name.
        name: String,
    },
    /// A program has an output the generator does not know.
    #[error("function `{function}` has an output `{name}` that docs/filter-ir.md does not define")]
    UnknownOutput {
        /// Filter function.
        function: String,
        /// Output name.
        name: String,
    },
    /// A program lacks an output the generator needs.
    #[error("function `{function}` lacks output `{name}`")]
    MissingOutput {
        /// Filter function.
        function: String,
        /// What is missing.
        name: String,
    },
    /// A required filter function is missing from the synthesis.
    #[error("the synthesis has no `{name}` function")]
    MissingFunction {
        /// Function name.
        name: String,
    },
    /// A covariance entry outside the structural pattern of P is read or written.
    #[error("function `{function}` uses `{name}`, which is outside the structural pattern of P")]
    OutsidePattern {
        /// Filter function.
        function: String,
        /// Entry name.
        name: String,
    },
    /// Two model names map to the same Rust identifier.
    #[error("{what}: `{first}` and `{second}` both become `{rust}` in Rust")]
    NameCollision {
        /// Which namespace.
        what: String,
        /// First model name.
        first: String,
        /// Second model name.
        second: String,
        /// The identifier.
        rust: String,
    },
    /// A constant does not fit the target's float type.
    #[error("constant {value:e} does not fit the target's float type")]
    ConstantOutOfRange {
        /// The value.
        value: f64,
    },
    /// Too many states or covariance entries for the 16-bit index tables.
    #[error("{states} states / {entries} covariance entries exceed the generated crate's 16-bit index tables")]
    TooLarge {
        /// States.
        states: usize,
        /// Stored covariance entries.
        entries: usize,
    },
    /// Writing the crate failed.
    #[error("cannot write `{}`: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The target asks for the compact form and the model has none.
    #[error("target `{target}` asks for the compact form (`unroll: Compact`), which this model cannot have: {reason}")]
    CompactUnavailable {
        /// The target.
        target: String,
        /// Why.
        reason: String,
    },
    /// A bug in the generator.
    #[error("internal code-generation error: {message}")]
    Internal {
        /// What went wrong.
        message: String,
    },
}

/// Where the generated crate finds nav-runtime.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RuntimeDependency {
    /// A path dependency (relative paths are relative to the generated crate's directory).
    Path(PathBuf),
    /// A registry version requirement.
    Version(String),
}

impl RuntimeDependency {
    /// This workspace's nav-runtime, by absolute path.
    pub fn workspace() -> Self {
        RuntimeDependency::Path(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("..")
                .join("nav-runtime"),
        )
    }
}

/// When multiply-adds are fused into `libm::fma` / `libm::fmaf`.
///
/// The default is [`FmaMode::Off`]: stable `no_std` Rust has no way to ask for the hardware
/// fused multiply-add (`f32::mul_add` needs `std`, the intrinsic is unstable), and `libm`'s
/// `fmaf` is a software routine on ARM targets (measured: it goes through soft f64 on a
/// Cortex-M7), so fusing would make the filter slower and larger, not faster. `Target` fuses
/// where the target profile says the hardware has FMA, for toolchains where `libm` maps to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FmaMode {
    /// When the target profile says it has FMA.
    Target,
    /// Never.
    Off,
    /// Always.
    On,
}

/// Options of [`generate`].
#[derive(Clone, Debug, PartialEq)]
pub struct GenerateOptions {
    /// Crate name; default `<model>-filter-<target>`.
    pub crate_name: Option<String>,
    /// Where nav-runtime comes from; default [`RuntimeDependency::workspace`] (made relative to
    /// the out dir by [`generate_into`]).
    pub runtime: RuntimeDependency,
    /// Multiply-add fusion.
    pub fma: FmaMode,
    /// Largest `dt` predict accepts, seconds; default ten filter periods of the model.
    pub max_dt: Option<f64>,
    /// The command recorded in the generated docs.
    pub command: Option<String>,
}

impl Default for GenerateOptions {
    fn default() -> Self {
        Self {
            crate_name: None,
            runtime: RuntimeDependency::workspace(),
            fma: FmaMode::Off,
            max_dt: None,
            command: None,
        }
    }
}

/// A generated crate: its files as (path relative to the crate root, contents).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GeneratedCrate {
    /// Crate name.
    pub name: String,
    /// `Cargo.toml`, `src/lib.rs`, `README.md`, and `filter.rs` (the module form of lib.rs).
    pub files: Vec<(PathBuf, String)>,
    /// Figures about the code.
    pub stats: CodeStats,
}

impl GeneratedCrate {
    /// The contents of `path`, if generated.
    pub fn file(&self, path: impl AsRef<Path>) -> Option<&str> {
        self.files
            .iter()
            .find(|(p, _)| p == path.as_ref())
            .map(|(_, s)| s.as_str())
    }
}

/// Generates the filter crate for `synthesis` on `target`.
pub fn generate(
    synthesis: &Synthesis,
    target: &Target,
    options: &GenerateOptions,
) -> Result<GeneratedCrate, CodegenError> {
    let model = &synthesis.model;
    let fma = match options.fma {
        FmaMode::Target => target.fma,
        FmaMode::Off => false,
        FmaMode::On => true,
    };
    let max_dt = options.max_dt.unwrap_or_else(|| {
        let rate = model.filter.rate_hz;
        if rate.is_finite() && rate > 0.0 {
            10.0 / rate
        } else {
            1.0
        }
    });
    if !(max_dt.is_finite() && max_dt > 0.0) {
        return Err(CodegenError::Internal {
            message: format!("max_dt must be positive, got {max_dt}"),
        });
    }
    let command = options.command.clone().unwrap_or_else(|| {
        format!(
            "navsynth generate --model {}.ron --target {}",
            model.name, target.name
        )
    });
    let source = crate_gen::filter_source(synthesis, target, fma, max_dt, &command)?;
    let name = options
        .crate_name
        .clone()
        .unwrap_or_else(|| format!("{}-filter-{}", model.name, target.name))
        .to_ascii_lowercase()
        .replace(
            |c: char| !(c.is_ascii_alphanumeric() || c == '-' || c == '_'),
            "-",
        );
    let runtime = match &options.runtime {
        RuntimeDependency::Path(p) => {
            format!(
                "{{ path = \"{}\", default-features = false }}",
                p.display().to_string().replace('\\', "/")
            )
        }
        RuntimeDependency::Version(v) => {
            format!("{{ version = \"{v}\", default-features = false }}")
        }
    };
    let cargo_toml = format!(
        "# Generated by navsynth: {command}\n[package]\nname = \"{name}\"\nversion = \"0.1.0\"\nedition = \"2021\"\ndescription = \"navsynth-generated error-state Kalman filter for model `{}` on target `{}`\"\npublish = false\n\n[dependencies]\nnav-runtime = {runtime}\nlibm = \"0.2\"\n\n[features]\n# With the standard library, nav-runtime's covariance kernels run compiled with AVX2 on\n# x86-64 CPUs that have it (detected at run time; the same results).\nstd = [\"nav-runtime/std\"]\n\n# A standalone crate, not a member of whatever workspace it is written into.\n[workspace]\n",
        model.name, target.name
    );
    let readme = readme(synthesis, target, &command, &source);
    Ok(GeneratedCrate {
        name,
        files: vec![
            (PathBuf::from("Cargo.toml"), cargo_toml),
            (PathBuf::from("src/lib.rs"), source.lib_rs),
            (PathBuf::from("README.md"), readme),
            (PathBuf::from("filter.rs"), source.module_rs),
        ],
        stats: source.stats,
    })
}

/// [`generate`] with the nav-runtime path made relative to `out_dir`, then [`write_crate`].
pub fn generate_into(
    synthesis: &Synthesis,
    target: &Target,
    options: &GenerateOptions,
    out_dir: impl AsRef<Path>,
) -> Result<GeneratedCrate, CodegenError> {
    let out_dir = out_dir.as_ref();
    let mut options = options.clone();
    if let RuntimeDependency::Path(p) = &options.runtime {
        if p.is_absolute() {
            if let Some(rel) = relative_path(out_dir, p) {
                options.runtime = RuntimeDependency::Path(rel);
            }
        }
    }
    let generated = generate(synthesis, target, &options)?;
    write_crate(&generated, out_dir)?;
    Ok(generated)
}

/// Loads `model_path`, synthesises it and generates the crate for `target` (a shipped target
/// name or a path to a target `.ron`), returning every problem as a [`CodegenError`].
pub fn generate_from_files(
    model_path: impl AsRef<Path>,
    target: &str,
    options: &GenerateOptions,
) -> Result<(Synthesis, Target, GeneratedCrate), CodegenError> {
    let target = nav_model::find_target(target).map_err(CodegenError::Target)?;
    let model = nav_model::load_model(model_path.as_ref()).map_err(CodegenError::Model)?;
    let synthesis = nav_synth::synthesize(&model, &nav_synth::SynthOptions::default())
        .map_err(|e| CodegenError::Synthesis(vec![e]))?;
    let generated = generate(&synthesis, &target, options)?;
    Ok((synthesis, target, generated))
}

use nav_model::Target;
use nav_synth::Synthesis;

fn readme(
    synthesis: &Synthesis,
    target: &Target,
    command: &str,
    source: &crate_gen::FilterSource,
) -> String {
    use std::fmt::Write as _;
    let model = &synthesis.model;
    let n = synthesis.n;
    let bytes = match target.float {
        nav_model::target::FloatType::F32 => 4,
        nav_model::target::FloatType::F64 => 8,
    };
    let np = source.stats.cov_entries;
    let mut r = String::new();
    let _ = writeln!(
        r,
        "# {}: navsynth filter for `{}` on `{}`\n",
        model.name, model.name, target.name
    );
    let _ = writeln!(r, "{}\n", model.doc);
    let _ = writeln!(r, "Generated by `{command}`. Do not edit: regenerate.\n");
    let _ = writeln!(
        r,
        "- target: {} (`{}`), {:?}, FPU {:?}, FMA {}",
        target.name,
        target.rust_target,
        target.float,
        target.fpu,
        if target.fma { "yes" } else { "no" }
    );
    let _ = writeln!(r, "- error states: {n}");
    let _ = writeln!(
        r,
        "- covariance entries stored: {np} of {} (upper triangle), {:.1}%",
        n * (n + 1) / 2,
        100.0 * np as f64 / (n * (n + 1) / 2).max(1) as f64
    );
    if source.stats.compact {
        // Held downdates: K gain vectors of n values, K inverse variances, one count. The
        // block of grouped updates: G columns of n values, W and G gain vectors of G values,
        // G inverse variances, its state step (G values), G state indices (u16), a count and
        // an open flag.
        let k = target.held_downdates.max(1);
        let ptr = pointer_bytes(&target.rust_target);
        let held = (k * n + k) * bytes + ptr;
        let g = source.stats.grouped_states;
        let group = (g * n + 2 * g * g + 2 * g) * bytes + 2 * g + ptr + 1;
        // The scratch block landmark updates unpack their columns of P into.
        let columns = SCRATCH_COLUMNS;
        let scratch = columns * n * bytes;
        // Each sine and cosine memo: the angle's bits (u64), the two values and a flag,
        // padded to the u64's alignment.
        let memos = source.stats.trig_memos;
        let memo_bytes = memos * (8 + 2 * bytes + 1).div_ceil(8) * 8;
        let _ = writeln!(
            r,
            "- RAM of the filter state: {} bytes (x: {} + P: {} + {k} held covariance downdates: {held} + block of {g} grouped states: {group} + {columns} columns of scratch: {scratch} + {memos} sine and cosine memos: {memo_bytes})",
            (n + np) * bytes + held + group + scratch + memo_bytes,
            n * bytes,
            np * bytes
        );
    } else {
        let _ = writeln!(
            r,
            "- RAM of the filter state: {} bytes (x: {} + P: {})",
            (n + np) * bytes,
            n * bytes,
            np * bytes
        );
    }
    let _ = writeln!(r, "- traits implemented: {}\n", source.traits.join(", "));
    let _ = writeln!(r, "{}\n", crate_gen::code_form(source.stats.compact));
    let _ = writeln!(r, "## Operations per call\n");
    if source.stats.compact {
        let _ = writeln!(
            r,
            "Straight-line arithmetic of each method; the covariance loops come on top (about n^2 / 2 multiply-adds per scalar update and nnz(Phi) x n for predict).\n"
        );
    }
    let _ = writeln!(
        r,
        "| function | arithmetic operations | fused multiply-adds |"
    );
    let _ = writeln!(r, "|---|---|---|");
    for (name, ops, fused) in &source.stats.functions {
        let _ = writeln!(r, "| `{name}` | {ops} | {fused} |");
    }
    let _ = writeln!(r, "\n## Use\n");
    let _ = writeln!(r, "Add this crate as a path dependency, fill `Inputs` from the INS each step, call `predict` at the filter rate and the `update_*` methods as measurements arrive. Every call validates its inputs and, on error or gate rejection, leaves the filter unchanged. `filter.rs` is the same code without crate attributes, for `include!` into a module.");
    if target.rust_target == "host" {
        let _ = writeln!(r, "\nOn a host with the standard library, enable this crate's `std` feature: nav-runtime's covariance kernels then run compiled with AVX2 on x86-64 CPUs that have it, picked at run time (the same results, faster).");
    }
    r
}

#[cfg(test)]
mod tests;

/// Columns in the scratch block of `nav_runtime::packed::Pending` (its `SHARED_COLUMNS`: a
/// landmark's eight, on every target).
const SCRATCH_COLUMNS: usize = 8;

/// Bytes of a `usize` on `rust_target` (`host`: this machine's).
fn pointer_bytes(rust_target: &str) -> usize {
    let arch = rust_target.split('-').next().unwrap_or("");
    if rust_target == "host" {
        std::mem::size_of::<usize>()
    } else if arch.starts_with("thumb")
        || arch.starts_with("arm")
        || arch.starts_with("riscv32")
        || arch == "wasm32"
    {
        4
    } else {
        8
    }
}
