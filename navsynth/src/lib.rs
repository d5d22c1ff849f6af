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

mod replay;
mod simulate;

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
        /// Output directory (default: `out/MODEL-TARGET`, from the model's file stem and the target).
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
        /// Noise seed of the (first) run (default: the scenario's seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Monte Carlo runs with seeds seed, seed + 1, ... flown in parallel; with more than
        /// one, the batch's error figures, ANEES and integrity rates are added.
        #[arg(long, default_value_t = 1)]
        runs: usize,
        /// Seconds at the start left out of the ANEES verdict (the alignment transient).
        #[arg(long, default_value_t = 0.0)]
        settle: f64,
        /// Directory for the CSV of every series (`samples.csv`, `batch.csv`) and the plots
        /// (PNG and SVG); default: nothing written.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Replay a recorded log (navlog, RINEX observation + navigation, Android derived CSV)
    /// through the model's generated filter; with `--target`, that target's code too, and how
    /// far it departs from the f64 run.
    Replay {
        /// Model file: a receiver model whose filter is built into the replay
        /// (models/static-gnss.ron, models/gnss-pv.ron).
        #[arg(long)]
        model: PathBuf,
        /// The log: a navlog file, a RINEX 2/3 observation file, or an Android *_derived.csv.
        #[arg(long)]
        log: PathBuf,
        /// RINEX navigation file (default: the observation file's sibling, `.05o` -> `.05n`).
        #[arg(long)]
        nav: Option<PathBuf>,
        /// Truth: a surveyed position file (x y z ECEF after a `# ... ECEF` line) or a ground
        /// truth CSV (millisSinceGpsEpoch, latDeg, lngDeg, heightAboveWgs84EllipsoidM).
        #[arg(long)]
        truth: Option<PathBuf>,
        /// Also run this target's generated code on the host (e.g. cortex-m4f) and report how
        /// far it departs from the f64 run.
        #[arg(long)]
        target: Option<String>,
        /// Directory for solution.csv, summary.txt and the plots (PNG and SVG).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Elevation mask, degrees.
        #[arg(long, default_value_t = 15.0)]
        mask: f64,
        /// Turn GNSS fault detection and exclusion off (the filter's gate still applies).
        #[arg(long)]
        no_fde: bool,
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
        Command::Replay {
            model,
            log,
            nav,
            truth,
            target,
            out,
            mask,
            no_fde,
        } => replay::replay(
            &replay::ReplayArgs {
                model: &model,
                log: &log,
                nav: nav.as_deref(),
                truth: truth.as_deref(),
                target: target.as_deref(),
                out,
                mask_deg: mask,
                no_fde,
            },
            io,
        ),
        Command::Simulate {
            model,
            scenario,
            seed,
            runs,
            settle,
            out,
        } => simulate::simulate(
            &simulate::SimulateArgs {
                model: &model,
                scenario: &scenario,
                seed,
                runs,
                settle_s: settle,
                out,
            },
            io,
        ),
    }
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
        "target",
        "rust target",
        "float",
        "fpu",
        "fma",
        "MHz",
        "flash KiB",
        "RAM KiB",
        "code shape (held downdates)"
    );
    for t in nav_model::builtin_targets() {
        let shape = match t.unroll {
            nav_model::target::Unroll::Compact => format!("Compact ({})", t.held_downdates),
            other => format!("{other:?}"),
        };
        s.push_str(&format!(
            "{:<12} {:<24} {:<5} {:<7} {:<4} {:>7} {:>9} {:>8}  {}\n",
            t.name,
            t.rust_target,
            format!("{:?}", t.float).to_lowercase(),
            format!("{:?}", t.fpu),
            if t.fma { "yes" } else { "no" },
            t.clock_mhz,
            t.flash_kib,
            t.ram_kib,
            shape
        ));
    }
    s
}
