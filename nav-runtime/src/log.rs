//! navlog: navsynth's replay log format (layout and versioning rule in docs/replay-log.md).
//!
//! A log is a header (magic, version, and what a [`crate::navigator::Navigator`] needs to
//! start: initial INS state, receiver clock, local origin, GNSS prediction settings, landmark
//! mode, camera mount, flat terrain) followed by length-prefixed, time-stamped, little-endian
//! records, one per sensor sample: IMU increment, altimeter, GNSS epoch (raw per satellite,
//! with the satellite's state at transmit time or its broadcast ephemeris), camera frame (one
//! entry per feature track) and truth.
//!
//! [`LogReader`] is a zero-allocation streaming decoder over `&[u8]` (an `include_bytes!` blob
//! in firmware, a file's bytes on the host); [`LogWriter`] encodes into any [`Sink`] (a
//! `&mut [u8]` through [`SliceSink`], a `Vec<u8>` or, with the `std` feature, any
//! `std::io::Write` through `IoSink`). Corrupt or truncated input is an error naming the record index and byte
//! offset, never a panic; records of unknown kinds are returned as [`Record::Unknown`] and
//! skipped by their length.

use crate::gnss::{GpsEphemeris, KlobucharParameters, PredictionConfig, SatelliteState};
use crate::ins::{ImuIncrement, InsInit, SensorCompensation};
use crate::landmarks::LandmarkMode;
use crate::math::{Mat3, Vec3};
use crate::quat::Quat;

/// The first six bytes of every navlog.
pub const MAGIC: [u8; 6] = *b"NAVLOG";
/// The format version this code reads and writes. It changes only for incompatible changes;
/// compatible additions (new record kinds, fields appended to the header or to the end of a
/// record) keep it, and older decoders skip what they do not know.
pub const VERSION: u16 = 1;
/// Bytes before the header body: magic, version (u16), header body length (u16).
pub const PREAMBLE_LEN: usize = 10;
/// Header body length written by this version.
pub const HEADER_LEN: usize = 413;
/// Bytes before a record's body: kind (u8), body length (u16).
pub const RECORD_PREFIX_LEN: usize = 3;
/// Largest record body (the u16 length field).
pub const MAX_BODY_LEN: usize = u16::MAX as usize;

/// Record kind codes.
pub mod kind {
    /// IMU increment.
    pub const IMU: u8 = 1;
    /// Altimeter sample.
    pub const ALTIMETER: u8 = 2;
    /// GNSS epoch.
    pub const GNSS: u8 = 3;
    /// Camera frame.
    pub const CAMERA: u8 = 4;
    /// Truth state.
    pub const TRUTH: u8 = 5;
}

/// Body lengths (time stamp included) of the fixed-size records, and entry sizes.
const IMU_BODY: usize = 8 + 8 + 6 * 8;
const ALTIMETER_BODY: usize = 8 + 2 * 8;
const TRUTH_BODY: usize = 8 + 10 * 8;
const GNSS_FIXED: usize = 8 + 2 + 8 + 1;
const CAMERA_FIXED: usize = 8 + 2;
/// Track entry: id u32, flags u8, u f64, v f64, terrain height f64.
pub const TRACK_LEN: usize = 4 + 1 + 3 * 8;
/// Satellite entry prefix: source u8, flags u8, pseudorange f64, then the rate f64 if flagged.
const SAT_PREFIX: usize = 2 + 8;
/// Satellite state block: prn u8 + 12 f64.
const SAT_STATE_LEN: usize = 1 + 12 * 8;
/// Ephemeris block: prn u8, week u16, iode u16, health u16, 21 f64.
const SAT_EPHEMERIS_LEN: usize = 1 + 3 * 2 + 21 * 8;
const SOURCE_STATE: u8 = 0;
const SOURCE_EPHEMERIS: u8 = 1;
const FLAG_RATE: u8 = 1;
const FLAG_TERRAIN: u8 = 1;

/// What went wrong, without the place.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogErrorKind {
    /// The input does not start with [`MAGIC`].
    BadMagic,
    /// A version this decoder does not read.
    UnsupportedVersion(u16),
    /// The input ends inside the header or a record.
    Truncated,
    /// A record body (or the header) is shorter than its kind needs.
    BadLength {
        /// Record kind (0 for the header).
        kind: u8,
        /// Bytes its contents need (at least: for a GNSS epoch, one more than found).
        needed: usize,
        /// Bytes the length field gives.
        found: usize,
    },
    /// A field holds a value outside its code range.
    BadValue(&'static str),
    /// The sink has no room for the bytes.
    SinkFull,
    /// The sink reported an I/O error.
    Io,
    /// A record would exceed [`MAX_BODY_LEN`] or a count field.
    TooLarge,
}

