//! `navsynth replay`: a recorded log (navlog, RINEX observation + navigation, Android derived
//! CSV) through the model's generated filter, f64, and with `--target` an f32 target's code on
//! the host beside it; a summary on stdout and, with `--out`, the solution CSV, the summary and
//! the plots (PNG and SVG).

use std::path::{Path, PathBuf};

use nav_replay::report::{errors, solution_csv, summary};
use nav_replay::run::{departure, run, Precision, ReceiverModel, RunSettings};
use nav_replay::source::{load, Truth};
use nav_sim::plots::{write_line_chart, LineChart, Series};
use plotters::style::RGBColor;

use crate::Io;

/// What `navsynth replay` was asked for.
pub struct ReplayArgs<'a> {
    /// Model file.
    pub model: &'a Path,
    /// The log.
    pub log: &'a Path,
    /// RINEX navigation file (default: the observation file's sibling `.YYn`).
    pub nav: Option<&'a Path>,
    /// Truth file (static position `truth.txt` or a ground-truth CSV).
    pub truth: Option<&'a Path>,
    /// Target profile whose code also runs (f32 targets: compared with the f64 run).
    pub target: Option<&'a str>,
    /// Output directory.
    pub out: Option<PathBuf>,
    /// Elevation mask, degrees.
    pub mask_deg: f64,
    /// Turn fault detection and exclusion off.
    pub no_fde: bool,
}

/// A message for the user; printed as `error: ...`.
struct Refusal(String);

pub(crate) fn replay(args: &ReplayArgs<'_>, io: &mut Io<'_>) -> i32 {
    match replay_inner(args, io) {
        Ok(()) => 0,
        Err(Refusal(m)) => {
            let _ = writeln!(io.err, "error: {m}");
            1
        }
    }
}

fn replay_inner(args: &ReplayArgs<'_>, io: &mut Io<'_>) -> Result<(), Refusal> {
    let model = nav_model::load_model(args.model)
        .map_err(|d| Refusal(format!("the model has errors:\n{}", d.render(io.color))))?;
    if model.name == "euroc-mav" {
        return replay_euroc(args, &model, io);
    }
    let receiver = ReceiverModel::of_model(&model).map_err(Refusal)?;
    let sigma = model
        .parameter("sigma_pr")
        .ok_or_else(|| Refusal(format!("model `{}` has no `sigma_pr`", model.name)))?;
    if !(0.0..=90.0).contains(&args.mask_deg) {
        return Err(Refusal(format!(
            "--mask {} is not an elevation in degrees (0 to 90)",
            args.mask_deg
        )));
    }
    let clock = std::time::Instant::now();
    let log = load(args.log, args.nav, args.truth, args.mask_deg).map_err(Refusal)?;
    let import_s = clock.elapsed().as_secs_f64();
    let settings = RunSettings {
        prediction: log.prediction,
        pseudorange_sigma_m: sigma,
        fde: !args.no_fde,
    };
    let reference = run(receiver, Precision::F64, &settings, &log.epochs)
        .map_err(|e| Refusal(e.to_string()))?;
    let mut compared = None;
    if let Some(name) = args.target {
        let target = nav_model::find_target(name)
            .map_err(|d| Refusal(format!("target `{name}`:\n{}", d.render(io.color))))?;
        if matches!(target.float, nav_model::target::FloatType::F32) {
            let f32_run = run(receiver, Precision::F32, &settings, &log.epochs)
                .map_err(|e| Refusal(e.to_string()))?;
            compared = Some((
                target.name.clone(),
                departure(&reference.solutions, &f32_run.solutions),
            ));
        } else {
            let _ = writeln!(
                io.out,
                "target {}: f64, the same arithmetic as the reference run",
                target.name
            );
        }
    }
    let label = format!("{} ({}), f64 host-compact", model.name, receiver.file());
    let mut text = summary(
        &log,
        &reference,
        &label,
        compared.as_ref().map(|(n, d)| (n.as_str(), *d)),
    );
    text.push_str(&format!("import time: {import_s:.4} s\n"));
    let _ = write!(io.out, "{text}");
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).map_err(|e| Refusal(format!("{}: {e}", dir.display())))?;
        let write = |name: &str, body: &str| {
            let p = dir.join(name);
            std::fs::write(&p, body).map_err(|e| Refusal(format!("{}: {e}", p.display())))
        };
        write(
            "solution.csv",
            &solution_csv(&reference.solutions, &log.truth),
        )?;
        write("summary.txt", &text)?;
        for (name, chart) in charts(&reference.solutions, &log.truth, &model.name) {
            write_line_chart(&chart, &dir.join(name)).map_err(|e| Refusal(e.to_string()))?;
        }
        let _ = writeln!(io.out, "wrote {}", dir.display());
    }
    Ok(())
}

