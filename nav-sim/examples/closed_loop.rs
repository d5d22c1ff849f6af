//! Runs one scenario through the closed loop (generated filter + nav-runtime navigator) and
//! prints the horizontal error against distance flown.
//!
//! `cargo run --release -p nav-sim --example closed_loop -- scenarios/tactical-demo.ron tactical [seed]`

use nav_sim::closed_loop::{run, FilterClass};
use nav_sim::{Scenario, SensorProfile};

fn main() {
    if let Err(e) = try_main() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn try_main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let scenario_path = args
        .next()
        .unwrap_or_else(|| "scenarios/tactical-demo.ron".into());
    let class_name = args.next().unwrap_or_else(|| "tactical".into());
    let seed: u64 = args.next().map_or(Ok(1), |s| s.parse())?;
    let class = FilterClass::from_model_name(&class_name)
        .ok_or_else(|| format!("no built-in filter `{class_name}` (navigation, tactical, mems)"))?;
    let scenario = Scenario::load(&scenario_path)?;
    let profile = SensorProfile::load(format!("models/{class_name}.ron"))?;
    let start = std::time::Instant::now();
    let r = run(class, &scenario, &profile, seed)?;
    println!(
        "{} steps in {:.1} s; GNSS epochs {}, pr accepted {}, rejected {}, excluded {}; landmarks accepted {}, rejected {}, initialised {}, banned {}",
        r.samples.len(),
        start.elapsed().as_secs_f64(),
        r.gnss_epochs,
        r.gnss_accepted,
        r.gnss_rejected,
        r.gnss_excluded,
        r.landmark_accepted,
        r.landmark_rejected,
        r.landmark_initialised,
        r.landmark_banned
    );
    println!(
        "{:>8} {:>10} {:>10} {:>10} {:>8} {:>6}",
        "t s", "dist m", "err m", "sigma m", "% dist", "slots"
    );
    let every = (r.samples.len() / 25).max(1);
    for s in r.samples.iter().step_by(every).chain(r.samples.last()) {
        let e = s.error_en_m.0.hypot(s.error_en_m.1);
        println!(
            "{:>8.1} {:>10.0} {:>10.2} {:>10.2} {:>8.3} {:>6}",
            s.time_s,
            s.distance_m,
            e,
            s.sigma_h_m,
            100.0 * e / s.distance_m.max(1.0),
            s.slots_in_use
        );
    }
    Ok(())
}
