//! RINEX 2.x and 3.x readers for what a single-frequency GPS replay needs: observation files
//! (header, epochs, C/A pseudoranges and Doppler per satellite) and GPS navigation files
//! (LNAV ephemerides and the Klobuchar ionosphere coefficients).
//!
//! Why not georust's `rinex` crate: version 0.24 with the `nav` and `obs` features that reading
//! these files needs locks 308 crates (its `nav` feature brings `anise`, `nalgebra`,
//! `hyperdual`, `hifitime`, `ublox`...), while the records needed here are fixed-column text
//! and the orbit evaluation already lives in `nav_runtime::gnss`. The readers below are small,
//! tested against the real GEONET 0759 files and against hand-written files of both versions,
//! and refuse what they do not read (other versions, Hatanaka compression, truncated records)
//! with the file, line and what to do.

pub mod epochs;
pub mod nav;
pub mod obs;

use std::fmt;
use std::path::{Path, PathBuf};

/// A RINEX file could not be read: where, and what to do about it.
#[derive(Debug, Clone, PartialEq)]
pub struct RinexError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line number (0: the file as a whole).
    pub line: usize,
    /// What is wrong and how to fix it.
    pub message: String,
}

impl fmt::Display for RinexError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "{}: {}", self.path.display(), self.message)
        } else {
            write!(f, "{}:{}: {}", self.path.display(), self.line, self.message)
        }
    }
}

impl std::error::Error for RinexError {}

/// Line-oriented reader with the path and line number every error needs.
pub(crate) struct Lines<'a> {
    path: &'a Path,
    lines: Vec<&'a str>,
    next: usize,
}

impl<'a> Lines<'a> {
    pub(crate) fn new(path: &'a Path, text: &'a str) -> Self {
        Self {
            path,
            lines: text.lines().collect(),
            next: 0,
        }
    }

    /// The next line and its 1-based number, `None` at the end of the file.
    pub(crate) fn next_line(&mut self) -> Option<(usize, &'a str)> {
        let line = self.lines.get(self.next)?;
        self.next += 1;
        Some((self.next, line.trim_end_matches('\r')))
    }

    /// The next line, or an error saying the file ends in the middle of `what`.
    pub(crate) fn require(&mut self, what: &str) -> Result<(usize, &'a str), RinexError> {
        let after = self.next;
        self.next_line().ok_or_else(|| {
            self.error(
                after,
                format!("the file ends inside {what}: it is truncated; get the complete file"),
            )
        })
    }

    pub(crate) fn error(&self, line: usize, message: impl Into<String>) -> RinexError {
        RinexError {
            path: self.path.to_path_buf(),
            line,
            message: message.into(),
        }
    }
}

/// The text of columns `start..start + width` (0-based), shorter or empty past the line's end.
pub(crate) fn columns(line: &str, start: usize, width: usize) -> &str {
    let end = (start + width).min(line.len());
    line.get(start.min(end)..end).unwrap_or("")
}

/// The header label in columns 61-80.
pub(crate) fn label(line: &str) -> &str {
    columns(line, 60, 20).trim()
}

/// A Fortran float field (`D` or `E` exponent); blank is `None`.
pub(crate) fn float_field(line: &str, start: usize, width: usize) -> Result<Option<f64>, String> {
    let text = columns(line, start, width).trim();
    if text.is_empty() {
        return Ok(None);
    }
    let value: f64 = text.replace(['D', 'd'], "E").parse().map_err(|_| {
        format!(
            "columns {}-{}: {text:?} is not a number",
            start + 1,
            start + width
        )
    })?;
    if value.is_finite() {
        Ok(Some(value))
    } else {
        Err(format!(
            "columns {}-{}: {text:?} is not finite",
            start + 1,
            start + width
        ))
    }
}

/// An integer field; blank is an error naming `what`.
pub(crate) fn int_field(line: &str, start: usize, width: usize, what: &str) -> Result<i64, String> {
    let text = columns(line, start, width).trim();
    text.parse().map_err(|_| {
        format!(
            "columns {}-{}: {what} {text:?} is not an integer",
            start + 1,
            start + width
        )
    })
}

