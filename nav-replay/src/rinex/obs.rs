//! Observation files, RINEX 2.x and 3.x: header (marker, approximate position, observation
//! types, time system) and epochs with the GPS L1 C/A pseudorange and Doppler of each
//! satellite (RINEX 2 `C1`/`D1`, RINEX 3 `C1C`/`D1C`). Satellites of other systems are counted
//! and skipped; event records (flags 2-6) are skipped; epochs out of time order are skipped
//! and listed.

use super::{columns, float_field, int_field, label, read_text, version_line, Lines, RinexError};
use crate::time::{four_digit_year, GpsTime};
use std::path::Path;

/// One GPS satellite's L1 C/A observations in an epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SatelliteObservation {
    /// PRN.
    pub prn: u8,
    /// C/A code pseudorange, m.
    pub pseudorange_m: f64,
    /// L1 Doppler, Hz (positive: approaching), if recorded.
    pub doppler_hz: Option<f64>,
}

/// One epoch of an observation file.
#[derive(Clone, Debug, PartialEq)]
pub struct ObservationEpoch {
    /// Receiver time tag (GPS time scale, receiver clock).
    pub time: GpsTime,
    /// Line of the epoch record in the file.
    pub line: usize,
    /// GPS satellites with a C/A pseudorange.
    pub satellites: Vec<SatelliteObservation>,
}

/// What the reader left out, counted.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObservationSkips {
    /// Satellite records of systems other than GPS.
    pub other_systems: usize,
    /// GPS satellite records without a C/A pseudorange.
    pub no_pseudorange: usize,
    /// Event records (flags 2-6: header changes, cycle-slip records).
    pub events: usize,
    /// Lines of epochs whose time is not after the previous epoch's (skipped).
    pub out_of_order_lines: Vec<usize>,
}

/// The contents of an observation file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Observations {
    /// RINEX version (2 or 3).
    pub version: u32,
    /// `MARKER NAME`.
    pub marker: String,
    /// `APPROX POSITION XYZ`, ECEF m, if non-zero.
    pub approx_position_ecef: Option<[f64; 3]>,
    /// `INTERVAL`, s, if given.
    pub interval_s: Option<f64>,
    /// Epochs in file order (strictly increasing times).
    pub epochs: Vec<ObservationEpoch>,
    /// What was left out.
    pub skips: ObservationSkips,
}

/// Read an observation file.
pub fn read_observations(path: &Path) -> Result<Observations, RinexError> {
    let text = read_text(path)?;
    parse_observations(path, &text)
}

/// Where C1 and D1 sit in a satellite's list of observation values.
#[derive(Clone, Copy, Debug, Default)]
struct Slots {
    count: usize,
    code: Option<usize>,
    doppler: Option<usize>,
}