/// A navlog error with its place: the record index (`None`: the header) and the byte offset
/// of the record (or header) in the input or output.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LogError {
    /// Index of the record (0-based), `None` for the header.
    pub record: Option<u32>,
    /// Byte offset of the record's first byte.
    pub offset: usize,
    /// What went wrong.
    pub kind: LogErrorKind,
}

impl core::fmt::Display for LogError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.record {
            Some(r) => write!(f, "navlog record {r} at byte {}: ", self.offset)?,
            None => write!(f, "navlog header at byte {}: ", self.offset)?,
        }
        match self.kind {
            LogErrorKind::BadMagic => f.write_str(
                "not a navlog (no NAVLOG magic); write logs with nav_runtime::log::LogWriter",
            ),
            LogErrorKind::UnsupportedVersion(v) => write!(
                f,
                "format version {v}, this decoder reads version {VERSION}; regenerate the log \
                 or use a matching navsynth"
            ),
            LogErrorKind::Truncated => f.write_str(
                "the input ends inside this record; the log is cut short (copy it again or \
                 drop the partial last record)",
            ),
            LogErrorKind::BadLength {
                kind,
                needed,
                found,
            } => write!(
                f,
                "kind {kind} needs {needed} body bytes but its length field says {found}; \
                 the log is corrupt from here"
            ),
            LogErrorKind::BadValue(what) => write!(f, "{what}; the log is corrupt here"),
            LogErrorKind::SinkFull => f.write_str("the output buffer is full; give it more room"),
            LogErrorKind::Io => f.write_str("the output failed to write"),
            LogErrorKind::TooLarge => f.write_str(
                "the record is too large for the format (at most 65535 body bytes, 255 \
                 satellites, 2259 tracks); split it",
            ),
        }
    }
}

#[cfg(any(feature = "std", test))]
impl std::error::Error for LogError {}

/// What a navigator needs to start on a log, and how to interpret its records.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Header {
    /// Local origin (ECEF, m) of the filter's relative positions.
    pub origin_ecef: Vec3<f64>,
    /// Initial INS state (alignment result), at the log's time origin.
    pub ins_init: InsInit<f64>,
    /// Initial nominal receiver clock: offset (m) and drift (m/s), times c.
    pub clock: (f64, f64),
    /// Sigmas of `clock` (m, m/s) when it comes from a first fix; `None`: the filter's own
    /// initial clock covariance applies. (An f32 filter cannot take its first pseudorange
    /// from the shipped models' 1e5 m clock sigma: see [`crate::replay`].)
    pub clock_sigma: Option<(f64, f64)>,
    /// GNSS measurement prediction settings (mask, atmosphere models).
    pub prediction: PredictionConfig,
    /// Pseudorange sigma (m) of the receiver.
    pub pseudorange_sigma_m: f64,
    /// Pseudorange-rate sigma (m/s) of the receiver.
    pub pseudorange_rate_sigma_mps: f64,
    /// How landmarks are referenced.
    pub landmark_mode: LandmarkMode,
    /// Camera axes to body (FRD).
    pub camera_to_body: Mat3<f64>,
    /// Terrain height (m) for camera tracks that carry none (`None`: every track carries one).
    pub flat_terrain_height_m: Option<f64>,
}

/// An IMU increment over the interval ending at `time_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuRecord {
    /// Time at the end of the interval, s.
    pub time_s: f64,
    /// The increment.
    pub increment: ImuIncrement<f64>,
}

/// A barometric altimeter sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AltimeterRecord {
    /// Time, s.
    pub time_s: f64,
    /// Height, m (the INS altitude's datum).
    pub height_m: f64,
    /// Vertical speed, m/s (up).
    pub vertical_speed_mps: f64,
}

/// The truth at one time (simulated flights, or a reference system).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthRecord {
    /// Time, s.
    pub time_s: f64,
    /// Geodetic latitude, rad.
    pub latitude_rad: f64,
    /// Longitude, rad.
    pub longitude_rad: f64,
    /// Ellipsoidal height, m.
    pub height_m: f64,
    /// Velocity, ENU, m/s.
    pub velocity_enu_mps: Vec3<f64>,
    /// Attitude body (FRD) to ENU.
    pub attitude: Quat<f64>,
}

/// Where a satellite's position and clock come from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SatelliteSource {
    /// Its state at transmit time, already evaluated (simulators, receivers that output it).
    State(SatelliteState),
    /// Its broadcast ephemeris: the replay evaluates it at the transmit time of the
    /// pseudorange.
    Ephemeris(GpsEphemeris),
}

impl SatelliteSource {
    /// The satellite's PRN.
    pub fn prn(&self) -> u8 {
        match self {
            Self::State(s) => s.prn,
            Self::Ephemeris(e) => e.prn,
        }
    }
}

