//! First run of EuRoC V1_01_easy (first 30 s) through nav-runtime's replay of a navlog: the
//! nav-replay EuRoC import (IMU, feature tracks, truth, truth + 0.1 m altimeter) through the
//! `mems` class filter nav-sim builds (models/mems.ron, host-compact, 8 landmark slots, map
//! building on a flat floor at the Vicon z = 0). Not tuned: the model's figures are the MEMS
//! class profile's, not the ADIS16448's, and the indoor features are mostly on walls, which the
//! flat-terrain map-building initialisation misplaces.
//!
//! `cargo run --release -p navsynth --example euroc_first_run` (from the repository root).

use nav_replay::euroc::{read_eqvio, read_truth, write_navlog};
use nav_runtime::geodesy::{geodetic_to_ecef, Geodetic};
use nav_runtime::landmarks::NoMap;
use nav_runtime::replay::{Replay, ReplaySettings, Step};
use nav_sim::filters::mems;

fn main() -> Result<(), String> {
    let dir = std::path::Path::new("../shared/data/euroc-v1_01");
    let log = read_eqvio(&dir.join("eqvio_processed_30s.csv"))?;
    let truth = read_truth(&dir.join("V1_01_easy.csv"))?;
    let bytes = write_navlog(&log, &truth, 1)?;
    let index = |n: &str| mems::STATE_NAMES.iter().position(|s| *s == n);
    let (Some(x1), Some(x2), Some(first_slot)) = (index("x1"), index("x2"), index("dR1_1")) else {
        return Err("the mems filter lacks x1, x2 or dR1_1".into());
    };
    let settings = ReplaySettings::closed_loop(mems::INTEGRITY, [x1, x2], Some((first_slot, 3)));
    let mut replay: Replay<_, _, 8> =
        Replay::new(&bytes, mems::Filter::new(), &settings, NoMap).map_err(|e| e.to_string())?;
    let (mut travelled, mut previous, mut last_error) = (0.0, None, None);
    while let Some(step) = replay.step() {
        match step {
            Ok(Step::Truth(t, error)) => {
                let g = Geodetic {
                    latitude_rad: t.latitude_rad,
                    longitude_rad: t.longitude_rad,
                    height_m: t.height_m,
                };
                let p = geodetic_to_ecef(&g).map_err(|e| format!("{e:?}"))?;
                if let Some(q) = previous {
                    travelled += (p - q).norm();
                }
                previous = Some(p);
                last_error = Some(error);
            }
            Ok(_) => {}
            Err(e) => println!("record refused: {e}"),
        }
    }
    println!("{:?}", replay.counts());
    if let Some((e, n)) = last_error {
        let h = (e * e + n * n).sqrt();
        println!(
            "travelled {travelled:.2} m (3-D, truth), final horizontal error {h:.2} m = {:.0} % of distance",
            100.0 * h / travelled
        );
    }
    Ok(())
}
