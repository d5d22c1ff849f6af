//! Single-point positioning: the weighted least-squares fix of position and receiver clock
//! from one epoch's pseudoranges. The solver starts its filter from it (a Kalman filter needs
//! an initial nominal within its linear range, and a receiver clock can be milliseconds off),
//! and it is the epoch-by-epoch baseline the filtered solution is compared with.

use crate::measurement::GnssEpoch;
use nalgebra::{Matrix4, Vector4};
use nav_runtime::gnss::{predict_measurement, GnssError, PredictionConfig, ReceiverEpoch};
use nav_runtime::math::Vec3;

/// A single-point fix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fix {
    /// Antenna position, ECEF m.
    pub position_ecef: Vec3<f64>,
    /// Receiver clock offset times c, m.
    pub clock_bias_m: f64,
    /// Satellites used (above the mask, predicted).
    pub used: usize,
    /// Root mean square of the post-fit residuals, m.
    pub residual_rms_m: f64,
    /// Position dilution of precision, `sqrt(trace of the position block of (H^T H)^-1)`.
    pub pdop: f64,
}

/// Why no fix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SppError {
    /// Fewer than 4 usable satellites.
    TooFewSatellites(usize),
    /// The normal equations are singular (degenerate geometry).
    Singular,
    /// Gauss-Newton did not converge in 20 iterations.
    NoConvergence,
    /// A prediction failed for a reason other than the mask.
    Gnss(GnssError),
}

impl std::fmt::Display for SppError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooFewSatellites(n) => write!(f, "{n} usable satellites, a fix needs 4"),
            Self::Singular => f.write_str("the satellite geometry is degenerate"),
            Self::NoConvergence => f.write_str("the least-squares fix did not converge"),
            Self::Gnss(e) => write!(f, "GNSS prediction: {e}"),
        }
    }
}

impl std::error::Error for SppError {}

/// The single-point fix of `epoch`, by Gauss-Newton from `start` (ECEF; the Earth's centre
/// works: plain geometry is used until the fix is within 10 km, then the full prediction with
/// mask and atmosphere of `config`). Unweighted, as the residual test's model assumes.
pub fn single_point_fix(
    epoch: &GnssEpoch,
    start: Vec3<f64>,
    config: &PredictionConfig,
) -> Result<Fix, SppError> {
    let mut x = Vector4::new(start.x, start.y, start.z, 0.0);
    let mut full_model = false;
    for _ in 0..20 {
        let pos = Vec3::new(x[0], x[1], x[2]);
        let mut normal = Matrix4::<f64>::zeros();
        let mut rhs = Vector4::<f64>::zeros();
        let mut used = 0;
        let mut sse = 0.0;
        for m in &epoch.satellites {
            let (los, residual) = if full_model {
                let rx =
                    ReceiverEpoch::new(pos, Vec3::zero(), x[3], 0.0).map_err(SppError::Gnss)?;
                match predict_measurement(&rx, &m.satellite, config) {
                    Ok(p) => (p.line_of_sight_ecef, m.pseudorange_m - p.pseudorange_m),
                    Err(GnssError::BelowElevationMask { .. }) => continue,
                    Err(e) => return Err(SppError::Gnss(e)),
                }
            } else {
                let d = m.satellite.position_ecef_m - pos;
                let range = d.norm();
                let predicted = range + x[3] - m.satellite.l1_clock_bias_m();
                (d.scale(1.0 / range), m.pseudorange_m - predicted)
            };
            let h = Vector4::new(-los.x, -los.y, -los.z, 1.0);
            normal += h * h.transpose();
            rhs += h * residual;
            sse += residual * residual;
            used += 1;
        }
        if used < 4 {
            return Err(SppError::TooFewSatellites(used));
        }
        let factor = normal.cholesky().ok_or(SppError::Singular)?;
        let dx = factor.solve(&rhs);
        x += dx;
        let step = dx.fixed_rows::<3>(0).norm();
        if !full_model && step < 1.0e4 {
            full_model = true;
        } else if full_model && step < 1.0e-4 {
            let cofactor = factor.inverse();
            return Ok(Fix {
                position_ecef: Vec3::new(x[0], x[1], x[2]),
                clock_bias_m: x[3],
                used,
                residual_rms_m: (sse / used as f64).sqrt(),
                pdop: (cofactor[(0, 0)] + cofactor[(1, 1)] + cofactor[(2, 2)]).sqrt(),
            });
        }
    }
    Err(SppError::NoConvergence)
}