/// One satellite of a GNSS epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SatelliteRecord {
    /// The satellite's state or ephemeris.
    pub source: SatelliteSource,
    /// Measured pseudorange, m.
    pub pseudorange_m: f64,
    /// Measured pseudorange rate, m/s, if the receiver gives one.
    pub pseudorange_rate_mps: Option<f64>,
}

impl SatelliteRecord {
    fn encoded_len(&self) -> usize {
        SAT_PREFIX
            + if self.pseudorange_rate_mps.is_some() {
                8
            } else {
                0
            }
            + match self.source {
                SatelliteSource::State(_) => SAT_STATE_LEN,
                SatelliteSource::Ephemeris(_) => SAT_EPHEMERIS_LEN,
            }
    }
}

/// One feature track of a camera frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackRecord {
    /// The tracker's id (stable over the track's frames).
    pub track_id: u32,
    /// Normalised image point (x/z, y/z in camera axes).
    pub z: [f64; 2],
    /// Terrain height (m) under the landmark; `None`: the header's flat terrain.
    pub terrain_height_m: Option<f64>,
}

/// A GNSS epoch as stored: iterate its satellites with [`GnssEpochRecord::satellites`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GnssEpochRecord<'a> {
    /// Log time of the epoch, s.
    pub time_s: f64,
    /// GPS week of the receiver's time tag.
    pub week: u16,
    /// Receiver time tag, GPS seconds of week.
    pub tow_s: f64,
    count: u8,
    entries: &'a [u8],
}

impl<'a> GnssEpochRecord<'a> {
    /// Number of satellites.
    pub fn len(&self) -> usize {
        self.count as usize
    }

    /// `true` for an epoch without satellites.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The satellites (validated when the record was decoded).
    pub fn satellites(&self) -> impl Iterator<Item = SatelliteRecord> + 'a {
        let mut cursor = Cursor::new(self.entries);
        (0..self.count).map_while(move |_| read_satellite(&mut cursor).ok())
    }
}

/// A camera frame as stored: iterate its tracks with [`CameraFrameRecord::tracks`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraFrameRecord<'a> {
    /// Time of the frame, s.
    pub time_s: f64,
    count: u16,
    entries: &'a [u8],
}

impl<'a> CameraFrameRecord<'a> {
    /// Number of tracks.
    pub fn len(&self) -> usize {
        self.count as usize
    }

    /// `true` for a frame without tracks.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The tracks (validated when the record was decoded).
    pub fn tracks(&self) -> impl Iterator<Item = TrackRecord> + 'a {
        let mut cursor = Cursor::new(self.entries);
        (0..self.count).map_while(move |_| read_track(&mut cursor).ok())
    }
}

/// One decoded record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Record<'a> {
    /// IMU increment.
    Imu(ImuRecord),
    /// Altimeter sample.
    Altimeter(AltimeterRecord),
    /// GNSS epoch.
    Gnss(GnssEpochRecord<'a>),
    /// Camera frame.
    Camera(CameraFrameRecord<'a>),
    /// Truth.
    Truth(TruthRecord),
    /// A kind this decoder does not know (a later compatible addition): skipped by length.
    Unknown {
        /// Its kind code.
        kind: u8,
        /// Its time stamp, s.
        time_s: f64,
        /// Its body after the time stamp.
        payload: &'a [u8],
    },
}

impl Record<'_> {
    /// The record's time stamp, s.
    pub fn time_s(&self) -> f64 {
        match self {
            Self::Imu(r) => r.time_s,
            Self::Altimeter(r) => r.time_s,
            Self::Gnss(r) => r.time_s,
            Self::Camera(r) => r.time_s,
            Self::Truth(r) => r.time_s,
            Self::Unknown { time_s, .. } => *time_s,
        }
    }
}

/// Little-endian reads that fail (never panic) at the end of the input.
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, pos: 0 }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], LogErrorKind> {
        let end = self.pos.checked_add(n).ok_or(LogErrorKind::Truncated)?;
        let s = self
            .bytes
            .get(self.pos..end)
            .ok_or(LogErrorKind::Truncated)?;
        self.pos = end;
        Ok(s)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], LogErrorKind> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    fn u8(&mut self) -> Result<u8, LogErrorKind> {
        Ok(self.array::<1>()?[0])
    }

    fn u16(&mut self) -> Result<u16, LogErrorKind> {
        Ok(u16::from_le_bytes(self.array()?))
    }

    fn u32(&mut self) -> Result<u32, LogErrorKind> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    fn f64(&mut self) -> Result<f64, LogErrorKind> {
        Ok(f64::from_le_bytes(self.array()?))
    }

    fn vec3(&mut self) -> Result<Vec3<f64>, LogErrorKind> {
        Ok(Vec3::new(self.f64()?, self.f64()?, self.f64()?))
    }

    fn f64s<const N: usize>(&mut self) -> Result<[f64; N], LogErrorKind> {
        let mut a = [0.0; N];
        for v in &mut a {
            *v = self.f64()?;
        }
        Ok(a)
    }
}