/// The RINEX major version and file type letter from the first header line, refusing
/// versions these readers do not implement.
pub(crate) fn version_line(lines: &mut Lines<'_>) -> Result<(u32, char, char), RinexError> {
    let (n, first) = lines.require("the header")?;
    if first.starts_with("1.0") && columns(first, 20, 20).contains("COMPACT RINEX") {
        return Err(lines.error(
            n,
            "Hatanaka-compressed RINEX (CRINEX) is not read: decompress it with CRX2RNX first",
        ));
    }
    if label(first) != "RINEX VERSION / TYPE" {
        return Err(lines.error(
            n,
            "the first line is not a RINEX 'RINEX VERSION / TYPE' header line: is this a RINEX file?",
        ));
    }
    let version = float_field(first, 0, 9)
        .map_err(|m| lines.error(n, m))?
        .ok_or_else(|| lines.error(n, "the RINEX version (columns 1-9) is blank"))?;
    let major = version.floor() as u32;
    if !(major == 2 || major == 3) {
        return Err(lines.error(
            n,
            format!(
                "RINEX version {version:.2} is not supported (2.xx and 3.xx are): convert the file to \
                 RINEX 3.04, e.g. with `gfzrnx -finp FILE -fout OUT -vo 3`"
            ),
        ));
    }
    let file_type = columns(first, 20, 1).chars().next().unwrap_or(' ');
    let system = columns(first, 40, 1).chars().next().unwrap_or(' ');
    Ok((major, file_type, system))
}

/// Read a whole file to text, with the path in the error.
pub(crate) fn read_text(path: &Path) -> Result<String, RinexError> {
    let bytes = std::fs::read(path).map_err(|e| RinexError {
        path: path.to_path_buf(),
        line: 0,
        message: format!("cannot read the file: {e}"),
    })?;
    String::from_utf8(bytes).map_err(|e| RinexError {
        path: path.to_path_buf(),
        line: 0,
        message: format!(
            "not text (byte {} is not UTF-8): a RINEX file is ASCII; is it compressed (.Z, .gz)?",
            e.utf8_error().valid_up_to()
        ),
    })
}

#[cfg(test)]
pub(crate) mod test_files {
    //! The real GEONET 0759 files of ../shared/data and helpers for hand-written files.
    use std::path::PathBuf;

    /// `../shared/data/rinex-geonet-0759/<name>` from the repository root.
    pub fn geonet(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/data/rinex-geonet-0759")
            .join(name)
    }

    /// Write `text` to a fresh temporary file called `name` and return its path.
    pub fn temp_file(name: &str, text: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "nav-replay-test-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields() {
        assert_eq!(float_field("  1.5D+02", 0, 9), Ok(Some(150.0)));
        assert_eq!(float_field("         ", 0, 9), Ok(None));
        assert!(float_field("  1.5X+02", 0, 9)
            .unwrap_err()
            .contains("columns 1-9"));
        assert_eq!(columns("abc", 2, 5), "c");
        assert_eq!(columns("abc", 7, 5), "");
        assert_eq!(int_field(" 12", 0, 3, "PRN"), Ok(12));
        assert!(int_field("   ", 0, 3, "PRN").unwrap_err().contains("PRN"));
    }

    #[test]
    fn versions_other_than_2_and_3_are_refused_with_a_fix() {
        let path = PathBuf::from("x.rnx");
        let v4 = format!(
            "{:<60}RINEX VERSION / TYPE\n",
            "     4.00           OBSERVATION DATA    M"
        );
        let mut lines = Lines::new(&path, &v4);
        let e = version_line(&mut lines).unwrap_err();
        assert_eq!(e.line, 1);
        assert!(
            e.message.contains("4.00 is not supported") && e.message.contains("gfzrnx"),
            "{e}"
        );
        let crx = format!(
            "{:<60}CRINEX VERS   / TYPE\n",
            "1.0                 COMPACT RINEX FORMAT"
        );
        let e = version_line(&mut Lines::new(&path, &crx)).unwrap_err();
        assert!(e.message.contains("CRX2RNX"), "{e}");
        let e = version_line(&mut Lines::new(&path, "hello\n")).unwrap_err();
        assert!(e.message.contains("is this a RINEX file"), "{e}");
        let e = version_line(&mut Lines::new(&path, "")).unwrap_err();
        assert!(e.message.contains("truncated"), "{e}");
    }
}
