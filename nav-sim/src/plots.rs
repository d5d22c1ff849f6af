//! Plots of runs and batches (plotters), each written as PNG and SVG: the top view of the true
//! and estimated tracks, the east and north errors inside their +-3 sigma envelopes, NEES
//! against its chi-square bounds, the error against the distance flown, the ANEES of a batch,
//! and the sparsity pattern of a filter's matrices.
//!
//! Text is drawn with the DejaVu Sans font compiled in (the `dejavu` crate), so the images are
//! the same on every machine and no system font library is needed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::closed_loop::Run;
use crate::metrics::chi_square_interval;
use crate::monte_carlo::{Batch, NEES_DOF};
use crate::SimError;

/// Most points drawn per series: longer series are thinned evenly (the CSV keeps them all).
pub const MAX_POINTS: usize = 2000;

const WIDTH: u32 = 960;
const HEIGHT: u32 = 540;

/// One line of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// Line colour.
    pub color: RGBColor,
}

/// A chart of lines.
#[derive(Clone, Debug)]
pub struct LineChart {
    /// Title.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Same scale on both axes (maps).
    pub equal_aspect: bool,
    /// Upper limit of the y axis (`None`: the data's).
    pub y_max: Option<f64>,
}

/// A structural sparsity pattern.
#[derive(Clone, Debug)]
pub struct SparsityChart {
    /// Title.
    pub title: String,
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Row-major cells: `true` where the entry can be nonzero.
    pub cells: Vec<bool>,
}