/// Parse the text of an observation file (`path` is only for messages).
pub fn parse_observations(path: &Path, text: &str) -> Result<Observations, RinexError> {
    let mut lines = Lines::new(path, text);
    let (version, file_type, system) = version_line(&mut lines)?;
    if file_type != 'O' {
        return Err(lines.error(
            1,
            format!("this is not an observation file (type {file_type:?}): give the RINEX observation file"),
        ));
    }
    if !matches!(system, 'G' | 'M' | ' ') {
        return Err(lines.error(
            1,
            format!("the file holds system {system:?} only: this replay uses GPS L1 C/A; give a GPS or mixed file"),
        ));
    }
    let mut out = Observations {
        version,
        ..Default::default()
    };
    let mut gps = Slots::default();
    // RINEX 2 "# / TYPES OF OBSERV" and RINEX 3 "SYS / # / OBS TYPES" may continue on
    // following lines: collect the codes, then locate C1 and D1.
    let mut codes: Vec<String> = Vec::new();
    let mut expected = 0usize;
    loop {
        let (n, line) = lines.require("the header (no END OF HEADER)")?;
        let bad = |m: String| lines.error(n, m);
        match label(line) {
            "MARKER NAME" => out.marker = columns(line, 0, 60).trim().to_owned(),
            "APPROX POSITION XYZ" => {
                let mut p = [0.0; 3];
                for (i, v) in p.iter_mut().enumerate() {
                    *v = float_field(line, 14 * i, 14).map_err(bad)?.unwrap_or(0.0);
                }
                if p.iter().any(|v| *v != 0.0) {
                    out.approx_position_ecef = Some(p);
                }
            }
            "INTERVAL" => out.interval_s = float_field(line, 0, 10).map_err(bad)?,
            "# / TYPES OF OBSERV" if version == 2 => {
                if codes.is_empty() {
                    expected =
                        int_field(line, 0, 6, "number of observation types").map_err(bad)? as usize;
                }
                codes.extend(columns(line, 6, 54).split_whitespace().map(str::to_owned));
            }
            "SYS / # / OBS TYPES" if version == 3 => {
                let sys = columns(line, 0, 1);
                if sys == "G" {
                    expected =
                        int_field(line, 3, 3, "number of observation types").map_err(bad)? as usize;
                    codes.clear();
                }
                // Continuation lines have a blank system column; they belong to the last system.
                if sys == "G" || (sys == " " && codes.len() < expected) {
                    codes.extend(columns(line, 7, 53).split_whitespace().map(str::to_owned));
                }
            }
            "TIME OF FIRST OBS" => {
                let ts = columns(line, 48, 3).trim();
                if !(ts.is_empty() || ts == "GPS") {
                    return Err(bad(format!(
                        "time system {ts:?}: only GPS time tags are read; convert the file to GPS time"
                    )));
                }
            }
            "END OF HEADER" => break,
            _ => {}
        }
    }
    if codes.len() != expected || expected == 0 {
        return Err(lines.error(
            0,
            format!(
                "the header declares {expected} GPS observation types but lists {}: corrupt header",
                codes.len()
            ),
        ));
    }
    let (code, doppler) = if version == 2 {
        ("C1", "D1")
    } else {
        ("C1C", "D1C")
    };
    gps.count = codes.len();
    gps.code = codes.iter().position(|c| c == code);
    gps.doppler = codes.iter().position(|c| c == doppler);
    if gps.code.is_none() {
        return Err(lines.error(
            0,
            format!(
                "the file has no {code} (GPS L1 C/A pseudorange) observations: types are {codes:?}"
            ),
        ));
    }
    // Per-system value counts of RINEX 3 records of other systems are not needed: their
    // records are one line each.
    let mut last: Option<(GpsTime, usize)> = None;
    while let Some((n, head)) = lines.next_line() {
        if head.trim().is_empty() {
            continue;
        }
        let epoch = if version == 2 {
            read_epoch2(&mut lines, n, head, gps, &mut out.skips)?
        } else {
            read_epoch3(&mut lines, n, head, gps, &mut out.skips)?
        };
        let Some(epoch) = epoch else { continue };
        if let Some((t, _)) = last {
            if epoch.time.0 <= t.0 {
                out.skips.out_of_order_lines.push(n);
                continue;
            }
        }
        last = Some((epoch.time, n));
        out.epochs.push(epoch);
    }
    Ok(out)
}

