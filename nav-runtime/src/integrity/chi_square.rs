//! Chi-square and normal tail probabilities and quantiles in `no_std`: the regularised
//! incomplete gamma function (series below `a + 1`, Lentz continued fraction above) and a
//! safeguarded Newton solve for the quantile. Integrity thresholds are computed once per
//! configuration, so everything here is `f64`.

use super::IntegrityError;

/// Largest number of degrees of freedom the quantile accepts (far above any epoch's count).
pub const MAX_DEGREES_OF_FREEDOM: u32 = 1000;
/// Iteration limit of the series and the continued fraction.
const GAMMA_MAX_ITERATIONS: usize = 1000;
/// Relative accuracy the series and the continued fraction stop at.
const GAMMA_EPSILON: f64 = 1e-16;
/// Smallest number the Lentz recursion substitutes for zero.
const LENTZ_TINY: f64 = 1e-300;

/// Regularised upper incomplete gamma function `Q(a, x) = Γ(a, x) / Γ(a)` for `a > 0`,
/// `x ≥ 0` (Numerical Recipes' split: series for `P` when `x < a + 1`, continued fraction for
/// `Q` otherwise, so neither loses the small tail to cancellation).
///
/// Errors: non-finite or out-of-range arguments, or no convergence.
pub fn regularized_gamma_q(a: f64, x: f64) -> Result<f64, IntegrityError> {
    if !(a.is_finite() && x.is_finite()) {
        return Err(IntegrityError::NonFinite);
    }
    if a <= 0.0 || x < 0.0 {
        return Err(IntegrityError::OutOfRange);
    }
    if x == 0.0 {
        return Ok(1.0);
    }
    // ln of x^a e^-x / Γ(a), the common prefactor.
    let log_prefactor = a * libm::log(x) - x - libm::lgamma(a);
    if x < a + 1.0 {
        // P(a, x) = prefactor * Σ x^n / (a (a+1) ... (a+n)).
        let mut term = 1.0 / a;
        let mut sum = term;
        let mut denominator = a;
        for _ in 0..GAMMA_MAX_ITERATIONS {
            denominator += 1.0;
            term *= x / denominator;
            sum += term;
            if term.abs() < sum.abs() * GAMMA_EPSILON {
                let p = sum * libm::exp(log_prefactor);
                return Ok((1.0 - p).clamp(0.0, 1.0));
            }
        }
        Err(IntegrityError::NoConvergence)
    } else {
        // Q(a, x) = prefactor / (x + 1 - a - 1(1-a)/(x + 3 - a - ...)), modified Lentz.
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / LENTZ_TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..=GAMMA_MAX_ITERATIONS {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < LENTZ_TINY {
                d = LENTZ_TINY;
            }
            c = b + an / c;
            if c.abs() < LENTZ_TINY {
                c = LENTZ_TINY;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < GAMMA_EPSILON {
                return Ok((libm::exp(log_prefactor) * h).clamp(0.0, 1.0));
            }
        }
        Err(IntegrityError::NoConvergence)
    }
}

/// Probability that a chi-square variable with `dof` degrees of freedom exceeds `x`.
///
/// Errors: `dof == 0` or above [`MAX_DEGREES_OF_FREEDOM`], `x` negative or non-finite.
pub fn chi_square_upper_tail(x: f64, dof: u32) -> Result<f64, IntegrityError> {
    check_dof(dof)?;
    regularized_gamma_q(0.5 * dof as f64, 0.5 * x)
}

/// The chi-square density with `dof` degrees of freedom at `x > 0`.
fn chi_square_density(x: f64, dof: u32) -> f64 {
    let k = 0.5 * dof as f64;
    libm::exp((k - 1.0) * libm::log(x) - 0.5 * x - k * core::f64::consts::LN_2 - libm::lgamma(k))
}

fn check_dof(dof: u32) -> Result<(), IntegrityError> {
    if dof == 0 || dof > MAX_DEGREES_OF_FREEDOM {
        Err(IntegrityError::OutOfRange)
    } else {
        Ok(())
    }
}

/// The threshold a chi-square variable with `dof` degrees of freedom exceeds with probability
/// `alpha` (the `1 - alpha` quantile), e.g. the fault-detection threshold for a false-alarm
/// probability `alpha`.
///
/// Solves `ln Q(x) = ln alpha` by Newton's method inside a bisection bracket (Newton steps
/// that leave the bracket are replaced by bisection), to a relative accuracy of 1e-12.
///
/// Errors: `alpha` not in `(0, 1)`, `dof` out of range, or no convergence.
pub fn chi_square_upper_quantile(alpha: f64, dof: u32) -> Result<f64, IntegrityError> {
    check_dof(dof)?;
    if !alpha.is_finite() {
        return Err(IntegrityError::NonFinite);
    }
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(IntegrityError::OutOfRange);
    }
    let k = dof as f64;
    let target = libm::log(alpha);
    // Bracket: Q(0) = 1 > alpha; grow the upper end until Q(hi) < alpha.
    let mut lo = 0.0;
    let mut hi = k + 10.0 * libm::sqrt(2.0 * k) + 10.0;
    for _ in 0..64 {
        if chi_square_upper_tail(hi, dof)? < alpha {
            break;
        }
        lo = hi;
        hi *= 2.0;
    }
    let mut x = 0.5 * (lo + hi);
    for _ in 0..200 {
        let q = chi_square_upper_tail(x, dof)?;
        if q > alpha {
            lo = x;
        } else {
            hi = x;
        }
        let g = libm::log(q) - target;
        // d ln Q / dx = -density / Q.
        let slope = -chi_square_density(x, dof) / q;
        let newton = x - g / slope;
        let next = if newton.is_finite() && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (next - x).abs() <= 1e-12 * x.max(1e-12) {
            return Ok(next);
        }
        x = next;
    }
    Err(IntegrityError::NoConvergence)
}