/// The EuRoC MAV's visual-inertial replay (models/euroc-mav.ron, nav-replay's built-in
/// filter): the log is the EuRoC feature-track CSV with its IMU rows, the truth the Vicon CSV
/// (it also gives the initial state and the importer's synthetic barometer).
fn replay_euroc(
    args: &ReplayArgs<'_>,
    model: &nav_model::Model,
    io: &mut Io<'_>,
) -> Result<(), Refusal> {
    use nav_replay::euroc::{
        camera_lever, read_eqvio, read_truth, replay_settings, run_vio, write_navlog,
        ALTIMETER_SIGMA_M,
    };
    use nav_replay::filters::{euroc_f32, euroc_f64};
    use nav_runtime::landmarks::NoMap;
    nav_replay::run::same_as_shipped(model, "models/euroc-mav.ron").map_err(Refusal)?;
    if args.nav.is_some() {
        return Err(Refusal(
            "--nav is a RINEX navigation file; the EuRoC replay has no GNSS".into(),
        ));
    }
    let truth_path = args.truth.ok_or_else(|| {
        Refusal(
            "model `euroc-mav` replays the EuRoC feature-track CSV (eqvio_processed_30s.csv) and \
             needs --truth with the Vicon ground truth (V1_01_easy.csv): it gives the initial \
             state and the barometer"
                .into(),
        )
    })?;
    let clock = std::time::Instant::now();
    let log = read_eqvio(args.log).map_err(Refusal)?;
    let truth = read_truth(truth_path).map_err(Refusal)?;
    let navlog = write_navlog(&log, &truth, 1, ALTIMETER_SIGMA_M).map_err(Refusal)?;
    let import_s = clock.elapsed().as_secs_f64();
    let settings = replay_settings(camera_lever(model).map_err(Refusal)?).map_err(Refusal)?;
    let clock = std::time::Instant::now();
    let run = run_vio(&navlog, &settings, euroc_f64::Filter::new(), NoMap).map_err(Refusal)?;
    let run_s = clock.elapsed().as_secs_f64();
    let span = match (run.samples.first(), run.samples.last()) {
        (Some(a), Some(b)) => b.time_s - a.time_s,
        _ => 0.0,
    };
    let c = &run.counts;
    let mut text = format!(
        "{} ({}), f64 host-compact, map building by triangulation\n\
         {} IMU samples, {} camera frames, {} truth samples over {span:.1} s\n\
         travelled {:.2} m (truth, 3-D)\n\
         final horizontal error {:.3} m = {:.2} % of the distance; worst {:.3} m\n\
         final height error {:+.3} m\n\
         landmark updates: {} accepted, {} rejected by the gate; {} slots initialised; {} sightings not used (table full, waiting for parallax)\n\
         zero-velocity updates: {}; altimeter updates: {} accepted, {} rejected\n\
         run time {run_s:.3} s ({:.0} x real time), import {import_s:.3} s\n",
        model.name,
        args.model.display(),
        c.imu,
        c.camera_frames,
        c.truth,
        run.travelled_m,
        run.final_horizontal_m,
        100.0 * run.final_horizontal_m / run.travelled_m.max(f64::MIN_POSITIVE),
        run.worst_horizontal_m,
        run.final_vertical_m,
        c.landmark_accepted,
        c.landmark_rejected,
        c.landmark_initialised,
        c.landmark_skipped,
        c.zero_velocity_accepted,
        run.altimeter_updates.0,
        run.altimeter_updates.1,
        span / run_s.max(1e-9),
    );
    if let Some(name) = args.target {
        let target = nav_model::find_target(name)
            .map_err(|d| Refusal(format!("target `{name}`:\n{}", d.render(io.color))))?;
        if matches!(target.float, nav_model::target::FloatType::F32) {
            let f32_run = run_vio(&navlog, &settings, euroc_f32::Filter::new(), NoMap)
                .map_err(|e| Refusal(format!("{} (f32): {e}", target.name)))?;
            let worst = run
                .samples
                .iter()
                .zip(&f32_run.samples)
                .map(|(a, b)| {
                    let d = [0, 1, 2].map(|k| a.error_enu_m[k] - b.error_enu_m[k]);
                    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
                })
                .fold(0.0, f64::max);
            text.push_str(&format!(
                "{} (f32, cortex-m4f code on the host) vs f64: position apart by at most {worst:.4} m; final horizontal error {:.3} m; landmark updates {} / {}\n",
                target.name,
                f32_run.final_horizontal_m,
                f32_run.counts.landmark_accepted,
                f32_run.counts.landmark_rejected,
            ));
        } else {
            text.push_str(&format!(
                "target {}: f64, the same arithmetic as the reference run\n",
                target.name
            ));
        }
    }
    let _ = write!(io.out, "{text}");
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).map_err(|e| Refusal(format!("{}: {e}", dir.display())))?;
        let write = |name: &str, body: &str| {
            let p = dir.join(name);
            std::fs::write(&p, body).map_err(|e| Refusal(format!("{}: {e}", p.display())))
        };
        let mut csv =
            String::from("time_s,east_error_m,north_error_m,up_error_m,horizontal_sigma_m\n");
        for s in &run.samples {
            let [e, n, u] = s.error_enu_m;
            csv.push_str(&format!(
                "{:.3},{e:.4},{n:.4},{u:.4},{:.4}\n",
                s.time_s, s.horizontal_sigma_m
            ));
        }
        write("solution.csv", &csv)?;
        write("summary.txt", &text)?;
        let series = |label: &str, color, k: Option<usize>, scale: f64| Series {
            label: label.into(),
            points: run
                .samples
                .iter()
                .map(|s| {
                    let v = k.map_or(s.horizontal_sigma_m * scale, |k| s.error_enu_m[k]);
                    (s.time_s, v)
                })
                .collect(),
            color,
        };
        let chart = LineChart {
            title: format!("{}: error against the Vicon truth", model.name),
            x_label: "time (s)".into(),
            y_label: "error (m)".into(),
            series: vec![
                series("east error", EAST, Some(0), 0.0),
                series("north error", NORTH, Some(1), 0.0),
                series("up error", UP, Some(2), 0.0),
                series("3 sigma (horizontal)", BOUND, None, 3.0),
                series("-3 sigma (horizontal)", BOUND, None, -3.0),
            ],
            equal_aspect: false,
            y_max: None,
        };
        write_line_chart(&chart, &dir.join("error")).map_err(|e| Refusal(e.to_string()))?;
        let _ = writeln!(io.out, "wrote {}", dir.display());
    }
    Ok(())
}

