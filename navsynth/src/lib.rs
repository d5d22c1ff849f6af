//! # navsynth (command line)
//!
//! The `navsynth` command: check sensor error models, list targets, and (with the later
//! issues) synthesise and generate filters. The binary is a thin wrapper around [`run`], so the
//! end-to-end tests drive exactly what a user runs.
//!
//! ```text
//! navsynth check --model models/tactical.ron
//! navsynth targets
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