fn read_header(c: &mut Cursor<'_>) -> Result<Header, LogErrorKind> {
    let origin_ecef = c.vec3()?;
    let time = c.f64()?;
    let latitude = c.f64()?;
    let longitude = c.f64()?;
    let height = c.f64()?;
    let velocity_enu = c.vec3()?;
    let [w, x, y, z] = c.f64s::<4>()?;
    let compensation = SensorCompensation {
        gyro_bias: c.vec3()?,
        gyro_scale: c.vec3()?,
        accel_bias: c.vec3()?,
        accel_scale: c.vec3()?,
    };
    let clock = (c.f64()?, c.f64()?);
    let has_clock_sigma = c.u8()?;
    let sigma = (c.f64()?, c.f64()?);
    let clock_sigma = match has_clock_sigma {
        0 => None,
        1 => Some(sigma),
        _ => {
            return Err(LogErrorKind::BadValue(
                "clock sigma flag is neither 0 nor 1",
            ))
        }
    };
    let elevation_mask_rad = c.f64()?;
    let troposphere = match c.u8()? {
        0 => false,
        1 => true,
        _ => {
            return Err(LogErrorKind::BadValue(
                "troposphere flag is neither 0 nor 1",
            ))
        }
    };
    let has_ionosphere = c.u8()?;
    let alpha = c.f64s::<4>()?;
    let beta = c.f64s::<4>()?;
    let ionosphere = match has_ionosphere {
        0 => None,
        1 => Some(KlobucharParameters { alpha, beta }),
        _ => return Err(LogErrorKind::BadValue("ionosphere flag is neither 0 nor 1")),
    };
    let pseudorange_sigma_m = c.f64()?;
    let pseudorange_rate_sigma_mps = c.f64()?;
    let landmark_mode = match c.u8()? {
        0 => LandmarkMode::MapBased,
        1 => LandmarkMode::MapBuilding,
        2 => LandmarkMode::Combined,
        _ => return Err(LogErrorKind::BadValue("landmark mode is not 0, 1 or 2")),
    };
    let m = c.f64s::<9>()?;
    let camera_to_body =
        Mat3::from_rows([[m[0], m[1], m[2]], [m[3], m[4], m[5]], [m[6], m[7], m[8]]]);
    let has_terrain = c.u8()?;
    let terrain = c.f64()?;
    let flat_terrain_height_m = match has_terrain {
        0 => None,
        1 => Some(terrain),
        _ => {
            return Err(LogErrorKind::BadValue(
                "flat terrain flag is neither 0 nor 1",
            ))
        }
    };
    Ok(Header {
        origin_ecef,
        ins_init: InsInit {
            time,
            latitude,
            longitude,
            height,
            velocity_enu,
            attitude: Quat::new(w, x, y, z),
            compensation,
        },
        clock,
        clock_sigma,
        prediction: PredictionConfig {
            elevation_mask_rad,
            ionosphere,
            troposphere,
        },
        pseudorange_sigma_m,
        pseudorange_rate_sigma_mps,
        landmark_mode,
        camera_to_body,
        flat_terrain_height_m,
    })
}

fn read_satellite(c: &mut Cursor<'_>) -> Result<SatelliteRecord, LogErrorKind> {
    let source = c.u8()?;
    let flags = c.u8()?;
    if flags & !FLAG_RATE != 0 {
        return Err(LogErrorKind::BadValue("unknown satellite flag bits"));
    }
    let pseudorange_m = c.f64()?;
    let pseudorange_rate_mps = if flags & FLAG_RATE != 0 {
        Some(c.f64()?)
    } else {
        None
    };
    let source = match source {
        SOURCE_STATE => {
            let prn = c.u8()?;
            let [time_s, px, py, pz, vx, vy, vz, clock_bias_s, clock_drift_s_per_s, relativistic_s, tgd_s] =
                c.f64s::<11>()?;
            // The 12th value is reserved for the satellite's clock drift rate (0 today).
            let _reserved = c.f64()?;
            SatelliteSource::State(SatelliteState {
                prn,
                time_s,
                position_ecef_m: Vec3::new(px, py, pz),
                velocity_ecef_mps: Vec3::new(vx, vy, vz),
                clock_bias_s,
                clock_drift_s_per_s,
                relativistic_s,
                tgd_s,
            })
        }
        SOURCE_EPHEMERIS => {
            let prn = c.u8()?;
            let week = c.u16()?;
            let iode = c.u16()?;
            let health = c.u16()?;
            let v = c.f64s::<21>()?;
            SatelliteSource::Ephemeris(GpsEphemeris {
                prn,
                week,
                toc_s: v[0],
                af0: v[1],
                af1: v[2],
                af2: v[3],
                iode,
                crs: v[4],
                delta_n: v[5],
                m0: v[6],
                cuc: v[7],
                eccentricity: v[8],
                cus: v[9],
                sqrt_a: v[10],
                toe_s: v[11],
                cic: v[12],
                omega0: v[13],
                cis: v[14],
                i0: v[15],
                crc: v[16],
                argument_of_perigee: v[17],
                omega_dot: v[18],
                idot: v[19],
                tgd_s: v[20],
                health,
            })
        }
        _ => {
            return Err(LogErrorKind::BadValue(
                "satellite source is neither 0 nor 1",
            ))
        }
    };
    Ok(SatelliteRecord {
        source,
        pseudorange_m,
        pseudorange_rate_mps,
    })
}