const EAST: RGBColor = RGBColor(31, 119, 180);
const NORTH: RGBColor = RGBColor(44, 160, 44);
const UP: RGBColor = RGBColor(214, 39, 40);
const BOUND: RGBColor = RGBColor(150, 150, 150);

/// The plots `simulate` draws, for a replay: the track, the error against the truth per axis
/// over time with the filter's 3-sigma bound, and the protection level.
fn charts(
    solutions: &[nav_replay::solver::EpochSolution],
    truth: &Truth,
    model: &str,
) -> Vec<(&'static str, LineChart)> {
    let Some(first) = solutions.first() else {
        return Vec::new();
    };
    let t0 = first.time.0;
    let g0 = first.geodetic;
    let local: Vec<(f64, nav_runtime::math::Vec3<f64>)> = solutions
        .iter()
        .map(|s| {
            let d = s.position_ecef - first.position_ecef;
            (
                s.time.0 - t0,
                nav_runtime::geodesy::ecef_to_enu(d, g0.latitude_rad, g0.longitude_rad),
            )
        })
        .collect();
    let series = |label: &str, color, points: Vec<(f64, f64)>| Series {
        label: label.into(),
        points,
        color,
    };
    let mut out = vec![(
        "track",
        LineChart {
            title: format!("{model}: track (ENU from the first epoch)"),
            x_label: "east (m)".into(),
            y_label: "north (m)".into(),
            series: vec![series(
                "solution",
                UP,
                local.iter().map(|(_, p)| (p.x, p.y)).collect(),
            )],
            equal_aspect: true,
            y_max: None,
        },
    )];
    let errs = errors(solutions, truth);
    if errs.iter().any(Option::is_some) {
        let axis = |k: usize| -> Vec<(f64, f64)> {
            solutions
                .iter()
                .zip(&errs)
                .filter_map(|(s, e)| e.map(|e| (s.time.0 - t0, e.to_array()[k])))
                .collect()
        };
        let bound = |k: usize, sign: f64| -> Vec<(f64, f64)> {
            solutions
                .iter()
                .map(|s| (s.time.0 - t0, sign * 3.0 * s.sigma_enu[k]))
                .collect()
        };
        let mut lines = vec![
            series("east error", EAST, axis(0)),
            series("north error", NORTH, axis(1)),
            series("up error", UP, axis(2)),
            series("3 sigma (east)", BOUND, bound(0, 1.0)),
            series("-3 sigma (east)", BOUND, bound(0, -1.0)),
        ];
        lines.retain(|s| !s.points.is_empty());
        out.push((
            "error",
            LineChart {
                title: format!("{model}: error against truth"),
                x_label: "time (s)".into(),
                y_label: "error (m)".into(),
                series: lines,
                equal_aspect: false,
                y_max: None,
            },
        ));
    }
    out.push((
        "protection",
        LineChart {
            title: format!("{model}: horizontal protection level and sigma"),
            x_label: "time (s)".into(),
            y_label: "m".into(),
            series: vec![
                series(
                    "HPL",
                    UP,
                    solutions
                        .iter()
                        .filter_map(|s| s.hpl_m.map(|h| (s.time.0 - t0, h)))
                        .collect(),
                ),
                series(
                    "sigma east",
                    EAST,
                    solutions
                        .iter()
                        .map(|s| (s.time.0 - t0, s.sigma_enu[0]))
                        .collect(),
                ),
                series(
                    "sigma north",
                    NORTH,
                    solutions
                        .iter()
                        .map(|s| (s.time.0 - t0, s.sigma_enu[1]))
                        .collect(),
                ),
            ],
            equal_aspect: false,
            y_max: None,
        },
    ));
    out
}

