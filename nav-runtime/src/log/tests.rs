//! navlog round trips, skipping of unknown kinds, and corrupt / truncated / random input
//! (errors with their place, never a panic).

extern crate std;
use std::vec::Vec;

use super::*;
use crate::testing::SplitMix64;

fn header() -> Header {
    Header {
        origin_ecef: Vec3::new(4_000_000.5, 300_000.25, 4_900_000.125),
        ins_init: InsInit {
            time: 0.0,
            latitude: 0.8,
            longitude: 0.07,
            height: 500.0,
            velocity_enu: Vec3::new(30.0, -1.0, 0.5),
            attitude: Quat::new(0.9, 0.1, -0.2, 0.3),
            compensation: SensorCompensation {
                gyro_bias: Vec3::new(1e-6, 2e-6, 3e-6),
                gyro_scale: Vec3::new(1e-4, 0.0, -1e-4),
                accel_bias: Vec3::new(0.01, -0.02, 0.03),
                accel_scale: Vec3::new(0.0, 2e-4, 0.0),
            },
        },
        clock: (12.5, -0.25),
        clock_sigma: Some((10.0, 0.5)),
        prediction: PredictionConfig {
            elevation_mask_rad: 0.17,
            ionosphere: Some(KlobucharParameters {
                alpha: [1e-8, 2e-8, -3e-8, 4e-8],
                beta: [9e4, 1e5, -1e5, 2e5],
            }),
            troposphere: true,
        },
        pseudorange_sigma_m: 3.0,
        pseudorange_rate_sigma_mps: 0.1,
        landmark_mode: LandmarkMode::Combined,
        camera_to_body: Mat3::from_rows([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
        flat_terrain_height_m: Some(120.0),
    }
}

fn state(prn: u8) -> SatelliteState {
    SatelliteState {
        prn,
        time_s: 100_000.0 - 0.07,
        position_ecef_m: Vec3::new(1.5e7, -2.0e7, 8.0e6),
        velocity_ecef_mps: Vec3::new(1000.0, 2000.0, -500.0),
        clock_bias_s: 1e-5,
        clock_drift_s_per_s: 1e-11,
        relativistic_s: 1e-9,
        tgd_s: -5e-9,
    }
}

fn ephemeris(prn: u8) -> GpsEphemeris {
    GpsEphemeris {
        prn,
        week: 2300,
        toc_s: 7200.0,
        af0: 1e-4,
        af1: 1e-12,
        af2: 0.0,
        iode: 42,
        crs: 10.0,
        delta_n: 4e-9,
        m0: 1.0,
        cuc: 1e-6,
        eccentricity: 0.01,
        cus: 2e-6,
        sqrt_a: 5153.7,
        toe_s: 7200.0,
        cic: 1e-7,
        omega0: 2.0,
        cis: -1e-7,
        i0: 0.96,
        crc: 200.0,
        argument_of_perigee: 0.5,
        omega_dot: -8e-9,
        idot: 1e-10,
        tgd_s: -1e-8,
        health: 0,
    }
}

fn satellites() -> [SatelliteRecord; 3] {
    [
        SatelliteRecord {
            source: SatelliteSource::State(state(3)),
            pseudorange_m: 2.1e7 + 0.123,
            pseudorange_rate_mps: Some(-345.5),
        },
        SatelliteRecord {
            source: SatelliteSource::Ephemeris(ephemeris(17)),
            pseudorange_m: 2.3e7,
            pseudorange_rate_mps: None,
        },
        SatelliteRecord {
            source: SatelliteSource::State(state(31)),
            pseudorange_m: 2.4e7,
            pseudorange_rate_mps: None,
        },
    ]
}

fn tracks() -> [TrackRecord; 2] {
    [
        TrackRecord {
            track_id: 7,
            z: [0.01, -0.2],
            terrain_height_m: Some(101.5),
        },
        TrackRecord {
            track_id: u32::MAX,
            z: [-0.3, 0.25],
            terrain_height_m: None,
        },
    ]
}

fn imu() -> ImuRecord {
    ImuRecord {
        time_s: 0.01,
        increment: ImuIncrement {
            dtheta: Vec3::new(1e-5, -2e-5, 3e-5),
            dv: Vec3::new(0.01, 0.0, -0.0981),
            dt: 0.01,
        },
    }
}

fn truth() -> TruthRecord {
    TruthRecord {
        time_s: 0.1,
        latitude_rad: 0.8,
        longitude_rad: 0.07,
        height_m: 501.0,
        velocity_enu_mps: Vec3::new(30.0, 0.0, 0.0),
        attitude: Quat::new(1.0, 0.0, 0.0, 0.0),
    }
}

/// A log with one record of every kind and one of an unknown kind.
fn sample_log() -> Vec<u8> {
    let mut w = LogWriter::new(Vec::new(), &header()).unwrap();
    w.imu(&imu()).unwrap();
    w.altimeter(&AltimeterRecord {
        time_s: 0.01,
        height_m: 499.0,
        vertical_speed_mps: 0.5,
    })
    .unwrap();
    w.raw(200, 0.05, &[1, 2, 3, 4, 5]).unwrap();
    w.gnss(0.1, 2300, 100_000.0, &satellites()).unwrap();
    w.camera(0.1, &tracks()).unwrap();
    w.truth(&truth()).unwrap();
    assert_eq!(w.records(), 6);
    let len = w.len();
    let bytes = w.finish();
    assert_eq!(bytes.len(), len, "the writer counts what it writes");
    bytes
}

#[test]
fn every_record_kind_round_trips_bit_for_bit() {
    let bytes = sample_log();
    let reader = LogReader::new(&bytes).unwrap();
    assert_eq!(*reader.header(), header());
    let records: Vec<Record<'_>> = reader.collect::<Result<_, _>>().unwrap();
    assert_eq!(records.len(), 6);
    assert_eq!(records[0], Record::Imu(imu()));
    assert!(
        matches!(records[1], Record::Altimeter(a) if a.height_m == 499.0 && a.vertical_speed_mps == 0.5)
    );
    assert_eq!(
        records[2],
        Record::Unknown {
            kind: 200,
            time_s: 0.05,
            payload: &[1, 2, 3, 4, 5]
        }
    );
    let Record::Gnss(g) = records[3] else {
        panic!("{:?}", records[3])
    };
    assert_eq!(
        (g.time_s, g.week, g.tow_s, g.len()),
        (0.1, 2300, 100_000.0, 3)
    );
    assert_eq!(g.satellites().collect::<Vec<_>>(), satellites().to_vec());
    let Record::Camera(c) = records[4] else {
        panic!("{:?}", records[4])
    };
    assert_eq!(c.tracks().collect::<Vec<_>>(), tracks().to_vec());
    assert_eq!(records[5], Record::Truth(truth()));
}

#[test]
fn the_layout_is_the_documented_one() {
    // docs/replay-log.md: preamble 10 B, header body 413 B; IMU record 3 + 64 B.
    let bytes = sample_log();
    assert_eq!(&bytes[..6], b"NAVLOG");
    assert_eq!(u16::from_le_bytes([bytes[6], bytes[7]]), VERSION);
    assert_eq!(
        u16::from_le_bytes([bytes[8], bytes[9]]) as usize,
        HEADER_LEN
    );
    let first = PREAMBLE_LEN + HEADER_LEN;
    assert_eq!(bytes[first], kind::IMU);
    assert_eq!(u16::from_le_bytes([bytes[first + 1], bytes[first + 2]]), 64);
    assert_eq!(
        f64::from_le_bytes(bytes[first + 3..first + 11].try_into().unwrap()),
        0.01
    );
    // Satellite entries: state with rate 10 + 8 + 97, ephemeris without 10 + 175.
    let sats = satellites();
    assert_eq!(sats[0].encoded_len(), 115);
    assert_eq!(sats[1].encoded_len(), 185);
}

#[test]
fn a_slice_sink_writes_the_same_bytes_and_refuses_overflow() {
    let expected = sample_log();
    let mut buffer = [0u8; 2048];
    let mut w = LogWriter::new(SliceSink::new(&mut buffer), &header()).unwrap();
    w.imu(&imu()).unwrap();
    w.altimeter(&AltimeterRecord {
        time_s: 0.01,
        height_m: 499.0,
        vertical_speed_mps: 0.5,
    })
    .unwrap();
    w.raw(200, 0.05, &[1, 2, 3, 4, 5]).unwrap();
    w.gnss(0.1, 2300, 100_000.0, &satellites()).unwrap();
    w.camera(0.1, &tracks()).unwrap();
    w.truth(&truth()).unwrap();
    assert_eq!(w.finish().written(), &expected[..]);

    let mut small = [0u8; PREAMBLE_LEN + HEADER_LEN + 10];
    let mut w = LogWriter::new(SliceSink::new(&mut small), &header()).unwrap();
    let e = w.imu(&imu()).unwrap_err();
    assert_eq!(e.kind, LogErrorKind::SinkFull);
    assert_eq!((e.record, e.offset), (Some(0), PREAMBLE_LEN + HEADER_LEN));
}

#[test]
fn too_large_records_are_refused_with_their_place() {
    let mut w = LogWriter::new(Vec::new(), &header()).unwrap();
    let many = [tracks()[0]; 2300];
    let e = w.camera(0.0, &many).unwrap_err();
    assert_eq!(e.kind, LogErrorKind::TooLarge);
    assert!(w.camera(0.0, &many[..2259]).is_ok());
    let sats = [satellites()[0]; 256];
    assert_eq!(
        w.gnss(0.0, 0, 0.0, &sats).unwrap_err().kind,
        LogErrorKind::TooLarge
    );
    assert_eq!(w.records(), 1);
}

#[test]
fn bad_magic_version_and_short_header_are_named() {
    let bytes = sample_log();
    let mut b = bytes.clone();
    b[0] = b'X';
    assert_eq!(LogReader::new(&b).unwrap_err().kind, LogErrorKind::BadMagic);
    let mut b = bytes.clone();
    b[6] = 9;
    let e = LogReader::new(&b).unwrap_err();
    assert_eq!(e.kind, LogErrorKind::UnsupportedVersion(9));
    assert!(std::format!("{e}").contains("version 9"), "{e}");
    let mut b = bytes.clone();
    b[8] = 10;
    b[9] = 0;
    assert!(matches!(
        LogReader::new(&b).unwrap_err().kind,
        LogErrorKind::BadLength { kind: 0, .. }
    ));
    assert_eq!(
        LogReader::new(&[]).unwrap_err().kind,
        LogErrorKind::BadMagic
    );
}

#[test]
fn a_longer_header_of_a_later_revision_is_read() {
    let bytes = sample_log();
    let mut b = bytes[..PREAMBLE_LEN + HEADER_LEN].to_vec();
    b[8..10].copy_from_slice(&((HEADER_LEN + 4) as u16).to_le_bytes());
    b.extend_from_slice(&[0xAA; 4]);
    b.extend_from_slice(&bytes[PREAMBLE_LEN + HEADER_LEN..]);
    let r = LogReader::new(&b).unwrap();
    assert_eq!(*r.header(), header());
    assert_eq!(r.count(), 6);
}

#[test]
fn every_truncation_is_an_error_at_the_last_record_or_the_header() {
    let bytes = sample_log();
    let starts: Vec<usize> = {
        let mut r = LogReader::new(&bytes).unwrap();
        let mut s = Vec::new();
        loop {
            s.push(r.offset());
            if r.next().is_none() {
                break;
            }
        }
        s
    };
    for cut in 0..bytes.len() {
        let part = &bytes[..cut];
        let Ok(reader) = LogReader::new(part) else {
            assert!(cut < PREAMBLE_LEN + HEADER_LEN, "cut {cut}");
            continue;
        };
        let results: Vec<_> = reader.collect();
        let last_start = *starts.iter().rev().find(|&&s| s <= cut).unwrap();
        if starts.contains(&cut) {
            assert!(results.iter().all(|r| r.is_ok()), "cut {cut} at a boundary");
        } else {
            let e = results.last().unwrap().unwrap_err();
            assert_eq!(e.offset, last_start, "cut {cut}");
            assert_eq!(e.record, Some((results.len() - 1) as u32));
            assert!(matches!(e.kind, LogErrorKind::Truncated), "cut {cut}: {e}");
            assert!(std::format!("{e}").contains(&std::format!("byte {last_start}")));
        }
    }
}

#[test]
fn a_record_shorter_than_its_kind_is_named_and_skipped() {
    let mut w = LogWriter::new(Vec::new(), &header()).unwrap();
    w.raw(kind::IMU, 1.0, &[0; 8]).unwrap();
    w.imu(&imu()).unwrap();
    let bytes = w.finish();
    let results: Vec<_> = LogReader::new(&bytes).unwrap().collect();
    assert_eq!(results.len(), 2);
    let e = results[0].unwrap_err();
    assert_eq!(
        e.kind,
        LogErrorKind::BadLength {
            kind: kind::IMU,
            needed: 64,
            found: 16
        }
    );
    assert_eq!((e.record, e.offset), (Some(0), PREAMBLE_LEN + HEADER_LEN));
    assert_eq!(results[1], Ok(Record::Imu(imu())));
}

/// Consumes every record and every entry, as a replay would.
fn drain(bytes: &[u8]) -> usize {
    let Ok(reader) = LogReader::new(bytes) else {
        return 0;
    };
    let mut n = 0;
    for r in reader {
        match r {
            Ok(Record::Gnss(g)) => n += g.satellites().count(),
            Ok(Record::Camera(c)) => n += c.tracks().count(),
            Ok(_) | Err(_) => n += 1,
        }
    }
    n
}

#[test]
fn random_bytes_and_random_corruptions_never_panic() {
    let bytes = sample_log();
    let mut rng = SplitMix64::new(0x5EED);
    for _ in 0..20_000 {
        // Flip 1 to 8 random bytes of a valid log.
        let mut b = bytes.clone();
        for _ in 0..1 + rng.next_u64() % 8 {
            let i = (rng.next_u64() as usize) % b.len();
            b[i] = rng.next_u64() as u8;
        }
        drain(&b);
        // Random bytes behind a valid preamble and header.
        let n = (rng.next_u64() % 600) as usize;
        let mut r = bytes[..PREAMBLE_LEN + HEADER_LEN].to_vec();
        r.extend((0..n).map(|_| rng.next_u64() as u8));
        drain(&r);
        // Entirely random bytes.
        let junk: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
        assert_eq!(drain(&junk), 0);
    }
}

#[test]
fn corrupt_entry_codes_are_errors_not_garbage() {
    let bytes = sample_log();
    // The GNSS record is the 4th: find its first satellite's source byte.
    let mut r = LogReader::new(&bytes).unwrap();
    for _ in 0..3 {
        r.next();
    }
    let at = r.offset();
    let mut b = bytes.clone();
    b[at + RECORD_PREFIX_LEN + GNSS_FIXED] = 7; // source code 7
    let results: Vec<_> = LogReader::new(&b).unwrap().collect();
    let e = results[3].unwrap_err();
    assert_eq!(
        e.kind,
        LogErrorKind::BadValue("satellite source is neither 0 nor 1")
    );
    assert_eq!((e.record, e.offset), (Some(3), at));
    assert!(
        results[4].is_ok() && results[5].is_ok(),
        "the next records still decode"
    );
}
