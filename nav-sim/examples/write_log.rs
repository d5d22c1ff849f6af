//! Writes a simulated flight as a navlog (docs/replay-log.md).
//!
//! `cargo run --release -p nav-sim --example write_log -- <scenario.ron> <model.ron> <seed> <out.navlog>`
//!
//! The model file supplies the sensor error profile; the seed draws the sensor noise. The
//! firmware example's log: `cargo run --release -p nav-sim --example write_log --
//! examples/firmware/scenario.ron models/tactical.ron 7 examples/firmware/replay.navlog`.

use std::process::ExitCode;

use nav_runtime::log::IoSink;
use nav_sim::log_writer::{write_flight, LogOptions};
use nav_sim::{Scenario, SensorProfile};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scenario, model, seed, out] = &args[..] else {
        return Err("usage: write_log <scenario.ron> <model.ron> <seed> <out.navlog>".into());
    };
    let seed: u64 = seed
        .parse()
        .map_err(|_| format!("seed `{seed}` is not a non-negative integer"))?;
    let scenario = Scenario::load(scenario).map_err(|e| e.to_string())?;
    let profile = SensorProfile::load(model).map_err(|e| e.to_string())?;
    let file = std::fs::File::create(out).map_err(|e| format!("{out}: {e}"))?;
    let sink = IoSink(std::io::BufWriter::new(file));
    let (sink, stats) = write_flight(&scenario, &profile, seed, sink, &LogOptions::default())
        .map_err(|e| e.to_string())?;
    sink.0
        .into_inner()
        .map_err(|e| format!("{out}: {}", e.error()))?;
    println!(
        "{out}: {} bytes; {} IMU, {} altimeter, {} GNSS, {} camera, {} truth records",
        stats.bytes, stats.imu, stats.altimeter, stats.gnss, stats.camera, stats.truth
    );
    Ok(())
}