fn read_track(c: &mut Cursor<'_>) -> Result<TrackRecord, LogErrorKind> {
    let track_id = c.u32()?;
    let flags = c.u8()?;
    let z = [c.f64()?, c.f64()?];
    let h = c.f64()?;
    let terrain_height_m = match flags {
        0 => None,
        FLAG_TERRAIN => Some(h),
        _ => return Err(LogErrorKind::BadValue("unknown track flag bits")),
    };
    Ok(TrackRecord {
        track_id,
        z,
        terrain_height_m,
    })
}

/// Decodes record `kind` from `body` (time stamp first).
fn read_record(kind: u8, body: &[u8]) -> Result<Record<'_>, LogErrorKind> {
    let short = |needed: usize| LogErrorKind::BadLength {
        kind,
        needed,
        found: body.len(),
    };
    let fixed = |needed: usize| {
        if body.len() < needed {
            Err(short(needed))
        } else {
            Ok(())
        }
    };
    let mut c = Cursor::new(body);
    match kind {
        kind::IMU => {
            fixed(IMU_BODY)?;
            let time_s = c.f64()?;
            let dt = c.f64()?;
            Ok(Record::Imu(ImuRecord {
                time_s,
                increment: ImuIncrement {
                    dtheta: c.vec3()?,
                    dv: c.vec3()?,
                    dt,
                },
            }))
        }
        kind::ALTIMETER => {
            fixed(ALTIMETER_BODY)?;
            Ok(Record::Altimeter(AltimeterRecord {
                time_s: c.f64()?,
                height_m: c.f64()?,
                vertical_speed_mps: c.f64()?,
            }))
        }
        kind::TRUTH => {
            fixed(TRUTH_BODY)?;
            let time_s = c.f64()?;
            let [latitude_rad, longitude_rad, height_m] = c.f64s::<3>()?;
            let velocity_enu_mps = c.vec3()?;
            let [w, x, y, z] = c.f64s::<4>()?;
            Ok(Record::Truth(TruthRecord {
                time_s,
                latitude_rad,
                longitude_rad,
                height_m,
                velocity_enu_mps,
                attitude: Quat::new(w, x, y, z),
            }))
        }
        kind::GNSS => {
            fixed(GNSS_FIXED)?;
            let time_s = c.f64()?;
            let week = c.u16()?;
            let tow_s = c.f64()?;
            let count = c.u8()?;
            let start = c.pos;
            // Validate every entry now, so that iterating the satellites cannot fail.
            for _ in 0..count {
                read_satellite(&mut c).map_err(|e| match e {
                    LogErrorKind::Truncated => short(body.len() + 1),
                    other => other,
                })?;
            }
            Ok(Record::Gnss(GnssEpochRecord {
                time_s,
                week,
                tow_s,
                count,
                entries: &body[start..c.pos],
            }))
        }
        kind::CAMERA => {
            fixed(CAMERA_FIXED)?;
            let time_s = c.f64()?;
            let count = c.u16()?;
            let needed = CAMERA_FIXED + count as usize * TRACK_LEN;
            fixed(needed)?;
            let entries = &body[CAMERA_FIXED..needed];
            let mut check = Cursor::new(entries);
            for _ in 0..count {
                read_track(&mut check)?;
            }
            Ok(Record::Camera(CameraFrameRecord {
                time_s,
                count,
                entries,
            }))
        }
        _ => {
            fixed(8)?;
            let time_s = c.f64()?;
            Ok(Record::Unknown {
                kind,
                time_s,
                payload: &body[8..],
            })
        }
    }
}

/// Streaming decoder over a whole log in memory; iterate it for the records.
///
/// After an error in a record whose length field is intact the next call continues with the
/// following record; after a truncation the iteration ends.
#[derive(Clone, Debug)]
pub struct LogReader<'a> {
    bytes: &'a [u8],
    header: Header,
    pos: usize,
    index: u32,
    finished: bool,
}

