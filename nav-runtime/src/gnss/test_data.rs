//! Test-only access to the recorded GEONET station 0759 data (RTKLIB's test set, see
//! `../shared/data/README.md`): an ad hoc RINEX 2.10 navigation/observation reader good enough
//! for that one file pair, plus two PRN 3 ephemerides copied by hand from the navigation file.
//! (A real RINEX importer belongs to a later issue; this one only has to feed the tests.)

extern crate std;

use super::ephemeris::GpsEphemeris;
use super::KlobucharParameters;
use std::string::String;
use std::vec::Vec;

/// Folder of the GEONET 0759 files, relative to this crate.
pub fn data_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/rinex-geonet-0759")
}

fn read(name: &str) -> String {
    let path = data_dir().join(name);
    std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("test data {} missing: {e}", path.display()))
}

/// Parse a RINEX `D`-exponent float field; blank means 0.
fn field(line: &str, start: usize, width: usize) -> f64 {
    let end = (start + width).min(line.len());
    if start >= end {
        return 0.0;
    }
    let s = line[start..end].trim().replace(['D', 'd'], "E");
    if s.is_empty() {
        0.0
    } else {
        s.parse().unwrap_or_else(|e| panic!("bad field {s:?}: {e}"))
    }
}

/// Days from 1970-01-01 to a civil date (proleptic Gregorian), H. Hinnant's algorithm.
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// GPS time of week of a calendar epoch given in GPS time (RINEX 2 two-digit year).
pub fn gps_time_of_week(yy: i64, month: i64, day: i64, hour: i64, minute: i64, sec: f64) -> f64 {
    let year = if yy < 80 { 2000 + yy } else { 1900 + yy };
    let days = days_from_civil(year, month, day) - days_from_civil(1980, 1, 6);
    let day_of_week = days.rem_euclid(7);
    (day_of_week * 86_400 + hour * 3_600 + minute * 60) as f64 + sec
}

/// Everything the tests need from the navigation file.
pub struct Navigation {
    /// The ION ALPHA / ION BETA header parameters.
    pub klobuchar: KlobucharParameters,
    /// Every ephemeris record.
    pub ephemerides: Vec<GpsEphemeris>,
}

impl Navigation {
    /// The ephemeris of `prn` whose toe is nearest to `t`.
    pub fn nearest(&self, prn: u8, t: f64) -> Option<&GpsEphemeris> {
        self.ephemerides
            .iter()
            .filter(|e| e.prn == prn)
            .min_by(|a, b| {
                (a.toe_s - t)
                    .abs()
                    .partial_cmp(&(b.toe_s - t).abs())
                    .unwrap_or(core::cmp::Ordering::Equal)
            })
    }
}

/// Read `07590920.05n`.
pub fn geonet_navigation() -> Navigation {
    let text = read("07590920.05n");
    let mut lines = text.lines();
    let mut alpha = [0.0; 4];
    let mut beta = [0.0; 4];
    for line in lines.by_ref() {
        let label = line.get(60..).unwrap_or("").trim();
        if label == "ION ALPHA" || label == "ION BETA" {
            let mut v = [0.0; 4];
            for (i, x) in v.iter_mut().enumerate() {
                *x = field(line, 2 + 12 * i, 12);
            }
            if label == "ION ALPHA" {
                alpha = v;
            } else {
                beta = v;
            }
        }
        if label == "END OF HEADER" {
            break;
        }
    }
    let body: Vec<&str> = lines.collect();
    let mut ephemerides = Vec::new();
    for rec in body.chunks(8) {
        if rec.len() < 8 {
            break;
        }
        let l0 = rec[0];
        let prn = l0[0..2].trim().parse::<u8>().expect("PRN");
        let int = |s: &str| s.trim().parse::<i64>().expect("epoch field");
        let toc = gps_time_of_week(
            int(&l0[3..5]),
            int(&l0[6..8]),
            int(&l0[9..11]),
            int(&l0[12..14]),
            int(&l0[15..17]),
            field(l0, 17, 5),
        );
        let orbit = |k: usize, j: usize| field(rec[k], 3 + 19 * j, 19);
        ephemerides.push(GpsEphemeris {
            prn,
            week: orbit(5, 2) as u16,
            toc_s: toc,
            af0: field(l0, 22, 19),
            af1: field(l0, 41, 19),
            af2: field(l0, 60, 19),
            iode: orbit(1, 0) as u16,
            crs: orbit(1, 1),
            delta_n: orbit(1, 2),
            m0: orbit(1, 3),
            cuc: orbit(2, 0),
            eccentricity: orbit(2, 1),
            cus: orbit(2, 2),
            sqrt_a: orbit(2, 3),
            toe_s: orbit(3, 0),
            cic: orbit(3, 1),
            omega0: orbit(3, 2),
            cis: orbit(3, 3),
            i0: orbit(4, 0),
            crc: orbit(4, 1),
            argument_of_perigee: orbit(4, 2),
            omega_dot: orbit(4, 3),
            idot: orbit(5, 0),
            tgd_s: orbit(6, 2),
            health: orbit(6, 1) as u16,
        });
    }
    Navigation {
        klobuchar: KlobucharParameters { alpha, beta },
        ephemerides,
    }
}