fn register_font() {
    static FONT: Once = Once::new();
    FONT.call_once(|| {
        // The font is a valid TTF compiled in; registration cannot fail for it, and if it
        // did, text would fall back to nothing rather than stop the plot.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// Evenly thinned to at most [`MAX_POINTS`].
fn thin(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= MAX_POINTS {
        return points;
    }
    let step = points.len().div_ceil(MAX_POINTS);
    let last = points[points.len() - 1];
    let mut out: Vec<_> = points.into_iter().step_by(step).collect();
    if out.last() != Some(&last) {
        out.push(last);
    }
    out
}

fn bounds(chart: &LineChart) -> Option<((f64, f64), (f64, f64))> {
    let pts = chart.series.iter().flat_map(|s| s.points.iter());
    let finite: Vec<&(f64, f64)> = pts.filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
    if finite.is_empty() {
        return None;
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in finite {
        x0 = x0.min(p.0);
        x1 = x1.max(p.0);
        y0 = y0.min(p.1);
        y1 = y1.max(p.1);
    }
    if let Some(m) = chart.y_max {
        y1 = y1.min(m);
        y0 = y0.min(y1);
    }
    let pad = |a: f64, b: f64| {
        let d = (b - a).abs().max(1e-9) * 0.05;
        (a - d, b + d)
    };
    let (mut xr, mut yr) = (pad(x0, x1), pad(y0, y1));
    if chart.equal_aspect {
        // Widen the narrower axis so one metre is as long on both (the image is 16:9).
        let aspect = f64::from(WIDTH) / f64::from(HEIGHT);
        let (w, h) = (xr.1 - xr.0, yr.1 - yr.0);
        if w / h < aspect {
            let c = 0.5 * (xr.0 + xr.1);
            xr = (c - 0.5 * h * aspect, c + 0.5 * h * aspect);
        } else {
            let c = 0.5 * (yr.0 + yr.1);
            yr = (c - 0.5 * w / aspect, c + 0.5 * w / aspect);
        }
    }
    Some((xr, yr))
}

fn draw_lines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &LineChart,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let Some(((x0, x1), (y0, y1))) = bounds(chart) else {
        return Ok(());
    };
    let mut c = ChartBuilder::on(root)
        .caption(&chart.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    c.configure_mesh()
        .x_desc(chart.x_label.as_str())
        .y_desc(chart.y_label.as_str())
        .label_style(("sans-serif", 14))
        .draw()?;
    for s in &chart.series {
        let color = s.color;
        let pts = thin(s.points.clone())
            .into_iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .map(|(x, y)| (x, y.min(y1)));
        let drawn = c.draw_series(LineSeries::new(pts, color.stroke_width(2)))?;
        // Unlabelled series (the lower half of an envelope) stay out of the legend.
        if !s.label.is_empty() {
            drawn
                .label(s.label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
    }
    c.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    root.present()
}

fn draw_sparsity<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &SparsityChart,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let nnz = chart.cells.iter().filter(|&&c| c).count();
    let title = format!(
        "{} ({} x {}, {} structural nonzeros)",
        chart.title, chart.rows, chart.cols, nnz
    );
    let mut c = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(0..chart.cols, 0..chart.rows)?;
    c.configure_mesh()
        .disable_mesh()
        .x_desc("column")
        .y_desc("row")
        .label_style(("sans-serif", 12))
        .draw()?;
    let cells = (0..chart.rows).flat_map(|i| {
        (0..chart.cols)
            .filter(move |&j| chart.cells.get(i * chart.cols + j) == Some(&true))
            // Row 0 at the top, as matrices are written.
            .map(move |j| {
                let y = chart.rows - 1 - i;
                Rectangle::new([(j, y + 1), (j + 1, y)], BLUE.filled())
            })
    });
    c.draw_series(cells)?;
    root.present()
}

/// Draws with `draw` into `base.png` and `base.svg` of `size` pixels; returns the two paths.
fn write_png_and_svg(
    base: &Path,
    size: (u32, u32),
    draw_png: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
    draw_svg: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<Vec<PathBuf>, SimError> {
    register_font();
    let png = base.with_extension("png");
    let svg = base.with_extension("svg");
    draw_png(&BitMapBackend::new(&png, size).into_drawing_area())
        .map_err(|e| SimError::Plot(format!("{}: {e}", png.display())))?;
    draw_svg(&SVGBackend::new(&svg, size).into_drawing_area())
        .map_err(|e| SimError::Plot(format!("{}: {e}", svg.display())))?;
    Ok(vec![png, svg])
}

/// Writes `chart` to `base.png` and `base.svg`; returns the two paths.
pub fn write_line_chart(chart: &LineChart, base: &Path) -> Result<Vec<PathBuf>, SimError> {
    write_png_and_svg(
        base,
        (WIDTH, HEIGHT),
        |root| draw_lines(root, chart).map_err(|e| format!("{e:?}")),
        |root| draw_lines(root, chart).map_err(|e| format!("{e:?}")),
    )
}

/// Writes `chart` to `base.png` and `base.svg`; returns the two paths.
pub fn write_sparsity_chart(chart: &SparsityChart, base: &Path) -> Result<Vec<PathBuf>, SimError> {
    if chart.cells.len() != chart.rows * chart.cols {
        return Err(SimError::Plot(format!(
            "{}: {} cells for a {} x {} pattern",
            chart.title,
            chart.cells.len(),
            chart.rows,
            chart.cols
        )));
    }
    let side = 640u32;
    write_png_and_svg(
        base,
        (side, side),
        |root| draw_sparsity(root, chart).map_err(|e| format!("{e:?}")),
        |root| draw_sparsity(root, chart).map_err(|e| format!("{e:?}")),
    )
}

const TRUTH: RGBColor = RGBColor(0, 0, 0);
const ESTIMATE: RGBColor = RGBColor(214, 39, 40);
const EAST: RGBColor = RGBColor(31, 119, 180);
const NORTH: RGBColor = RGBColor(44, 160, 44);
const EAST_LIGHT: RGBColor = RGBColor(158, 202, 225);
const NORTH_LIGHT: RGBColor = RGBColor(161, 217, 155);
const BOUND: RGBColor = RGBColor(150, 150, 150);

fn series(label: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Series {
    Series {
        label: label.into(),
        points,
        color,
    }
}

/// The charts of one run: `track`, `error`, `nees`, `error_vs_distance` (PNG and SVG each)
/// in `dir`, titled with `title`.
pub fn run_charts(run: &Run, title: &str) -> Result<Vec<(&'static str, LineChart)>, SimError> {
    let s = &run.samples;
    let km = |m: f64| m / 1000.0;
    let track = LineChart {
        title: format!("{title}: top view"),
        x_label: "east (km)".into(),
        y_label: "north (km)".into(),
        series: vec![
            series(
                "truth",
                TRUTH,
                s.iter()
                    .map(|s| (km(s.truth_en_m.0), km(s.truth_en_m.1)))
                    .collect(),
            ),
            series(
                "estimate",
                ESTIMATE,
                s.iter()
                    .map(|s| {
                        (
                            km(s.truth_en_m.0 + s.error_en_m.0),
                            km(s.truth_en_m.1 + s.error_en_m.1),
                        )
                    })
                    .collect(),
            ),
        ],
        equal_aspect: true,
        y_max: None,
    };
    let t = |f: &dyn Fn(&crate::closed_loop::Sample) -> f64| -> Vec<(f64, f64)> {
        s.iter().map(|s| (s.time_s, f(s))).collect()
    };
    let error = LineChart {
        title: format!("{title}: position error and 3-sigma envelope"),
        x_label: "time (s)".into(),
        y_label: "error (m)".into(),
        series: vec![
            series("east error", EAST, t(&|s| s.error_en_m.0)),
            series("+-3 sigma east", EAST_LIGHT, t(&|s| 3.0 * s.sigma_en_m.0)),
            series("", EAST_LIGHT, t(&|s| -3.0 * s.sigma_en_m.0)),
            series("north error", NORTH, t(&|s| s.error_en_m.1)),
            series("+-3 sigma north", NORTH_LIGHT, t(&|s| 3.0 * s.sigma_en_m.1)),
            series("", NORTH_LIGHT, t(&|s| -3.0 * s.sigma_en_m.1)),
        ],
        equal_aspect: false,
        y_max: None,
    };
    let (lo, hi) = chi_square_interval(NEES_DOF as f64, 0.95)?;
    let nees_points: Vec<(f64, f64)> = s
        .iter()
        .filter_map(|s| s.nees.map(|n| (s.time_s, n)))
        .collect();
    let t0 = s.first().map_or(0.0, |s| s.time_s);
    let t1 = s.last().map_or(1.0, |s| s.time_s);
    let nees = LineChart {
        title: format!("{title}: NEES (E, N position and velocity, {NEES_DOF} dof)"),
        x_label: "time (s)".into(),
        y_label: "NEES".into(),
        series: vec![
            series("NEES", ESTIMATE, nees_points),
            series("95 % bounds", BOUND, vec![(t0, hi), (t1, hi)]),
            series("", BOUND, vec![(t0, lo), (t1, lo)]),
        ],
        equal_aspect: false,
        y_max: Some(8.0 * hi),
    };
    let vs_distance = LineChart {
        title: format!("{title}: horizontal error against distance flown"),
        x_label: "distance (km)".into(),
        y_label: "horizontal error (m)".into(),
        series: vec![
            series(
                "error",
                ESTIMATE,
                s.iter()
                    .map(|s| {
                        (
                            km(s.distance_m),
                            libm::hypot(s.error_en_m.0, s.error_en_m.1),
                        )
                    })
                    .collect(),
            ),
            series(
                "3 sigma",
                BOUND,
                s.iter()
                    .map(|s| (km(s.distance_m), 3.0 * s.sigma_h_m))
                    .collect(),
            ),
        ],
        equal_aspect: false,
        y_max: None,
    };
    Ok(vec![
        ("track", track),
        ("error", error),
        ("nees", nees),
        ("error_vs_distance", vs_distance),
    ])
}

/// The batch's ANEES against its 95 % interval, and RMS error against RMS sigma.
pub fn batch_charts(
    batch: &Batch,
    title: &str,
) -> Result<Vec<(&'static str, LineChart)>, SimError> {
    let m = batch.runs.len();
    let (lo, hi) = chi_square_interval((m * NEES_DOF) as f64, 0.95)?;
    let (lo, hi) = (lo / m as f64, hi / m as f64);
    let e = &batch.epochs;
    let t0 = e.first().map_or(0.0, |e| e.time_s);
    let t1 = e.last().map_or(1.0, |e| e.time_s);
    let anees = LineChart {
        title: format!("{title}: ANEES over {m} runs"),
        x_label: "time (s)".into(),
        y_label: "ANEES".into(),
        series: vec![
            series(
                "ANEES",
                ESTIMATE,
                e.iter()
                    .filter_map(|e| e.anees.map(|a| (e.time_s, a)))
                    .collect(),
            ),
            series(
                &format!("95 % interval ({m} runs)"),
                BOUND,
                vec![(t0, hi), (t1, hi)],
            ),
            series("", BOUND, vec![(t0, lo), (t1, lo)]),
        ],
        equal_aspect: false,
        y_max: Some(4.0 * hi),
    };
    let rms = LineChart {
        title: format!("{title}: RMS horizontal error and RMS sigma over {m} runs"),
        x_label: "time (s)".into(),
        y_label: "m".into(),
        series: vec![
            series(
                "RMS error",
                ESTIMATE,
                e.iter().map(|e| (e.time_s, e.rms_error_m)).collect(),
            ),
            series(
                "RMS sigma",
                BOUND,
                e.iter().map(|e| (e.time_s, e.rms_sigma_m)).collect(),
            ),
        ],
        equal_aspect: false,
        y_max: None,
    };
    Ok(vec![("anees", anees), ("rms_error", rms)])
}

/// Writes named charts into `dir` (`<name>.png`, `<name>.svg`); returns the paths.
pub fn write_charts(
    charts: &[(&'static str, LineChart)],
    dir: &Path,
) -> Result<Vec<PathBuf>, SimError> {
    let mut out = Vec::new();
    for (name, chart) in charts {
        out.extend(write_line_chart(chart, &dir.join(name))?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_the_ends_and_the_budget() {
        let pts: Vec<(f64, f64)> = (0..10_001).map(|i| (f64::from(i), 0.0)).collect();
        let t = thin(pts);
        assert!(t.len() <= MAX_POINTS + 1, "{}", t.len());
        assert_eq!(t.first(), Some(&(0.0, 0.0)));
        assert_eq!(t.last(), Some(&(10_000.0, 0.0)));
        let short: Vec<(f64, f64)> = vec![(1.0, 2.0), (3.0, 4.0)];
        assert_eq!(thin(short.clone()), short);
    }

    #[test]
    fn equal_aspect_widens_the_narrow_axis() {
        let chart = LineChart {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            series: vec![series("a", TRUTH, vec![(0.0, 0.0), (1.0, 10.0)])],
            equal_aspect: true,
            y_max: None,
        };
        let ((x0, x1), (y0, y1)) = bounds(&chart).unwrap();
        let aspect = f64::from(WIDTH) / f64::from(HEIGHT);
        assert!(((x1 - x0) / (y1 - y0) - aspect).abs() < 1e-9);
        assert!(x0 < 0.0 && x1 > 1.0 && y0 < 0.0 && y1 > 10.0);
    }

    #[test]
    fn charts_are_written_as_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let chart = LineChart {
            title: "test".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![series("a", TRUTH, vec![(0.0, 0.0), (1.0, 1.0)])],
            equal_aspect: false,
            y_max: None,
        };
        let paths = write_line_chart(&chart, &dir.path().join("c")).unwrap();
        let png = std::fs::read(&paths[0]).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let svg = std::fs::read_to_string(&paths[1]).unwrap();
        assert!(
            svg.contains("<svg") && svg.contains("test\n</text>"),
            "{svg:.400}"
        );
        let sparse = SparsityChart {
            title: "P".into(),
            rows: 2,
            cols: 2,
            cells: vec![true, false, false, true],
        };
        let paths = write_sparsity_chart(&sparse, &dir.path().join("p")).unwrap();
        assert!(std::fs::read_to_string(&paths[1])
            .unwrap()
            .contains("2 structural nonzeros"));
        let bad = SparsityChart {
            cells: vec![true],
            ..sparse
        };
        assert!(write_sparsity_chart(&bad, &dir.path().join("q")).is_err());
    }
}