impl<'a> LogReader<'a> {
    /// Checks the magic and version and decodes the header.
    pub fn new(bytes: &'a [u8]) -> Result<Self, LogError> {
        let at = |kind| LogError {
            record: None,
            offset: 0,
            kind,
        };
        let mut c = Cursor::new(bytes);
        let magic: [u8; 6] = c.array().map_err(|_| at(LogErrorKind::BadMagic))?;
        if magic != MAGIC {
            return Err(at(LogErrorKind::BadMagic));
        }
        let version = c.u16().map_err(at)?;
        if version != VERSION {
            return Err(at(LogErrorKind::UnsupportedVersion(version)));
        }
        let len = c.u16().map_err(at)? as usize;
        if len < HEADER_LEN {
            return Err(at(LogErrorKind::BadLength {
                kind: 0,
                needed: HEADER_LEN,
                found: len,
            }));
        }
        let body = c.take(len).map_err(at)?;
        // Fields a later compatible revision appends after ours are skipped.
        let header = read_header(&mut Cursor::new(body)).map_err(at)?;
        Ok(Self {
            bytes,
            header,
            pos: c.pos,
            index: 0,
            finished: false,
        })
    }

    /// The log's header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Byte offset of the next record.
    pub fn offset(&self) -> usize {
        self.pos
    }

    /// Index of the next record.
    pub fn index(&self) -> u32 {
        self.index
    }
}

impl<'a> Iterator for LogReader<'a> {
    type Item = Result<Record<'a>, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.finished || self.pos >= self.bytes.len() {
            return None;
        }
        let error = |kind| LogError {
            record: Some(self.index),
            offset: self.pos,
            kind,
        };
        let mut c = Cursor::new(self.bytes);
        c.pos = self.pos;
        let framed = (|| {
            let kind = c.u8()?;
            let len = c.u16()? as usize;
            Ok::<_, LogErrorKind>((kind, c.take(len)?))
        })();
        let (kind, body) = match framed {
            Ok(f) => f,
            Err(e) => {
                self.finished = true;
                return Some(Err(error(e)));
            }
        };
        let record = read_record(kind, body).map_err(error);
        self.pos = c.pos;
        self.index += 1;
        Some(record)
    }
}

/// Where a [`LogWriter`] puts its bytes.
pub trait Sink {
    /// Appends `bytes`, or fails with [`LogErrorKind::SinkFull`] / [`LogErrorKind::Io`]
    /// having written nothing the caller relies on.
    fn put(&mut self, bytes: &[u8]) -> Result<(), LogErrorKind>;
}

/// A sink over a fixed buffer (firmware, tests).
#[derive(Debug)]
pub struct SliceSink<'a> {
    buffer: &'a mut [u8],
    len: usize,
}

impl<'a> SliceSink<'a> {
    /// A sink writing from the start of `buffer`.
    pub fn new(buffer: &'a mut [u8]) -> Self {
        Self { buffer, len: 0 }
    }

    /// The bytes written so far.
    pub fn written(&self) -> &[u8] {
        &self.buffer[..self.len]
    }
}

impl Sink for SliceSink<'_> {
    fn put(&mut self, bytes: &[u8]) -> Result<(), LogErrorKind> {
        let end = self
            .len
            .checked_add(bytes.len())
            .ok_or(LogErrorKind::SinkFull)?;
        let dst = self
            .buffer
            .get_mut(self.len..end)
            .ok_or(LogErrorKind::SinkFull)?;
        dst.copy_from_slice(bytes);
        self.len = end;
        Ok(())
    }
}

#[cfg(any(feature = "std", test))]
impl Sink for std::vec::Vec<u8> {
    fn put(&mut self, bytes: &[u8]) -> Result<(), LogErrorKind> {
        self.extend_from_slice(bytes);
        Ok(())
    }
}

/// A sink over any `std::io::Write` (a file, a buffered writer).
#[cfg(any(feature = "std", test))]
#[derive(Debug)]
pub struct IoSink<W: std::io::Write>(pub W);

#[cfg(any(feature = "std", test))]
impl<W: std::io::Write> Sink for IoSink<W> {
    fn put(&mut self, bytes: &[u8]) -> Result<(), LogErrorKind> {
        self.0.write_all(bytes).map_err(|_| LogErrorKind::Io)
    }
}

/// Little-endian field writer over a sink, counting bytes.
struct Out<'s, S: Sink> {
    sink: &'s mut S,
}