#[cfg(test)]
mod tests {
    use crate::{run, Io};
    use std::path::{Path, PathBuf};

    fn root() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    fn navsynth(args: &[&str]) -> (i32, String, String) {
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let code = run(
            std::iter::once("navsynth").chain(args.iter().copied()),
            &mut Io {
                out: &mut out,
                err: &mut err,
                color: false,
            },
        );
        (
            code,
            String::from_utf8(out).unwrap(),
            String::from_utf8(err).unwrap(),
        )
    }

    fn path(p: &str) -> String {
        root().join(p).to_string_lossy().into_owned()
    }

    /// `navsynth replay` of `log` through `model` with `truth`, the cortex-m4f comparison and
    /// the output files in `out`.
    fn replay_to(model: &str, log: &str, truth: &str, out: &Path) -> (i32, String, String) {
        navsynth(&[
            "replay",
            "--model",
            &path(model),
            "--log",
            &path(log),
            "--truth",
            &path(truth),
            "--target",
            "cortex-m4f",
            "--out",
            &out.to_string_lossy(),
        ])
    }

    /// The GEONET hour end to end through the command line, with the f32 target and the
    /// output files; the figures are the ones nav-replay/tests/replay_geonet.rs asserts.
    #[test]
    fn geonet_replay_writes_solution_summary_and_plots() {
        let out = tempfile::tempdir().unwrap();
        let (code, stdout, stderr) = replay_to(
            "models/static-gnss.ron",
            "../shared/data/rinex-geonet-0759/07590920.05o",
            "../shared/data/rinex-geonet-0759/truth.txt",
            out.path(),
        );
        assert_eq!(code, 0, "{stderr}");
        assert!(
            stdout.contains("solutions: 120 (refused epochs: 0)"),
            "{stdout}"
        );
        assert!(
            stdout.contains("horizontal RMS 1.11 m, 2-D scatter 0.20 m, worst epoch 1.69 m"),
            "{stdout}"
        );
        assert!(
            stdout.contains("cortex-m4f (f32) vs f64: 120 epochs"),
            "{stdout}"
        );
        let csv = std::fs::read_to_string(out.path().join("solution.csv")).unwrap();
        assert_eq!(csv.lines().count(), 121);
        for f in ["summary.txt", "track.png", "error.svg", "protection.png"] {
            assert!(out.path().join(f).exists(), "{f}");
        }
    }

