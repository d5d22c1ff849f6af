//! What a replay writes: the solution as CSV (one row per epoch) and the summary text (counts,
//! exclusions, speed, error statistics against the truth, f32 departure).

use crate::run::{Departure, RunOutput};
use crate::solver::EpochSolution;
use crate::source::{LoadedLog, Truth};
use crate::summary::{enu_errors, StaticStats};
use nav_runtime::geodesy::{ecef_to_enu, ecef_to_geodetic};
use nav_runtime::math::Vec3;
use std::fmt::Write;

/// Header of [`solution_csv`].
pub const CSV_HEADER: &str = "gps_week,tow_s,lat_deg,lon_deg,height_m,x_m,y_m,z_m,ve_mps,vn_mps,vu_mps,clock_m,clock_drift_mps,sigma_e_m,sigma_n_m,sigma_u_m,hpl_m,predicted,used,excluded,gate_rejected,fault_detected,err_e_m,err_n_m,err_u_m";

/// The ENU error of each solution against the truth (`None` where there is none at its time).
pub fn errors(solutions: &[EpochSolution], truth: &Truth) -> Vec<Option<Vec3<f64>>> {
    solutions
        .iter()
        .map(|s| {
            let t = match truth {
                Truth::None => return None,
                Truth::Static(p) => *p,
                Truth::Track(track) => track.iter().find(|(t, _)| (t.0 - s.time.0).abs() < 0.01)?.1,
            };
            let g = ecef_to_geodetic(t).ok()?;
            Some(ecef_to_enu(
                s.position_ecef - t,
                g.latitude_rad,
                g.longitude_rad,
            ))
        })
        .collect()
}

fn ids(list: &[crate::measurement::SatelliteId]) -> String {
    list.iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(" ")
}

/// The solution CSV.
pub fn solution_csv(solutions: &[EpochSolution], truth: &Truth) -> String {
    let mut out = String::from(CSV_HEADER);
    out.push('\n');
    for (s, e) in solutions.iter().zip(errors(solutions, truth)) {
        let g = &s.geodetic;
        let p = s.position_ecef;
        let v = s.velocity_enu;
        let err = e
            .map(|e| format!("{:.4},{:.4},{:.4}", e.x, e.y, e.z))
            .unwrap_or_else(|| ",,".into());
        let _ = writeln!(
            out,
            "{},{:.3},{:.9},{:.9},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.5},{:.4},{:.4},{:.4},{},{},{},{},{},{},{err}",
            s.time.week(),
            s.time.time_of_week(),
            g.latitude_rad.to_degrees(),
            g.longitude_rad.to_degrees(),
            g.height_m,
            p.x,
            p.y,
            p.z,
            v.x,
            v.y,
            v.z,
            s.clock.0,
            s.clock.1,
            s.sigma_enu[0],
            s.sigma_enu[1],
            s.sigma_enu[2],
            s.hpl_m.map(|h| format!("{h:.3}")).unwrap_or_default(),
            s.predicted,
            s.used,
            ids(&s.excluded),
            ids(&s.gate_rejected),
            u8::from(s.fault_detected),
        );
    }
    out
}

/// Error statistics against the truth, if it has any epoch.
pub fn truth_stats(solutions: &[EpochSolution], truth: &Truth) -> Option<StaticStats> {
    match truth {
        Truth::Static(p) => {
            let positions: Vec<_> = solutions.iter().map(|s| s.position_ecef).collect();
            StaticStats::of(&enu_errors(&positions, *p))
        }
        _ => StaticStats::of(
            &errors(solutions, truth)
                .into_iter()
                .flatten()
                .collect::<Vec<_>>(),
        ),
    }
}

