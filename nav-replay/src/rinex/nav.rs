//! GPS navigation files (RINEX 2 `N`, RINEX 3 `N` with system `G` or `M`): LNAV ephemerides and
//! the broadcast Klobuchar ionosphere. Records of other systems in a mixed RINEX 3 file are
//! skipped and counted.

use super::{columns, float_field, int_field, label, read_text, version_line, Lines, RinexError};
use crate::time::{four_digit_year, GpsTime};
use nav_runtime::gnss::ephemeris::MAX_EPHEMERIS_AGE_S;
use nav_runtime::gnss::{GpsEphemeris, KlobucharParameters};
use std::path::Path;

/// One broadcast ephemeris and its reference time on the continuous GPS time scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BroadcastEphemeris {
    /// The elements, as nav-runtime evaluates them.
    pub ephemeris: GpsEphemeris,
    /// `toe` as a full GPS time (week from the record).
    pub toe: GpsTime,
}

/// Why no ephemeris was found for a satellite at a time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EphemerisLookup {
    /// The navigation file has no record of this PRN at all.
    NoRecord,
    /// Records exist, but none healthy within the 2 h fit interval of the time.
    NoneInFit {
        /// |t - toe| of the nearest healthy record, s (infinite if none is healthy).
        nearest_s: f64,
    },
}

/// The contents of a GPS navigation file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Navigation {
    /// RINEX version (2 or 3).
    pub version: u32,
    /// `ION ALPHA` / `ION BETA` (RINEX 2) or `IONOSPHERIC CORR GPSA/GPSB` (RINEX 3), if given.
    pub klobuchar: Option<KlobucharParameters>,
    /// Every GPS record, in file order.
    pub ephemerides: Vec<BroadcastEphemeris>,
    /// Records of other systems skipped (mixed RINEX 3 files).
    pub skipped_other_systems: usize,
}

impl Navigation {
    /// The healthy ephemeris of `prn` whose toe is nearest to `t`, if within the fit interval
    /// ([`MAX_EPHEMERIS_AGE_S`]).
    pub fn select(&self, prn: u8, t: GpsTime) -> Result<&BroadcastEphemeris, EphemerisLookup> {
        let mut any = false;
        let mut best: Option<(&BroadcastEphemeris, f64)> = None;
        for record in self.ephemerides.iter().filter(|r| r.ephemeris.prn == prn) {
            any = true;
            if record.ephemeris.health != 0 {
                continue;
            }
            let age = (t.0 - record.toe.0).abs();
            if best.is_none_or(|(_, a)| age < a) {
                best = Some((record, age));
            }
        }
        match best {
            Some((record, age)) if age <= MAX_EPHEMERIS_AGE_S => Ok(record),
            Some((_, age)) => Err(EphemerisLookup::NoneInFit { nearest_s: age }),
            None if any => Err(EphemerisLookup::NoneInFit {
                nearest_s: f64::INFINITY,
            }),
            None => Err(EphemerisLookup::NoRecord),
        }
    }
}

/// Read a GPS navigation file.
pub fn read_navigation(path: &Path) -> Result<Navigation, RinexError> {
    let text = read_text(path)?;
    parse_navigation(path, &text)
}