impl<S: Sink> Out<'_, S> {
    fn bytes(&mut self, b: &[u8]) -> Result<(), LogErrorKind> {
        self.sink.put(b)
    }
    fn u8(&mut self, v: u8) -> Result<(), LogErrorKind> {
        self.bytes(&[v])
    }
    fn u16(&mut self, v: u16) -> Result<(), LogErrorKind> {
        self.bytes(&v.to_le_bytes())
    }
    fn u32(&mut self, v: u32) -> Result<(), LogErrorKind> {
        self.bytes(&v.to_le_bytes())
    }
    fn f64(&mut self, v: f64) -> Result<(), LogErrorKind> {
        self.bytes(&v.to_le_bytes())
    }
    fn f64s(&mut self, v: &[f64]) -> Result<(), LogErrorKind> {
        v.iter().try_for_each(|&x| self.f64(x))
    }
    fn vec3(&mut self, v: Vec3<f64>) -> Result<(), LogErrorKind> {
        self.f64s(&v.to_array())
    }
}

fn write_header<S: Sink>(o: &mut Out<'_, S>, h: &Header) -> Result<(), LogErrorKind> {
    o.bytes(&MAGIC)?;
    o.u16(VERSION)?;
    o.u16(HEADER_LEN as u16)?;
    o.vec3(h.origin_ecef)?;
    let i = &h.ins_init;
    o.f64s(&[i.time, i.latitude, i.longitude, i.height])?;
    o.vec3(i.velocity_enu)?;
    let q = i.attitude;
    o.f64s(&[q.w, q.x, q.y, q.z])?;
    let s = &i.compensation;
    for v in [s.gyro_bias, s.gyro_scale, s.accel_bias, s.accel_scale] {
        o.vec3(v)?;
    }
    o.f64s(&[h.clock.0, h.clock.1])?;
    o.u8(u8::from(h.clock_sigma.is_some()))?;
    let sigma = h.clock_sigma.unwrap_or((0.0, 0.0));
    o.f64s(&[sigma.0, sigma.1])?;
    let p = &h.prediction;
    o.f64(p.elevation_mask_rad)?;
    o.u8(u8::from(p.troposphere))?;
    o.u8(u8::from(p.ionosphere.is_some()))?;
    let k = p.ionosphere.unwrap_or(KlobucharParameters {
        alpha: [0.0; 4],
        beta: [0.0; 4],
    });
    o.f64s(&k.alpha)?;
    o.f64s(&k.beta)?;
    o.f64s(&[h.pseudorange_sigma_m, h.pseudorange_rate_sigma_mps])?;
    o.u8(match h.landmark_mode {
        LandmarkMode::MapBased => 0,
        LandmarkMode::MapBuilding => 1,
        LandmarkMode::Combined => 2,
    })?;
    for row in &h.camera_to_body.m {
        o.f64s(row)?;
    }
    o.u8(u8::from(h.flat_terrain_height_m.is_some()))?;
    o.f64(h.flat_terrain_height_m.unwrap_or(0.0))
}

/// Streaming encoder: the header on creation, then one call per record.
#[derive(Debug)]
pub struct LogWriter<S: Sink> {
    sink: S,
    offset: usize,
    records: u32,
}

impl<S: Sink> LogWriter<S> {
    /// Writes the header of a log to `sink`.
    pub fn new(mut sink: S, header: &Header) -> Result<Self, LogError> {
        write_header(&mut Out { sink: &mut sink }, header).map_err(|kind| LogError {
            record: None,
            offset: 0,
            kind,
        })?;
        Ok(Self {
            sink,
            offset: PREAMBLE_LEN + HEADER_LEN,
            records: 0,
        })
    }

    /// Records written so far.
    pub fn records(&self) -> u32 {
        self.records
    }

    /// Bytes written so far.
    pub fn len(&self) -> usize {
        self.offset
    }

    /// `true` before any byte is written (never: the header is written on creation).
    pub fn is_empty(&self) -> bool {
        self.offset == 0
    }

    /// The sink, after the last record.
    pub fn finish(self) -> S {
        self.sink
    }

