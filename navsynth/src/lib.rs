//! # navsynth (command line)
//!
//! The `navsynth` command: check sensor error models, list targets, and (with the later
//! issues) synthesise and generate filters. The binary is a thin wrapper around [`run`], so the
//! end-to-end tests drive exactly what a user runs.
//!
//! ```text
//! navsynth check --model models/tactical.ron
//! navsynth targets
//! navsynth generate --model models/tactical.ron --target cortex-m7
//! navsynth simulate --model models/tactical.ron --scenario scenarios/tactical-demo.ron
//! ```
#![forbid(unsafe_code)]

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand};

/// Command-line arguments.
#[derive(Parser, Debug)]
#[command(
    name = "navsynth",
    version,
    about = "Turn sensor error models into fast, proven navigation filters"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Check a model and print its state table, inputs, parameters and measurements.
    Check {
        /// Model file (e.g. models/tactical.ron).
        #[arg(long)]
        model: PathBuf,
        /// Also synthesise the filter and print sizes, nonzeros of every matrix, the pattern of
        /// P, and op counts per function beside a dense EKF's.
        #[arg(long)]
        stats: bool,
    },
    /// List the target profiles.
    Targets,
    /// Synthesise a model and write its filter crate for a target.
    Generate {
        /// Model file (e.g. models/tactical.ron).
        #[arg(long)]
        model: PathBuf,
        /// Target profile name (see `navsynth targets`) or path to a target .ron file.
        #[arg(long)]
        target: String,
        /// Output directory (default: out/<model>-<target>).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Fly a scenario with the model's generated filter (closed loop: strapdown INS, GNSS,
    /// landmarks, integrity) and compare it with the truth.
    Simulate {
        /// Model file: one of the shipped class profiles (models/navigation.ron,
        /// models/tactical.ron, models/mems.ron), whose filters are built in.
        #[arg(long)]
        model: PathBuf,
        /// Scenario file (e.g. scenarios/tactical-demo.ron).
        #[arg(long)]
        scenario: PathBuf,
        /// Noise seed of the run (default: the scenario's seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Directory for `samples.csv` (default: none written).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// Output streams and terminal capabilities for one run.
pub struct Io<'a> {
    /// Standard output.
    pub out: &'a mut dyn Write,
    /// Standard error.
    pub err: &'a mut dyn Write,
    /// Colour diagnostics.
    pub color: bool,
}

/// Run the command line with `args` (including the program name); returns the exit code.
pub fn run(args: impl IntoIterator<Item = impl Into<OsString> + Clone>, io: &mut Io<'_>) -> i32 {
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let _ = write!(io.err, "{}", e.render());
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    match cli.command {
        Command::Check { model, stats } => check(&model, stats, io),
        Command::Targets => {
            let _ = write!(io.out, "{}", targets_table());
            0
        }
        Command::Generate { model, target, out } => generate(&model, &target, out, io),
        Command::Simulate {
            model,
            scenario,
            seed,
            out,
        } => simulate(&model, &scenario, seed, out, io),
    }
}

fn simulate(
    model_path: &Path,
    scenario_path: &Path,
    seed: Option<u64>,
    out: Option<PathBuf>,
    io: &mut Io<'_>,
) -> i32 {
    use nav_sim::closed_loop::{run as fly, FilterClass};
    let model = match nav_model::load_model(model_path) {
        Ok(m) => m,
        Err(diags) => {
            let _ = write!(io.err, "{}", diags.render(io.color));
            return 1;
        }
    };
    let Some(class) = FilterClass::from_model_name(&model.name) else {
        let _ = writeln!(
            io.err,
            "error: model `{}` has no filter built into the simulator; the built-in ones are `navigation`, `tactical` and `mems` (models/*.ron); add another model to nav-sim/build.rs to simulate it",
            model.name
        );
        return 1;
    };
    let names: Vec<&str> = model.states.iter().map(|s| s.name.as_str()).collect();
    if names != class.state_names() {
        let _ = writeln!(
            io.err,
            "error: {} differs from the `{}` filter built into the simulator (its states changed); rebuild navsynth after editing a shipped model",
            model_path.display(),
            model.name
        );
        return 1;
    }
    let scenario = match nav_sim::Scenario::load(scenario_path) {
        Ok(s) => s,
        Err(e) => {
            let _ = writeln!(io.err, "error: {}: {e}", scenario_path.display());
            return 1;
        }
    };
    let profile = match nav_sim::SensorProfile::from_model(&model) {
        Ok(p) => p,
        Err(e) => {
            let _ = writeln!(io.err, "error: {e}");
            return 1;
        }
    };
    let seed = seed.unwrap_or(scenario.seed);
    let started = std::time::Instant::now();
    let result = match fly(class, &scenario, &profile, seed) {
        Ok(r) => r,
        Err(e) => {
            let _ = writeln!(io.err, "error: simulation failed: {e}");
            return 1;
        }
    };
    let _ = writeln!(
        io.out,
        "simulated `{}` with model `{}` (seed {seed}) in {:.1} s\n",
        scenario.name,
        model.name,
        started.elapsed().as_secs_f64()
    );
    let _ = write!(io.out, "{}", result.summary());
    if let Some(dir) = out {
        let path = dir.join("samples.csv");
        if let Err(e) =
            std::fs::create_dir_all(&dir).and_then(|()| std::fs::write(&path, result.csv()))
        {
            let _ = writeln!(io.err, "error: cannot write {}: {e}", path.display());
            return 1;
        }
        let _ = writeln!(io.out, "\nwrote {}", path.display());
    }
    0
}

fn generate(model: &Path, target: &str, out: Option<PathBuf>, io: &mut Io<'_>) -> i32 {
    let out = out.unwrap_or_else(|| {
        let stem = |p: &Path, fallback: &str| {
            p.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| fallback.to_owned())
        };
        PathBuf::from("out").join(format!(
            "{}-{}",
            stem(model, "model"),
            stem(Path::new(target), target)
        ))
    });
    let mut options = nav_codegen::GenerateOptions {
        command: Some(format!(
            "navsynth generate --model {} --target {target}",
            model.display()
        )),
        ..nav_codegen::GenerateOptions::default()
    };
    // The nav-runtime path dependency is written relative to the out dir.
    if let nav_codegen::RuntimeDependency::Path(runtime) = &options.runtime {
        if let Some(rel) = nav_codegen::relative_path(&out, runtime) {
            options.runtime = nav_codegen::RuntimeDependency::Path(rel);
        }
    }
    // Generate first (model, target and synthesis errors), then write atomically.
    let generated = match nav_codegen::generate_from_files(model, target, &options) {
        Ok((_, _, generated)) => generated,
        Err(nav_codegen::CodegenError::Model(diags)) => {
            let _ = write!(io.err, "{}", diags.render(io.color));
            let _ = writeln!(
                io.err,
                "{} problem(s) found in {}",
                diags.len(),
                model.display()
            );
            return 1;
        }
        Err(nav_codegen::CodegenError::Target(diags)) => {
            let _ = write!(io.err, "{}", diags.render(io.color));
            return 1;
        }
        Err(e) => {
            let _ = writeln!(io.err, "error: {e}");
            return 1;
        }
    };
    match nav_codegen::write_crate(&generated, &out) {
        Ok(()) => {
            let _ = writeln!(
                io.out,
                "wrote crate `{}` to {} ({} states, {} covariance entries stored)",
                generated.name,
                out.display(),
                generated.stats.states,
                generated.stats.cov_entries
            );
            0
        }
        Err(e) => {
            let _ = writeln!(io.err, "error: {e}");
            1
        }
    }
}