/// Parse the text of a GPS navigation file (`path` is only for messages).
pub fn parse_navigation(path: &Path, text: &str) -> Result<Navigation, RinexError> {
    let mut lines = Lines::new(path, text);
    let (version, file_type, system) = version_line(&mut lines)?;
    let gps_file = match version {
        2 => file_type == 'N',
        _ => file_type == 'N' && matches!(system, 'G' | 'M' | ' '),
    };
    if !gps_file {
        return Err(lines.error(
            1,
            format!(
                "this is not a GPS navigation file (type {file_type:?}, system {system:?}): \
                 give the GPS (or mixed RINEX 3) navigation file"
            ),
        ));
    }
    let mut nav = Navigation {
        version,
        ..Default::default()
    };
    let (mut alpha, mut beta) = (None, None);
    loop {
        let (n, line) = lines.require("the header (no END OF HEADER)")?;
        let four = |start: usize, width: usize, offset: usize| -> Result<[f64; 4], RinexError> {
            let mut v = [0.0; 4];
            for (i, x) in v.iter_mut().enumerate() {
                *x = float_field(line, start + width * i, width + offset)
                    .map_err(|m| lines.error(n, m))?
                    .unwrap_or(0.0);
            }
            Ok(v)
        };
        match label(line) {
            "ION ALPHA" => alpha = Some(four(2, 12, 0)?),
            "ION BETA" => beta = Some(four(2, 12, 0)?),
            "IONOSPHERIC CORR" => match columns(line, 0, 4) {
                "GPSA" => alpha = Some(four(5, 12, 0)?),
                "GPSB" => beta = Some(four(5, 12, 0)?),
                _ => {}
            },
            "END OF HEADER" => break,
            _ => {}
        }
    }
    if let (Some(alpha), Some(beta)) = (alpha, beta) {
        nav.klobuchar = Some(KlobucharParameters { alpha, beta });
    }
    while let Some((n, first)) = lines.next_line() {
        if first.trim().is_empty() {
            continue;
        }
        let (system, orbit_lines) = if version == 2 {
            ('G', 7)
        } else {
            let s = first.chars().next().unwrap_or(' ');
            // RINEX 3.04 table A5/A7...: GLONASS and SBAS records have 3 orbit lines, the others 7.
            (s, if matches!(s, 'R' | 'S') { 3 } else { 7 })
        };
        let mut record = vec![(n, first)];
        for _ in 0..orbit_lines {
            record.push(lines.require(&format!("the navigation record starting at line {n}"))?);
        }
        if system != 'G' {
            nav.skipped_other_systems += 1;
            continue;
        }
        let parsed =
            parse_gps_record(version, &record).map_err(|(line, m)| lines.error(line, m))?;
        nav.ephemerides.push(parsed);
    }
    Ok(nav)
}

/// One GPS LNAV record (first line + 7 orbit lines), RINEX 2.11 table A4 / RINEX 3.04 table A6.
fn parse_gps_record(
    version: u32,
    record: &[(usize, &str)],
) -> Result<BroadcastEphemeris, (usize, String)> {
    let (n0, l0) = record[0];
    let at = |line: usize, m: String| (line, m);
    let (prn, epoch, clock_start) = if version == 2 {
        let int = |s, w, what| int_field(l0, s, w, what).map_err(|m| at(n0, m));
        let prn = int(0, 2, "PRN")?;
        let epoch = (
            four_digit_year(int(2, 3, "year")?),
            int(5, 3, "month")?,
            int(8, 3, "day")?,
            int(11, 3, "hour")?,
            int(14, 3, "minute")?,
            float_field(l0, 17, 5)
                .map_err(|m| at(n0, m))?
                .unwrap_or(0.0),
        );
        (prn, epoch, 22)
    } else {
        let int = |s, w, what| int_field(l0, s, w, what).map_err(|m| at(n0, m));
        let prn = int(1, 2, "PRN")?;
        let epoch = (
            int(4, 4, "year")?,
            int(9, 2, "month")?,
            int(12, 2, "day")?,
            int(15, 2, "hour")?,
            int(18, 2, "minute")?,
            int(21, 2, "second")? as f64,
        );
        (prn, epoch, 23)
    };
    if !(1..=32).contains(&prn) {
        return Err(at(n0, format!("GPS PRN {prn} is outside 1-32")));
    }
    let orbit_start = if version == 2 { 3 } else { 4 };
    let value = |k: usize, j: usize, what: &str| -> Result<f64, (usize, String)> {
        let (n, line) = record[k];
        let start = if k == 0 { clock_start } else { orbit_start } + 19 * j;
        float_field(line, start, 19)
            .map_err(|m| at(n, m))?
            .ok_or_else(|| {
                at(
                    n,
                    format!("{what} (columns {}-{}) is blank", start + 1, start + 19),
                )
            })
    };
    let week = value(5, 2, "GPS week")?;
    if !(0.0..10_000.0).contains(&week) {
        return Err(at(record[5].0, format!("GPS week {week} is not plausible")));
    }
    let toe_s = value(3, 0, "toe")?;
    let (y, mo, d, h, mi, s) = epoch;
    let toc = GpsTime::from_calendar(y, mo, d, h, mi, s);
    let ephemeris = GpsEphemeris {
        prn: prn as u8,
        week: week as u16,
        toc_s: toc.time_of_week(),
        af0: value(0, 0, "af0")?,
        af1: value(0, 1, "af1")?,
        af2: value(0, 2, "af2")?,
        iode: value(1, 0, "IODE")? as u16,
        crs: value(1, 1, "Crs")?,
        delta_n: value(1, 2, "delta n")?,
        m0: value(1, 3, "M0")?,
        cuc: value(2, 0, "Cuc")?,
        eccentricity: value(2, 1, "e")?,
        cus: value(2, 2, "Cus")?,
        sqrt_a: value(2, 3, "sqrt(A)")?,
        toe_s,
        cic: value(3, 1, "Cic")?,
        omega0: value(3, 2, "Omega0")?,
        cis: value(3, 3, "Cis")?,
        i0: value(4, 0, "i0")?,
        crc: value(4, 1, "Crc")?,
        argument_of_perigee: value(4, 2, "omega")?,
        omega_dot: value(4, 3, "Omega dot")?,
        idot: value(5, 0, "IDOT")?,
        tgd_s: value(6, 2, "TGD")?,
        health: value(6, 1, "SV health")? as u16,
    };
    if !(ephemeris.sqrt_a > 0.0 && (0.0..1.0).contains(&ephemeris.eccentricity)) {
        return Err(at(
            record[2].0,
            format!(
                "PRN {prn}: sqrt(A) {} or e {} outside the physical range: corrupt record",
                ephemeris.sqrt_a, ephemeris.eccentricity
            ),
        ));
    }
    Ok(BroadcastEphemeris {
        ephemeris,
        toe: GpsTime::from_week_tow(week as u32, toe_s),
    })
}

