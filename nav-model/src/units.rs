//! Units of parameter values: datasheet figures are written in the units their source uses
//! (`deg/h`, `deg/sqrt(h)`, `mg`, `ppm`, `ug/sqrt(Hz)`) and converted once to SI here, so that
//! every expression computes in SI.
//!
//! A unit is a product of factors separated by `*` or `/`, each a known unit name, optionally
//! raised to an integer power (`s^2`) or wrapped in `sqrt(...)`. `1` (or an empty string) is
//! dimensionless. Known names:
//!
//! | name | SI value | | name | SI value |
//! |---|---|---|---|---|
//! | `m`, `km` | 1, 1000 | | `s`, `min`, `h` | 1, 60, 3600 |
//! | `rad`, `deg`, `arcsec` | 1, pi/180, pi/648000 | | `Hz` | 1/s |
//! | `g`, `mg`, `ug` | 9.80665 m/s^2 and its 10^-3, 10^-6 | | `ppm`, `%` | 1e-6, 0.01 |
//! | `px` | 1 (pixels) | | `ns` | 1e-9 s |
//! | `cycle` | 1 (a revolution count, e.g. in `cycle/s`) | | `1` | 1 |

/// Multiply a value in `unit` by the returned factor to get SI.
///
/// Errors name the offending piece and list the known units.
pub fn si_factor(unit: &str) -> Result<f64, String> {
    let unit = unit.trim();
    if unit.is_empty() || unit == "1" {
        return Ok(1.0);
    }
    let mut factor = 1.0;
    let mut dividing = false;
    let mut rest = unit;
    loop {
        let (piece, sep, tail) = split_factor(rest)?;
        let value = factor_value(piece.trim())?;
        if dividing {
            factor /= value;
        } else {
            factor *= value;
        }
        match sep {
            None => break,
            Some(c) => {
                dividing = c == '/';
                rest = tail;
            }
        }
    }
    Ok(factor)
}

/// Split off the first factor at a top-level `*` or `/` (not inside parentheses).
fn split_factor(s: &str) -> Result<(&str, Option<char>, &str), String> {
    let mut depth = 0i32;
    for (i, c) in s.char_indices() {
        match c {
            '(' => depth += 1,
            ')' => depth -= 1,
            '*' | '/' if depth == 0 => return Ok((&s[..i], Some(c), &s[i + 1..])),
            _ => {}
        }
    }
    if depth != 0 {
        return Err(format!("unbalanced parentheses in unit `{s}`"));
    }
    Ok((s, None, ""))
}

fn factor_value(piece: &str) -> Result<f64, String> {
    if piece.is_empty() {
        return Err("empty factor in unit (two operators in a row?)".into());
    }
    if let Some(inner) = piece
        .strip_prefix("sqrt(")
        .and_then(|p| p.strip_suffix(')'))
    {
        return Ok(si_factor(inner)?.sqrt());
    }
    let (name, power) = match piece.split_once('^') {
        Some((n, p)) => {
            let p: i32 = p
                .trim()
                .parse()
                .map_err(|_| format!("power `{p}` in unit `{piece}` is not an integer"))?;
            (n.trim(), p)
        }
        None => (piece, 1),
    };
    let base = match name {
        "1" => 1.0,
        "m" => 1.0,
        "km" => 1000.0,
        "s" => 1.0,
        "ns" => 1e-9,
        "min" => 60.0,
        "h" => 3600.0,
        "rad" => 1.0,
        "deg" => std::f64::consts::PI / 180.0,
        "arcsec" => std::f64::consts::PI / 648_000.0,
        "Hz" => 1.0,
        "g" => STANDARD_GRAVITY,
        "mg" => STANDARD_GRAVITY * 1e-3,
        "ug" | "µg" => STANDARD_GRAVITY * 1e-6,
        "ppm" => 1e-6,
        "%" => 1e-2,
        "px" => 1.0,
        "cycle" => 1.0,
        other => {
            return Err(format!(
                "unknown unit `{other}`; known units: m km s ns min h rad deg arcsec Hz g mg ug ppm % px cycle 1 \
                 (combine with * / ^ and sqrt(...))"
            ))
        }
    };
    // Hz is 1/s: its SI factor is 1 but it inverts time; the factor alone is what matters here.
    Ok(base.powi(power))
}

/// Standard gravity, the `g` of `mg` and `ug` (CGPM 1901).
pub const STANDARD_GRAVITY: f64 = 9.80665;

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * b.abs().max(1e-300)
    }

    #[test]
    fn datasheet_units() {
        let deg = std::f64::consts::PI / 180.0;
        assert!(close(si_factor("deg/h").unwrap(), deg / 3600.0));
        assert!(close(si_factor("deg/sqrt(h)").unwrap(), deg / 60.0));
        assert!(close(si_factor("mg").unwrap(), 9.80665e-3));
        assert!(close(si_factor("ug/sqrt(Hz)").unwrap(), 9.80665e-6));
        assert!(close(si_factor("m/s^2").unwrap(), 1.0));
        assert!(close(si_factor("m/s/sqrt(h)").unwrap(), 1.0 / 60.0));
        assert!(close(si_factor("ppm").unwrap(), 1e-6));
        assert!(close(si_factor("").unwrap(), 1.0));
    }

    #[test]
    fn bad_units_say_why() {
        assert!(si_factor("furlong")
            .unwrap_err()
            .contains("unknown unit `furlong`"));
        assert!(si_factor("m//s").unwrap_err().contains("empty factor"));
        assert!(si_factor("s^x").unwrap_err().contains("not an integer"));
        assert!(si_factor("sqrt(h").unwrap_err().contains("unbalanced"));
    }
}