/// Epoch flag, satellite count and (except for event records, whose time may be blank) the
/// time of an epoch record, or what is wrong with it.
fn epoch_fields(head: &str, version: u32) -> Result<(u8, usize, Option<GpsTime>), String> {
    let (flag_col, count_col, rest) = if version == 2 {
        (28, 29, 3)
    } else {
        (31, 32, 6)
    };
    let flag = int_field(head, flag_col, 1, "epoch flag")?;
    let count = int_field(head, count_col, 3, "number of satellites")?;
    if !(0..=6).contains(&flag) || count < 0 {
        return Err(format!(
            "epoch flag {flag} / satellite count {count} out of range"
        ));
    }
    if (2..=5).contains(&flag) {
        return Ok((flag as u8, count as usize, None));
    }
    let year = if version == 2 {
        four_digit_year(int_field(head, 0, 3, "year")?)
    } else {
        int_field(head, 1, 5, "year")?
    };
    let month = int_field(head, rest, 3, "month")?;
    let day = int_field(head, rest + 3, 3, "day")?;
    let hour = int_field(head, rest + 6, 3, "hour")?;
    let minute = int_field(head, rest + 9, 3, "minute")?;
    let second = float_field(head, rest + 12, 11)?.ok_or("the seconds field is blank")?;
    let valid = (1..=12).contains(&month)
        && (1..=31).contains(&day)
        && (0..=23).contains(&hour)
        && (0..=59).contains(&minute)
        && (0.0..61.0).contains(&second);
    if !valid {
        return Err(format!(
            "epoch {year}-{month}-{day} {hour}:{minute}:{second} is not a valid time"
        ));
    }
    Ok((
        flag as u8,
        count as usize,
        Some(GpsTime::from_calendar(
            year, month, day, hour, minute, second,
        )),
    ))
}

/// The value in slot `k` of a satellite's observation values (16 columns each, starting at
/// `first`, on a line of `per_line` values).
fn value_of(
    lines_of_sat: &[&str],
    k: usize,
    per_line: usize,
    first: usize,
) -> Result<Option<f64>, String> {
    let line = lines_of_sat.get(k / per_line).copied().unwrap_or("");
    let start = first + 16 * (k % per_line);
    float_field(line, start, 14)
}

fn read_epoch2(
    lines: &mut Lines<'_>,
    n: usize,
    head: &str,
    gps: Slots,
    skips: &mut ObservationSkips,
) -> Result<Option<ObservationEpoch>, RinexError> {
    let (flag, count, time) =
        epoch_fields(head, 2).map_err(|m| lines.error(n, format!("epoch record: {m}")))?;
    let lines_per_sat = gps.count.div_ceil(5);
    if (2..=5).contains(&flag) {
        for _ in 0..count {
            lines.require(&format!("the event record at line {n}"))?;
        }
        skips.events += 1;
        return Ok(None);
    }
    // The satellite list: 12 per line from column 33, continued on following lines.
    let mut ids = columns(head, 32, 36).to_owned();
    while ids.len() < 3 * count {
        let (_, more) = lines.require(&format!("the satellite list of the epoch at line {n}"))?;
        ids.push_str(&format!("{:<36}", columns(more, 32, 36)));
    }
    let mut satellites = Vec::new();
    for i in 0..count {
        let id = columns(&ids, 3 * i, 3);
        let mut sat_lines = Vec::with_capacity(lines_per_sat);
        for _ in 0..lines_per_sat {
            sat_lines.push(lines.require(&format!("the observations of the epoch at line {n}"))?);
        }
        if flag == 6 {
            continue;
        }
        let system = id.chars().next().unwrap_or(' ');
        if !(system == 'G' || system == ' ') {
            skips.other_systems += 1;
            continue;
        }
        let prn = int_field(id, 1, 2, "satellite number").map_err(|m| lines.error(n, m))?;
        let texts: Vec<&str> = sat_lines.iter().map(|(_, l)| *l).collect();
        let at = sat_lines[0].0;
        let sat = satellite(prn, &texts, gps, 5, 0).map_err(|m| lines.error(at, m))?;
        match sat {
            Some(s) => satellites.push(s),
            None => skips.no_pseudorange += 1,
        }
    }
    if flag == 6 {
        skips.events += 1;
        return Ok(None);
    }
    let time = time.ok_or_else(|| lines.error(n, "epoch record without a time"))?;
    Ok(Some(ObservationEpoch {
        time,
        line: n,
        satellites,
    }))
}