#[cfg(test)]
mod tests {
    use super::super::test_files::{geonet, temp_file};
    use super::*;

    /// The GEONET 0759 file against values read off it by eye: its ION ALPHA/BETA header and
    /// the first PRN 3 record (line 13-20: toc 2005-04-02 00:00, af0 9.673088788990D-05,
    /// sqrt(A) 5.153730749130D+03, toe 5.184000000000D+05, week 1316).
    #[test]
    fn geonet_navigation_file() {
        let nav = read_navigation(&geonet("07590920.05n")).unwrap();
        assert_eq!(nav.version, 2);
        let k = nav.klobuchar.unwrap();
        assert_eq!(k.alpha, [1.1180e-08, 1.4900e-08, -5.9600e-08, -5.9600e-08]);
        assert_eq!(k.beta, [8.8060e+04, 1.6380e+04, -1.9660e+05, -1.3110e+05]);
        let prn3 = nav
            .ephemerides
            .iter()
            .find(|e| e.ephemeris.prn == 3)
            .unwrap();
        assert_eq!(prn3.ephemeris.toc_s, 518_400.0);
        assert_eq!(prn3.ephemeris.af0, 9.673088788990e-05);
        assert_eq!(prn3.ephemeris.sqrt_a, 5.153730749130e+03);
        assert_eq!(prn3.ephemeris.toe_s, 518_400.0);
        assert_eq!(prn3.ephemeris.week, 1316);
        assert_eq!(prn3.ephemeris.iode, 83);
        assert_eq!(prn3.toe, GpsTime::from_week_tow(1316, 518_400.0));
        // Every record of the file: 95 314 bytes of 8-line records after an 11-line header.
        let records = text_records(&geonet("07590920.05n"));
        assert_eq!(nav.ephemerides.len(), records);
        // Selection: nearest toe, within 2 h, healthy.
        let t = GpsTime::from_week_tow(1316, 519_000.0);
        assert_eq!(nav.select(3, t).unwrap().ephemeris.toe_s, 518_400.0);
        assert_eq!(nav.select(33, t), Err(EphemerisLookup::NoRecord));
        let late = GpsTime::from_week_tow(1317, 300_000.0);
        assert!(matches!(
            nav.select(3, late),
            Err(EphemerisLookup::NoneInFit { .. })
        ));
    }

    fn text_records(path: &Path) -> usize {
        let text = std::fs::read_to_string(path).unwrap();
        let body = text.split("END OF HEADER").nth(1).unwrap();
        body.lines().filter(|l| !l.trim().is_empty()).count() / 8
    }

    fn header3(extra: &str) -> String {
        let mut s = format!(
            "{:<60}RINEX VERSION / TYPE\n",
            "     3.04           N: GNSS NAV DATA    M: MIXED"
        );
        s.push_str(extra);
        s.push_str(&format!("{:<60}END OF HEADER\n", ""));
        s
    }

