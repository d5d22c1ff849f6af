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
    use std::path::PathBuf;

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

    /// The GEONET hour end to end through the command line, with the f32 target and the
    /// output files; the figures are the ones nav-replay/tests/replay_geonet.rs asserts.
    #[test]
    fn geonet_replay_writes_solution_summary_and_plots() {
        let out = tempfile::tempdir().unwrap();
        let (code, stdout, stderr) = navsynth(&[
            "replay",
            "--model",
            &path("models/static-gnss.ron"),
            "--log",
            &path("../shared/data/rinex-geonet-0759/07590920.05o"),
            "--truth",
            &path("../shared/data/rinex-geonet-0759/truth.txt"),
            "--target",
            "cortex-m4f",
            "--out",
            &out.path().to_string_lossy(),
        ]);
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