fn check(path: &Path, stats: bool, io: &mut Io<'_>) -> i32 {
    match nav_model::load_model(path) {
        Ok(model) => {
            let _ = write!(io.out, "{}", nav_model::report::summary(&model));
            if !stats {
                return 0;
            }
            let started = std::time::Instant::now();
            match nav_synth::synthesize(&model, &nav_synth::SynthOptions::default()) {
                Ok(s) => {
                    let _ = writeln!(
                        io.out,
                        "\nsynthesised in {:.0} ms",
                        started.elapsed().as_secs_f64() * 1e3
                    );
                    let _ = write!(io.out, "{}", nav_synth::stats::report(&s));
                    0
                }
                Err(e) => {
                    let _ = writeln!(io.err, "error: synthesis of {} failed: {e}", path.display());
                    1
                }
            }
        }
        Err(diags) => {
            let _ = write!(io.err, "{}", diags.render(io.color));
            let _ = writeln!(
                io.err,
                "{} problem(s) found in {}",
                diags.len(),
                path.display()
            );
            1
        }
    }
}

/// The table `navsynth targets` prints.
pub fn targets_table() -> String {
    let mut s = format!(
        "{:<12} {:<24} {:<5} {:<7} {:<4} {:>7} {:>9} {:>8}  {}\n",
        "target", "rust target", "float", "fpu", "fma", "MHz", "flash KiB", "RAM KiB", "code shape"
    );
    for t in nav_model::builtin_targets() {
        s.push_str(&format!(
            "{:<12} {:<24} {:<5} {:<7} {:<4} {:>7} {:>9} {:>8}  {:?}\n",
            t.name,
            t.rust_target,
            format!("{:?}", t.float).to_lowercase(),
            format!("{:?}", t.fpu),
            if t.fma { "yes" } else { "no" },
            t.clock_mhz,
            t.flash_kib,
            t.ram_kib,
            t.unroll
        ));
    }
    s
}