    /// A RINEX 3 record written from the RINEX 2 one above (same numbers, RINEX 3.04 table A6
    /// layout), plus a GLONASS record to skip: both versions decode to the same ephemeris.
    #[test]
    fn rinex3_record_equals_the_rinex2_one() {
        let mut text = header3(&format!(
            "{:<60}IONOSPHERIC CORR\n{:<60}IONOSPHERIC CORR\n",
            "GPSA   1.1180D-08  1.4900D-08 -5.9600D-08 -5.9600D-08",
            "GPSB   8.8060D+04  1.6380D+04 -1.9660D+05 -1.3110D+05"
        ));
        text.push_str(
            "R05 2005 04 02 00 15 00 1.234567890123D-05 0.000000000000D+00 5.184000000000D+05\n\
             \x20    1.0D+04 0.0D+00 0.0D+00 0.0D+00\n\
             \x20    1.0D+04 0.0D+00 0.0D+00 1.0D+00\n\
             \x20    1.0D+04 0.0D+00 0.0D+00 0.0D+00\n",
        );
        text.push_str(
            "G03 2005 04 02 00 00 00 9.673088788990D-05 3.069544618480D-12 0.000000000000D+00\n\
             \x20    8.300000000000D+01 1.968750000000D+01 5.376652456590D-09 2.471116819930D+00\n\
             \x20    1.018866896630D-06 6.735791102980D-03 7.564201951030D-06 5.153730749130D+03\n\
             \x20    5.184000000000D+05-1.005828380580D-07 5.354931929380D-01-6.519258022310D-08\n\
             \x20    9.274337998890D-01 2.158750000000D+02 6.038989687590D-01-8.278916219240D-09\n\
             \x20   -1.525063547670D-10 1.000000000000D+00 1.316000000000D+03 0.000000000000D+00\n\
             \x20    0.000000000000D+00 0.000000000000D+00-4.190951585770D-09 5.950000000000D+02\n\
             \x20    5.112180000000D+05\n",
        );
        let path = temp_file("v3.rnx", &text);
        let nav3 = read_navigation(&path).unwrap();
        assert_eq!(nav3.skipped_other_systems, 1);
        assert_eq!(nav3.ephemerides.len(), 1);
        let nav2 = read_navigation(&geonet("07590920.05n")).unwrap();
        let prn3 = nav2
            .ephemerides
            .iter()
            .find(|e| e.ephemeris.prn == 3)
            .unwrap();
        assert_eq!(&nav3.ephemerides[0], prn3);
        assert_eq!(nav3.klobuchar, nav2.klobuchar);
    }

    #[test]
    fn truncated_and_corrupt_files_are_errors_with_the_line() {
        let full = std::fs::read_to_string(geonet("07590920.05n")).unwrap();
        // Cut in the middle of the last record.
        let lines: Vec<&str> = full.lines().collect();
        let cut = lines[..lines.len() - 3].join("\n");
        let e = parse_navigation(Path::new("cut.n"), &cut).unwrap_err();
        assert!(e.message.contains("truncated"), "{e}");
        assert!(e.to_string().starts_with("cut.n:"), "{e}");
        // A letter in a number.
        let corrupt = full.replacen("5.153730749130D+03", "5.15373074913XD+03", 1);
        let e = parse_navigation(Path::new("bad.n"), &corrupt).unwrap_err();
        assert!(e.message.contains("not a number"), "{e}");
        let line = corrupt.lines().position(|l| l.contains("XD+03")).unwrap() + 1;
        assert_eq!(e.line, line);
        // An eccentricity of 1.5 is refused, not evaluated.
        let bad_e = full.replacen("6.735791102980D-03", "1.500000000000D+00", 1);
        let e = parse_navigation(Path::new("e.n"), &bad_e).unwrap_err();
        assert!(e.message.contains("corrupt record"), "{e}");
        // A header without END OF HEADER.
        let header_only: String = lines[..5].join("\n");
        let e = parse_navigation(Path::new("h.n"), &header_only).unwrap_err();
        assert!(e.message.contains("END OF HEADER"), "{e}");
        // An observation file given as navigation file.
        let e = read_navigation(&geonet("07590920.05o")).unwrap_err();
        assert!(e.message.contains("not a GPS navigation file"), "{e}");
    }
}
