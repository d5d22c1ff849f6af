//! Solutions against truth: error statistics of a static receiver against its surveyed
//! position (the figures RTKLIB users quote: horizontal RMS, 2-D scatter about the mean,
//! worst epoch, vertical RMS, mean ENU offset), and a reader for RTKLIB `.pos` solution files
//! so that its solutions go through the very same statistics.

use nav_runtime::geodesy::{ecef_to_enu, ecef_to_geodetic, geodetic_to_ecef, Geodetic};
use nav_runtime::math::Vec3;
use std::path::Path;

/// Error statistics of a set of position solutions against one true position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StaticStats {
    /// Epochs.
    pub epochs: usize,
    /// RMS of the horizontal error, m.
    pub horizontal_rms_m: f64,
    /// RMS of the horizontal error about its mean (sqrt of the summed east and north
    /// variances), m.
    pub scatter_2d_m: f64,
    /// Largest horizontal error of any epoch, m.
    pub worst_horizontal_m: f64,
    /// RMS of the vertical error, m.
    pub vertical_rms_m: f64,
    /// Mean error, ENU m.
    pub mean_enu_m: [f64; 3],
}

/// ENU errors of ECEF `solutions` against `truth_ecef` (ENU at the truth).
pub fn enu_errors(solutions: &[Vec3<f64>], truth_ecef: Vec3<f64>) -> Vec<Vec3<f64>> {
    let g = ecef_to_geodetic(truth_ecef).expect("truth position on the Earth");
    solutions
        .iter()
        .map(|p| ecef_to_enu(*p - truth_ecef, g.latitude_rad, g.longitude_rad))
        .collect()
}

impl StaticStats {
    /// The statistics of ENU errors; `None` for no epoch.
    pub fn of(errors: &[Vec3<f64>]) -> Option<Self> {
        if errors.is_empty() {
            return None;
        }
        let n = errors.len() as f64;
        let mean = errors
            .iter()
            .fold(Vec3::zero(), |a, e| a + *e)
            .scale(1.0 / n);
        let h2 = |e: &Vec3<f64>| e.x * e.x + e.y * e.y;
        let scatter = errors
            .iter()
            .map(|e| (e.x - mean.x).powi(2) + (e.y - mean.y).powi(2))
            .sum::<f64>()
            / n;
        Some(Self {
            epochs: errors.len(),
            horizontal_rms_m: (errors.iter().map(h2).sum::<f64>() / n).sqrt(),
            scatter_2d_m: scatter.sqrt(),
            worst_horizontal_m: errors.iter().map(|e| h2(e).sqrt()).fold(0.0, f64::max),
            vertical_rms_m: (errors.iter().map(|e| e.z * e.z).sum::<f64>() / n).sqrt(),
            mean_enu_m: mean.to_array(),
        })
    }
}

/// The positions of an RTKLIB `.pos` file written with lat/lon/height in degrees
/// (`GPST latitude(deg) longitude(deg) height(m) ...`), as (GPS week, time of week, ECEF).
pub fn read_rtklib_pos(path: &Path) -> Result<Vec<(u32, f64, Vec3<f64>)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.starts_with('%') || line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        let bad = || {
            format!(
                "{}:{}: not a `week tow lat lon height` solution line",
                path.display(),
                i + 1
            )
        };
        if f.len() < 5 {
            return Err(bad());
        }
        let num = |k: usize| f[k].parse::<f64>().map_err(|_| bad());
        let g = Geodetic::from_degrees(num(2)?, num(3)?, num(4)?);
        let ecef = geodetic_to_ecef(&g).map_err(|_| bad())?;
        out.push((num(0)? as u32, num(1)?, ecef));
    }
    Ok(out)
}

/// The surveyed position of `../shared/data/rinex-geonet-0759/truth.txt`: the first line of
/// three numbers after the `ECEF` comment.
pub fn read_truth_ecef(path: &Path) -> Result<Vec3<f64>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut after_ecef = false;
    for line in text.lines() {
        if line.starts_with('#') {
            after_ecef |= line.contains("ECEF");
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .filter_map(|s| s.parse().ok())
            .collect();
        if after_ecef && v.len() == 3 {
            return Ok(Vec3::new(v[0], v[1], v[2]));
        }
    }
    Err(format!(
        "{}: no ECEF position (a '# ... ECEF' comment line followed by x y z)",
        path.display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn data(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/data/rinex-geonet-0759")
            .join(name)
    }

    /// Oracle of the statistics: RTKLIB's own solution file through them reproduces the
    /// figures the data README quotes for it (1.23 m horizontal RMS, 0.64 m 2-D scatter,
    /// 6.36 m worst epoch, 2.14 m vertical RMS, mean ENU (-0.83, 0.64, 1.56) m, 115 epochs),
    /// and the uncorrected run its 2.30 m / 15.5 m.
    #[test]
    fn rtklib_solutions_reproduce_the_published_figures() {
        let truth = read_truth_ecef(&data("truth.txt")).unwrap();
        assert!((truth - Vec3::new(-3976219.2580, 3382371.4347, 3652511.3469)).norm() < 1e-9);
        let pos = read_rtklib_pos(&data("spp_brdc_saas_0759.pos")).unwrap();
        let s = StaticStats::of(&enu_errors(
            &pos.iter().map(|p| p.2).collect::<Vec<_>>(),
            truth,
        ))
        .unwrap();
        assert_eq!(s.epochs, 115);
        let round = |v: f64| (v * 100.0).round() / 100.0;
        assert_eq!(round(s.horizontal_rms_m), 1.23);
        assert_eq!(round(s.scatter_2d_m), 0.64);
        assert_eq!(round(s.worst_horizontal_m), 6.36);
        assert_eq!(round(s.vertical_rms_m), 2.14);
        assert_eq!(s.mean_enu_m.map(round), [-0.83, 0.64, 1.56]);
        let bare = read_rtklib_pos(&data("spp_0759.pos")).unwrap();
        let s = StaticStats::of(&enu_errors(
            &bare.iter().map(|p| p.2).collect::<Vec<_>>(),
            truth,
        ))
        .unwrap();
        assert_eq!(round(s.horizontal_rms_m), 2.30);
        assert_eq!((s.vertical_rms_m * 10.0).round() / 10.0, 15.5);
        assert_eq!(StaticStats::of(&[]), None);
    }
}