fn read_epoch3(
    lines: &mut Lines<'_>,
    n: usize,
    head: &str,
    gps: Slots,
    skips: &mut ObservationSkips,
) -> Result<Option<ObservationEpoch>, RinexError> {
    if !head.starts_with('>') {
        return Err(lines.error(
            n,
            "expected an epoch record starting with '>': the file is corrupt or not RINEX 3",
        ));
    }
    let (flag, count, time) =
        epoch_fields(head, 3).map_err(|m| lines.error(n, format!("epoch record: {m}")))?;
    let mut satellites = Vec::new();
    for _ in 0..count {
        let (m, line) = lines.require(&format!("the epoch at line {n}"))?;
        if (2..=6).contains(&flag) {
            continue;
        }
        if !line.starts_with('G') {
            skips.other_systems += 1;
            continue;
        }
        let prn = int_field(line, 1, 2, "satellite number").map_err(|e| lines.error(m, e))?;
        let sat = satellite(prn, &[line], gps, usize::MAX, 3).map_err(|e| lines.error(m, e))?;
        match sat {
            Some(s) => satellites.push(s),
            None => skips.no_pseudorange += 1,
        }
    }
    if (2..=6).contains(&flag) {
        skips.events += 1;
        return Ok(None);
    }
    let time = time.ok_or_else(|| lines.error(n, "epoch record without a time"))?;
    Ok(Some(ObservationEpoch {
        time,
        line: n,
        satellites,
    }))
}

fn satellite(
    prn: i64,
    texts: &[&str],
    gps: Slots,
    per_line: usize,
    first: usize,
) -> Result<Option<SatelliteObservation>, String> {
    if !(1..=32).contains(&prn) {
        return Err(format!("GPS PRN {prn} is outside 1-32"));
    }
    let code = gps.code.expect("checked after the header");
    let Some(pseudorange_m) = value_of(texts, code, per_line, first)? else {
        return Ok(None);
    };
    if pseudorange_m == 0.0 {
        return Ok(None);
    }
    let doppler_hz = match gps.doppler {
        Some(k) => value_of(texts, k, per_line, first)?,
        None => None,
    };
    Ok(Some(SatelliteObservation {
        prn: prn as u8,
        pseudorange_m,
        doppler_hz,
    }))
}

#[cfg(test)]
mod tests {
    use super::super::test_files::{geonet, temp_file};
    use super::*;

    /// The GEONET 0759 file: 120 epochs at 30 s from 2005-04-02 00:00:00 GPST (README of
    /// ../shared/data), 7-9 satellites, the first epoch's values read off lines 18-26.
    #[test]
    fn geonet_observation_file() {
        let obs = read_observations(&geonet("07590920.05o")).unwrap();
        assert_eq!(obs.version, 2);
        assert_eq!(obs.marker, "0759");
        assert_eq!(
            obs.approx_position_ecef,
            Some([-3976219.5082, 3382372.5671, 3652512.9849])
        );
        assert_eq!(obs.interval_s, Some(30.0));
        assert_eq!(obs.epochs.len(), 120);
        let first = &obs.epochs[0];
        assert_eq!(first.time, GpsTime::from_week_tow(1316, 518_400.0));
        let prns: Vec<u8> = first.satellites.iter().map(|s| s.prn).collect();
        assert_eq!(prns, [3, 7, 8, 11, 19, 20, 24, 28]);
        assert_eq!(first.satellites[0].pseudorange_m, 24767686.375);
        assert_eq!(first.satellites[7].pseudorange_m, 21543408.487);
        assert!(first.satellites.iter().all(|s| s.doppler_hz.is_none()));
        let last = obs.epochs.last().unwrap();
        assert!((last.time.0 - GpsTime::from_week_tow(1316, 521_970.0).0).abs() < 0.01);
        for w in obs.epochs.windows(2) {
            // 30 s apart, plus the receiver clock's millisecond steps of the time tag.
            let dt = w[1].time.0 - w[0].time.0;
            assert!((dt - 30.0).abs() < 0.0015, "{dt}");
        }
        assert!(obs
            .epochs
            .iter()
            .all(|e| (7..=9).contains(&e.satellites.len())));
        assert_eq!(obs.skips.out_of_order_lines, Vec::<usize>::new());
        assert_eq!(
            obs.skips.events, 3,
            "the file's three RINEX FILE SPLICE comments"
        );
    }