/// One observation epoch: time of week and `(prn, C1 pseudorange in m)` pairs.
pub struct ObservationEpoch {
    /// Receiver time tag, GPS seconds of week.
    pub time_s: f64,
    /// C/A code pseudoranges.
    pub c1: Vec<(u8, f64)>,
}

/// Read the epochs of `07590920.05o` (the file's observation types are L1 C1 L2 P2, one line
/// of observations per satellite; the reader relies on that).
pub fn geonet_observations() -> Vec<ObservationEpoch> {
    let text = read("07590920.05o");
    let mut lines = text.lines();
    for line in lines.by_ref() {
        if line.get(60..).unwrap_or("").trim() == "END OF HEADER" {
            break;
        }
    }
    let mut epochs = Vec::new();
    while let Some(head) = lines.next() {
        if head.trim().is_empty() {
            continue;
        }
        let int = |s: &str| s.trim().parse::<i64>().expect("epoch field");
        let count = int(&head[29..32]) as usize;
        // Event flags 2-5 are followed by `count` header/comment lines, not observations
        // (this file has three "RINEX FILE SPLICE" comments).
        let flag = head.as_bytes()[28];
        if (b'2'..=b'5').contains(&flag) {
            for _ in 0..count {
                lines.next();
            }
            continue;
        }
        let time = gps_time_of_week(
            int(&head[1..3]),
            int(&head[4..6]),
            int(&head[7..9]),
            int(&head[10..12]),
            int(&head[13..15]),
            field(head, 15, 11),
        );
        let mut sats = String::from(&head[32..]);
        while sats.trim().len() < 3 * count {
            sats.push_str(&lines.next().expect("satellite continuation")[32..]);
        }
        let mut c1 = Vec::new();
        for k in 0..count {
            let id = &sats[3 * k..3 * k + 3];
            let obs = lines.next().expect("observation line");
            if id.starts_with('G') || id.starts_with(' ') {
                let prn = id[1..].trim().parse::<u8>().expect("prn");
                let value = field(obs, 16, 14);
                if value != 0.0 {
                    c1.push((prn, value));
                }
            }
        }
        epochs.push(ObservationEpoch { time_s: time, c1 });
    }
    epochs
}

/// Surveyed ECEF position of the station from `truth.txt` (last non-comment line).
pub fn geonet_truth_ecef() -> [f64; 3] {
    let text = read("truth.txt");
    let line = text
        .lines()
        .rfind(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty())
        .expect("truth line");
    let v: Vec<f64> = line
        .split_whitespace()
        .map(|s| s.parse().expect("truth"))
        .collect();
    [v[0], v[1], v[2]]
}