    /// The EuRoC 30 s through the command line with the f32 target and the output files; the
    /// figures are the ones nav-replay/tests/replay_euroc.rs asserts (seed 1).
    #[test]
    fn euroc_replay_writes_solution_summary_and_plot() {
        let out = tempfile::tempdir().unwrap();
        let data = |f: &str| path(&format!("../shared/data/euroc-v1_01/{f}"));
        let (code, stdout, stderr) = replay_to(
            "models/euroc-mav.ron",
            "../shared/data/euroc-v1_01/eqvio_processed_30s.csv",
            "../shared/data/euroc-v1_01/V1_01_easy.csv",
            out.path(),
        );
        assert_eq!(code, 0, "{stderr}");
        assert!(stdout.contains("travelled 8.23 m"), "{stdout}");
        let share: f64 = stdout
            .split("m = ")
            .nth(1)
            .and_then(|s| s.split(' ').next())
            .and_then(|s| s.parse().ok())
            .unwrap_or(f64::NAN);
        assert!(share <= 1.0, "{stdout}");
        assert!(stdout.contains("cortex-m4f (f32"), "{stdout}");
        let csv = std::fs::read_to_string(out.path().join("solution.csv")).unwrap();
        assert_eq!(csv.lines().count(), 601);
        for f in ["summary.txt", "error.png", "error.svg"] {
            assert!(out.path().join(f).exists(), "{f}");
        }
        // Without the truth (the initial state and the barometer come from it): a refusal.
        let (code, _, err) = navsynth(&[
            "replay",
            "--model",
            &path("models/euroc-mav.ron"),
            "--log",
            &data("eqvio_processed_30s.csv"),
        ]);
        assert_eq!(code, 1);
        assert!(err.contains("needs --truth"), "{err}");
        // A log that is not the EuRoC CSV: the importer names the file and line.
        let (code, _, err) = navsynth(&[
            "replay",
            "--model",
            &path("models/euroc-mav.ron"),
            "--log",
            &data("V1_01_easy.csv"),
            "--truth",
            &data("V1_01_easy.csv"),
        ]);
        assert_eq!(code, 1);
        assert!(err.contains("V1_01_easy.csv:"), "{err}");
    }

    /// Bad input is a message naming the file and the fix, exit code 1, never a panic.
    #[test]
    fn bad_input_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let static_model = path("models/static-gnss.ron");
        // A model without a built-in replay filter.
        let (code, _, err) = navsynth(&[
            "replay",
            "--model",
            &path("models/tactical.ron"),
            "--log",
            &static_model,
        ]);
        assert_eq!(code, 1);
        assert!(err.contains("has no filter built into the replay"), "{err}");
        // A RINEX observation file without its navigation file.
        let obs = dir.path().join("lone.05o");
        std::fs::copy(
            root().join("../shared/data/rinex-geonet-0759/07590920.05o"),
            &obs,
        )
        .unwrap();
        let (code, _, err) = navsynth(&[
            "replay",
            "--model",
            &static_model,
            "--log",
            &obs.to_string_lossy(),
        ]);
        assert_eq!(code, 1);
        assert!(err.contains("give --nav FILE"), "{err}");
        // RINEX 4 is refused with the conversion to do.
        let v4 = dir.path().join("v4.rnx");
        std::fs::write(
            &v4,
            format!(
                "{:<60}RINEX VERSION / TYPE\n",
                "     4.00           OBSERVATION DATA    M"
            ),
        )
        .unwrap();
        let (code, _, err) = navsynth(&[
            "replay",
            "--model",
            &static_model,
            "--log",
            &v4.to_string_lossy(),
            "--nav",
            &v4.to_string_lossy(),
        ]);
        assert_eq!(code, 1);
        assert!(err.contains("4.00 is not supported"), "{err}");
        // Something that is no log at all.
        let (code, _, err) =
            navsynth(&["replay", "--model", &static_model, "--log", &static_model]);
        assert_eq!(code, 1);
        assert!(
            err.contains("not a navlog, a RINEX observation file, an Android *_derived.csv or a device_gnss.csv"),
            "{err}"
        );
        // A changed copy of the model would run the old filter: refused.
        let copy = dir.path().join("static-gnss.ron");
        let text = std::fs::read_to_string(root().join("models/static-gnss.ron")).unwrap();
        std::fs::write(
            &copy,
            text.replace("value: 3.0, unit: \"m\"", "value: 2.0, unit: \"m\""),
        )
        .unwrap();
        std::fs::create_dir_all(dir.path().join("blocks")).unwrap();
        for b in ["receiver-static.ron", "gnss-clock.ron"] {
            std::fs::copy(
                root().join("models/blocks").join(b),
                dir.path().join("blocks").join(b),
            )
            .unwrap();
        }
        let log = path("../shared/data/rinex-geonet-0759/07590920.05o");
        let (code, _, err) =
            navsynth(&["replay", "--model", &copy.to_string_lossy(), "--log", &log]);
        assert_eq!(code, 1);
        assert!(err.contains("sets `sigma_pr`"), "{err}");
    }
}