/// The standard-normal value exceeded with probability `alpha` (`0 < alpha < 0.5`), from the
/// one-degree-of-freedom chi-square quantile: `P(|Z| > z) = 2 alpha` iff `z^2` is the chi-square
/// quantile at `2 alpha`.
///
/// Errors: `alpha` outside `(0, 0.5)`.
pub fn normal_upper_quantile(alpha: f64) -> Result<f64, IntegrityError> {
    if !alpha.is_finite() {
        return Err(IntegrityError::NonFinite);
    }
    if !(alpha > 0.0 && alpha < 0.5) {
        return Err(IntegrityError::OutOfRange);
    }
    Ok(libm::sqrt(chi_square_upper_quantile(2.0 * alpha, 1)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Printed table values (e.g. NIST/SEMATECH e-Handbook 1.3.6.7.4, upper critical values).
    #[test]
    fn quantiles_match_published_table() {
        let table: [(f64, u32, f64); 12] = [
            (0.05, 1, 3.841),
            (0.01, 1, 6.635),
            (0.001, 1, 10.828),
            (0.05, 2, 5.991),
            (0.05, 4, 9.488),
            (0.01, 4, 13.277),
            (0.05, 10, 18.307),
            (0.01, 10, 23.209),
            (0.001, 10, 29.588),
            (0.05, 30, 43.773),
            (0.05, 100, 124.342),
            (0.01, 100, 135.807),
        ];
        for (alpha, dof, expected) in table {
            let x = chi_square_upper_quantile(alpha, dof).unwrap();
            assert!(
                (x - expected).abs() < 1.5e-3,
                "alpha {alpha} dof {dof}: {x}"
            );
        }
    }

    /// Two degrees of freedom have the closed form `Q(x) = exp(-x/2)`, one has
    /// `Q(x) = erfc(sqrt(x/2))`: exact oracles deep into the tails the integrity settings use.
    #[test]
    fn quantiles_match_closed_forms_in_far_tails() {
        for alpha in [0.3, 1e-3, 1e-5, 1e-7, 1e-9, 1e-12] {
            let x2 = chi_square_upper_quantile(alpha, 2).unwrap();
            let exact = -2.0 * libm::log(alpha);
            assert!(
                (x2 - exact).abs() < 1e-9 * exact,
                "{alpha}: {x2} vs {exact}"
            );
            let x1 = chi_square_upper_quantile(alpha, 1).unwrap();
            let q = libm::erfc(libm::sqrt(0.5 * x1));
            assert!((q / alpha - 1.0).abs() < 1e-9, "{alpha}: Q = {q}");
        }
    }

    /// Even degrees of freedom: `Q(x) = e^{-x/2} Σ_{j<k/2} (x/2)^j / j!` (Poisson sum), checked
    /// on both sides of the series/continued-fraction switch.
    #[test]
    fn upper_tail_matches_poisson_sum_for_even_dof() {
        for dof in [4u32, 8, 20] {
            for x in [0.5, 3.0, 9.0, 25.0, 60.0] {
                let half = 0.5 * x;
                let (mut term, mut sum) = (1.0, 1.0);
                for j in 1..(dof / 2) {
                    term *= half / j as f64;
                    sum += term;
                }
                let exact = libm::exp(-half) * sum;
                let q = chi_square_upper_tail(x, dof).unwrap();
                assert!(
                    (q - exact).abs() <= 1e-13 + 1e-12 * exact,
                    "dof {dof} x {x}: {q} vs {exact}"
                );
            }
        }
    }

    /// The HPL factor for the default missed-detection probability, and the normal quantile
    /// against `erfc`.
    #[test]
    fn normal_quantile_inverts_erfc() {
        for alpha in [0.025, 1e-4, 5e-8, 1e-9] {
            let z = normal_upper_quantile(alpha).unwrap();
            let back = 0.5 * libm::erfc(z / core::f64::consts::SQRT_2);
            assert!((back / alpha - 1.0).abs() < 1e-9);
        }
        // Familiar values: 1.959964 for 2.5 %, 5.326724 for 5e-8 (two-sided 1e-7).
        assert!((normal_upper_quantile(0.025).unwrap() - 1.959_964).abs() < 1e-6);
        assert!((normal_upper_quantile(5e-8).unwrap() - 5.326_724).abs() < 1e-6);
    }

    #[test]
    fn bad_arguments_are_errors() {
        assert_eq!(
            chi_square_upper_quantile(0.0, 3),
            Err(IntegrityError::OutOfRange)
        );
        assert_eq!(
            chi_square_upper_quantile(1.0, 3),
            Err(IntegrityError::OutOfRange)
        );
        assert_eq!(
            chi_square_upper_quantile(f64::NAN, 3),
            Err(IntegrityError::NonFinite)
        );
        assert_eq!(
            chi_square_upper_quantile(0.1, 0),
            Err(IntegrityError::OutOfRange)
        );
        assert_eq!(
            chi_square_upper_tail(-1.0, 3),
            Err(IntegrityError::OutOfRange)
        );
        assert_eq!(normal_upper_quantile(0.7), Err(IntegrityError::OutOfRange));
    }
}