    /// The same first epoch written as RINEX 3.04 (with a Doppler column and a Galileo
    /// satellite) decodes to the same satellites.
    #[test]
    fn rinex3_epoch() {
        let mut text = format!(
            "{:<60}RINEX VERSION / TYPE\n",
            "     3.04           OBSERVATION DATA    M"
        );
        text.push_str(&format!(
            "{:<60}SYS / # / OBS TYPES\n",
            "G    3 C1C L1C D1C"
        ));
        text.push_str(&format!("{:<60}SYS / # / OBS TYPES\n", "E    1 C1C"));
        text.push_str(&format!(
            "{:<60}TIME OF FIRST OBS\n",
            "  2005     4     2     0     0    0.0000000     GPS"
        ));
        text.push_str(&format!("{:<60}END OF HEADER\n", ""));
        text.push_str("> 2005 04 02 00 00  0.0000000  0  3\n");
        text.push_str("G03  24767686.375   130063000.123      -1234.567\n");
        text.push_str("E11  23000000.000\n");
        text.push_str("G07  24361933.475\n");
        let obs = parse_observations(Path::new("v3.rnx"), &text).unwrap();
        assert_eq!(obs.version, 3);
        assert_eq!(obs.epochs.len(), 1);
        let e = &obs.epochs[0];
        assert_eq!(e.time, GpsTime::from_week_tow(1316, 518_400.0));
        assert_eq!(e.satellites.len(), 2);
        assert_eq!(e.satellites[0].pseudorange_m, 24767686.375);
        assert_eq!(e.satellites[0].doppler_hz, Some(-1234.567));
        assert_eq!(e.satellites[1].prn, 7);
        assert_eq!(e.satellites[1].doppler_hz, None);
        assert_eq!(obs.skips.other_systems, 1);
        let path = temp_file("v3.o", &text);
        assert_eq!(read_observations(&path).unwrap(), obs);
    }

    #[test]
    fn bad_files_are_errors_or_counted_skips() {
        let full = std::fs::read_to_string(geonet("07590920.05o")).unwrap();
        let lines: Vec<&str> = full.lines().collect();
        // Truncated inside the last epoch (the file ends with an event record of 2 lines).
        let cut = lines[..lines.len() - 4].join("\n");
        let e = parse_observations(Path::new("cut.o"), &cut)
            .map(|o| o.epochs.len())
            .unwrap_err();
        assert!(e.message.contains("truncated"), "{e}");
        // A corrupt pseudorange names its line.
        let corrupt = full.replacen("24767686.375", "2476768#.375", 1);
        let e = parse_observations(Path::new("bad.o"), &corrupt).unwrap_err();
        assert!(e.message.contains("not a number"), "{e}");
        assert_eq!(
            e.line,
            corrupt
                .lines()
                .position(|l| l.contains("2476768#"))
                .unwrap()
                + 1
        );
        // Swap the first two epochs (each 9 lines): the second is now out of order and skipped.
        let header_end = lines
            .iter()
            .position(|l| l.contains("END OF HEADER"))
            .unwrap()
            + 1;
        let mut swapped: Vec<&str> = lines[..header_end].to_vec();
        swapped.extend(&lines[header_end + 9..header_end + 18]);
        swapped.extend(&lines[header_end..header_end + 9]);
        swapped.extend(&lines[header_end + 18..]);
        let obs = parse_observations(Path::new("swap.o"), &swapped.join("\n")).unwrap();
        assert_eq!(obs.epochs.len(), 119);
        assert_eq!(obs.skips.out_of_order_lines, vec![header_end + 10]);
        // A navigation file given as observations.
        let e = read_observations(&geonet("07590920.05n"))
            .map(|o| o.epochs.len())
            .unwrap_err();
        assert!(e.message.contains("not an observation file"), "{e}");
        // Binary garbage.
        let path = temp_file("garbage.o", "");
        std::fs::write(&path, [0xffu8, 0xfe, 0x00, 0x12]).unwrap();
        let e = read_observations(&path).unwrap_err();
        assert!(e.message.contains("not text"), "{e}");
    }
}