/// The summary text.
pub fn summary(
    log: &LoadedLog,
    run: &RunOutput,
    label: &str,
    f32_departure: Option<(&str, Departure)>,
) -> String {
    let mut s = String::new();
    let n = &run.solutions;
    let span = match (log.epochs.first(), log.epochs.last()) {
        (Some(a), Some(b)) => b.time.0 - a.time.0,
        _ => 0.0,
    };
    let _ = writeln!(
        s,
        "log: {} ({} epochs over {span:.0} s)",
        log.kind,
        log.epochs.len()
    );
    let _ = writeln!(s, "filter: {label}");
    let _ = writeln!(
        s,
        "solutions: {} (refused epochs: {})",
        n.len(),
        run.refused.len()
    );
    for (t, why) in &run.refused {
        let _ = writeln!(s, "  refused at GPS {:.3} s: {why}", t.0);
    }
    let _ = writeln!(s, "skipped measurements: {}", log.skipped.len());
    let mut reasons: Vec<(String, usize)> = Vec::new();
    for k in &log.skipped {
        match reasons.iter_mut().find(|(r, _)| *r == k.reason) {
            Some((_, c)) => *c += 1,
            None => reasons.push((k.reason.clone(), 1)),
        }
    }
    for (r, c) in reasons {
        let _ = writeln!(s, "  {c} x {r}");
    }
    for note in &log.notes {
        let _ = writeln!(s, "note: {note}");
    }
    let excluded: usize = n.iter().map(|e| e.excluded.len()).sum();
    let gated: usize = n.iter().map(|e| e.gate_rejected.len()).sum();
    let used: usize = n.iter().map(|e| e.used).sum();
    let flagged = n.iter().filter(|e| e.fault_detected).count();
    let unresolved = n.iter().filter(|e| e.fault_unresolved).count();
    let _ = writeln!(
        s,
        "pseudoranges used: {used}; excluded by fault detection: {excluded} in {flagged} flagged epochs ({unresolved} unresolved, not used); rejected by the filter gate: {gated}"
    );
    let _ = writeln!(
        s,
        "rates used: {}",
        n.iter().map(|e| e.rates_used).sum::<usize>()
    );
    for e in n.iter().filter(|e| !e.excluded.is_empty()) {
        let _ = writeln!(
            s,
            "  exclusion at GPS week {} tow {:.1}: {}",
            e.time.week(),
            e.time.time_of_week(),
            ids(&e.excluded)
        );
    }
    let restarts: Vec<String> = n
        .iter()
        .filter(|e| e.reinitialised)
        .map(|e| format!("{:.1}", e.time.time_of_week()))
        .collect();
    let _ = writeln!(
        s,
        "filter restarts from the single-point fix (filter beyond its protection bound from it): {}{}",
        restarts.len(),
        if restarts.is_empty() { String::new() } else { format!(" at tow {}", restarts.join(" ")) }
    );
    for e in n.iter().filter(|e| e.clock_jump_m.is_some()) {
        let _ = writeln!(
            s,
            "  receiver clock jump at tow {:.1}: {:.1} m",
            e.time.time_of_week(),
            e.clock_jump_m.unwrap_or(0.0)
        );
    }
    let masked: usize = n.iter().map(|e| e.masked).sum();
    let _ = writeln!(s, "below the elevation mask: {masked} satellite-epochs");
    if run.elapsed_s > 0.0 {
        let _ = writeln!(
            s,
            "replay time: {:.4} s ({:.0}x real time)",
            run.elapsed_s,
            span / run.elapsed_s
        );
    }
    match truth_stats(n, &log.truth) {
        Some(t) => {
            let _ = writeln!(
                s,
                "against truth ({} epochs): horizontal RMS {:.2} m, 2-D scatter {:.2} m, worst epoch {:.2} m, vertical RMS {:.2} m, mean ENU ({:.2}, {:.2}, {:.2}) m",
                t.epochs, t.horizontal_rms_m, t.scatter_2d_m, t.worst_horizontal_m, t.vertical_rms_m, t.mean_enu_m[0], t.mean_enu_m[1], t.mean_enu_m[2]
            );
        }
        None => {
            let _ = writeln!(s, "against truth: no truth in or given with this log");
        }
    }
    if let Some((target, d)) = f32_departure {
        let _ = writeln!(
            s,
            "{target} (f32) vs f64: {} epochs, position difference max {:.4} m, RMS {:.4} m; sigma max relative difference {:.2e}; epochs with different decisions: {}",
            d.epochs, d.max_position_m, d.rms_position_m, d.max_sigma_relative, d.decisions_differ
        );
    }
    s
}