/// RTKLIB's single-point solutions (broadcast iono, Saastamoinen, 15 deg mask) from
/// `spp_brdc_saas_0759.pos`: (GPS time of week, latitude deg, longitude deg, height m).
pub fn rtklib_solutions() -> Vec<(f64, f64, f64, f64)> {
    read("spp_brdc_saas_0759.pos")
        .lines()
        .filter(|l| !l.starts_with('%') && !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .take(5)
                .map(|s| s.parse().expect("pos field"))
                .collect();
            (v[1], v[2], v[3], v[4])
        })
        .collect()
}

/// PRN 3, record with toc 2005-04-02 00:00:00 (toe 518400 s) of `07590920.05n`, copied by hand
/// so that the ephemeris tests also pin the parser.
pub fn prn3_toe_518400() -> GpsEphemeris {
    GpsEphemeris {
        prn: 3,
        week: 1316,
        toc_s: 518_400.0,
        af0: 9.673088788990e-05,
        af1: 3.069544618480e-12,
        af2: 0.0,
        iode: 83,
        crs: 1.968750000000e+01,
        delta_n: 5.376652456590e-09,
        m0: 2.471116819930e+00,
        cuc: 1.018866896630e-06,
        eccentricity: 6.735791102980e-03,
        cus: 7.564201951030e-06,
        sqrt_a: 5.153730749130e+03,
        toe_s: 5.184e5,
        cic: -1.005828380580e-07,
        omega0: 5.354931929380e-01,
        cis: -6.519258022310e-08,
        i0: 9.274337998890e-01,
        crc: 2.158750000000e+02,
        argument_of_perigee: 6.038989687590e-01,
        omega_dot: -8.278916219240e-09,
        idot: -1.525063547670e-10,
        tgd_s: -4.190951585770e-09,
        health: 0,
    }
}

/// PRN 3, record with toc 2005-04-02 02:00:00 (toe 525600 s) of `07590920.05n`.
pub fn prn3_toe_525600() -> GpsEphemeris {
    GpsEphemeris {
        prn: 3,
        week: 1316,
        toc_s: 525_600.0,
        af0: 9.675230830910e-05,
        af1: 3.069544618480e-12,
        af2: 0.0,
        iode: 84,
        crs: 1.865625000000e+01,
        delta_n: 5.365223376690e-09,
        m0: -2.761934047060e+00,
        cuc: 9.462237358090e-07,
        eccentricity: 6.735803675840e-03,
        cus: 7.532536983490e-06,
        sqrt_a: 5.153730754850e+03,
        toe_s: 5.256e5,
        cic: -1.490116119380e-08,
        omega0: 5.354335995070e-01,
        cis: -9.499490261080e-08,
        i0: 9.274327714580e-01,
        crc: 2.173437500000e+02,
        argument_of_perigee: 6.039165179240e-01,
        omega_dot: -8.276773044710e-09,
        idot: -1.303625679630e-10,
        tgd_s: -4.190951585770e-09,
        health: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parser_reads_the_hand_copied_records_identically() {
        let nav = geonet_navigation();
        let parsed: Vec<&GpsEphemeris> = nav.ephemerides.iter().filter(|e| e.prn == 3).collect();
        assert!(parsed.contains(&&prn3_toe_518400()));
        assert!(parsed.contains(&&prn3_toe_525600()));
        assert_eq!(
            nav.klobuchar.alpha,
            [1.1180e-08, 1.4900e-08, -5.9600e-08, -5.9600e-08]
        );
        assert_eq!(
            nav.klobuchar.beta,
            [8.8060e+04, 1.6380e+04, -1.9660e+05, -1.3110e+05]
        );
    }

    #[test]
    fn observation_reader_sees_120_epochs_starting_at_518400() {
        let obs = geonet_observations();
        assert_eq!(obs.len(), 120);
        assert_eq!(obs[0].time_s, 518_400.0);
        // The receiver's time tags carry its clock offset, here up to 5 ms.
        assert!((obs[119].time_s - 521_970.0).abs() < 0.01);
        assert_eq!(obs[0].c1.len(), 8);
        assert_eq!(obs[0].c1[0], (3, 24_767_686.375));
    }
}