    fn record(
        &mut self,
        kind: u8,
        time_s: f64,
        payload_len: usize,
        payload: impl FnOnce(&mut Out<'_, S>) -> Result<(), LogErrorKind>,
    ) -> Result<(), LogError> {
        let error = |kind| LogError {
            record: Some(self.records),
            offset: self.offset,
            kind,
        };
        let body = 8 + payload_len;
        if body > MAX_BODY_LEN {
            return Err(error(LogErrorKind::TooLarge));
        }
        let mut o = Out {
            sink: &mut self.sink,
        };
        o.u8(kind)
            .and_then(|_| o.u16(body as u16))
            .and_then(|_| o.f64(time_s))
            .and_then(|_| payload(&mut o))
            .map_err(error)?;
        self.offset += RECORD_PREFIX_LEN + body;
        self.records += 1;
        Ok(())
    }

    /// An IMU increment over the interval ending at `r.time_s`.
    pub fn imu(&mut self, r: &ImuRecord) -> Result<(), LogError> {
        let i = r.increment;
        self.record(kind::IMU, r.time_s, IMU_BODY - 8, |o| {
            o.f64(i.dt)?;
            o.vec3(i.dtheta)?;
            o.vec3(i.dv)
        })
    }

    /// An altimeter sample.
    pub fn altimeter(&mut self, r: &AltimeterRecord) -> Result<(), LogError> {
        self.record(kind::ALTIMETER, r.time_s, ALTIMETER_BODY - 8, |o| {
            o.f64s(&[r.height_m, r.vertical_speed_mps])
        })
    }

    /// A truth state.
    pub fn truth(&mut self, r: &TruthRecord) -> Result<(), LogError> {
        self.record(kind::TRUTH, r.time_s, TRUTH_BODY - 8, |o| {
            o.f64s(&[r.latitude_rad, r.longitude_rad, r.height_m])?;
            o.vec3(r.velocity_enu_mps)?;
            let q = r.attitude;
            o.f64s(&[q.w, q.x, q.y, q.z])
        })
    }

    /// A GNSS epoch at log time `time_s`, receiver time tag `week`, `tow_s`.
    pub fn gnss(
        &mut self,
        time_s: f64,
        week: u16,
        tow_s: f64,
        satellites: &[SatelliteRecord],
    ) -> Result<(), LogError> {
        let count = u8::try_from(satellites.len()).map_err(|_| LogError {
            record: Some(self.records),
            offset: self.offset,
            kind: LogErrorKind::TooLarge,
        })?;
        let len = GNSS_FIXED - 8 + satellites.iter().map(|s| s.encoded_len()).sum::<usize>();
        self.record(kind::GNSS, time_s, len, |o| {
            o.u16(week)?;
            o.f64(tow_s)?;
            o.u8(count)?;
            satellites.iter().try_for_each(|s| write_satellite(o, s))
        })
    }

    /// A camera frame.
    pub fn camera(&mut self, time_s: f64, tracks: &[TrackRecord]) -> Result<(), LogError> {
        let count = u16::try_from(tracks.len()).map_err(|_| LogError {
            record: Some(self.records),
            offset: self.offset,
            kind: LogErrorKind::TooLarge,
        })?;
        let len = CAMERA_FIXED - 8 + tracks.len() * TRACK_LEN;
        self.record(kind::CAMERA, time_s, len, |o| {
            o.u16(count)?;
            tracks.iter().try_for_each(|t| {
                o.u32(t.track_id)?;
                o.u8(if t.terrain_height_m.is_some() {
                    FLAG_TERRAIN
                } else {
                    0
                })?;
                o.f64s(&t.z)?;
                o.f64(t.terrain_height_m.unwrap_or(0.0))
            })
        })
    }

    /// A record of any kind with an opaque payload (extensions; tests of skipping).
    pub fn raw(&mut self, kind: u8, time_s: f64, payload: &[u8]) -> Result<(), LogError> {
        self.record(kind, time_s, payload.len(), |o| o.bytes(payload))
    }
}

fn write_satellite<S: Sink>(o: &mut Out<'_, S>, s: &SatelliteRecord) -> Result<(), LogErrorKind> {
    let source = match s.source {
        SatelliteSource::State(_) => SOURCE_STATE,
        SatelliteSource::Ephemeris(_) => SOURCE_EPHEMERIS,
    };
    o.u8(source)?;
    o.u8(if s.pseudorange_rate_mps.is_some() {
        FLAG_RATE
    } else {
        0
    })?;
    o.f64(s.pseudorange_m)?;
    if let Some(rate) = s.pseudorange_rate_mps {
        o.f64(rate)?;
    }
    match s.source {
        SatelliteSource::State(st) => {
            o.u8(st.prn)?;
            o.f64(st.time_s)?;
            o.vec3(st.position_ecef_m)?;
            o.vec3(st.velocity_ecef_mps)?;
            o.f64s(&[
                st.clock_bias_s,
                st.clock_drift_s_per_s,
                st.relativistic_s,
                st.tgd_s,
                0.0,
            ])
        }
        SatelliteSource::Ephemeris(e) => {
            o.u8(e.prn)?;
            o.u16(e.week)?;
            o.u16(e.iode)?;
            o.u16(e.health)?;
            o.f64s(&[
                e.toc_s,
                e.af0,
                e.af1,
                e.af2,
                e.crs,
                e.delta_n,
                e.m0,
                e.cuc,
                e.eccentricity,
                e.cus,
                e.sqrt_a,
                e.toe_s,
                e.cic,
                e.omega0,
                e.cis,
                e.i0,
                e.crc,
                e.argument_of_perigee,
                e.omega_dot,
                e.idot,
                e.tgd_s,
            ])
        }
    }
}

#[cfg(test)]
mod tests;
