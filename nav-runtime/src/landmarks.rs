//! Landmark manager: maps image-tracker track ids to the filter's fixed landmark slots,
//! initialises a slot at first sight (from an a-priori map, by map building from the INS pose,
//! camera ray and terrain height, or combined), recycles slots when tracks end or go stale,
//! and never uses more slots than the filter has. No heap: `N` slots in a fixed array.
//!
//! Errors are values and change nothing: an unknown or banned track, a full table, a
//! non-finite input, or a filter that refuses the initialisation.

// Negated comparisons are deliberate: a NaN must fail every range check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::filter::{FilterError, LandmarkFilter, NavSnapshot};
use crate::geodesy::rotation_enu_to_ecef;
use crate::math::{Mat3, Real, Vec3};

/// How many rejected track ids the manager remembers (oldest forgotten first).
pub const BANNED_CAPACITY: usize = 32;

/// How first sightings are initialised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LandmarkMode {
    /// Only landmarks the a-priori map knows are used.
    MapBased,
    /// Every landmark is referenced from the INS at first sight (SLAM-like).
    MapBuilding,
    /// Map when the map knows the id, map building otherwise.
    Combined,
}

/// Where a slot's reference position came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceSource {
    /// The a-priori map.
    Map,
    /// Map building from the INS at first sight.
    Built,
}

/// An a-priori map entry: ECEF position relative to the local origin (m) and its per-axis
/// standard deviation (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapEntry<T> {
    /// Position, ECEF relative to the local origin, m.
    pub position: [T; 3],
    /// Per-axis standard deviation, m.
    pub sigma: T,
}

/// A lookup of landmark id -> map entry supplied by the caller (any closure works).
pub trait LandmarkMap<T> {
    /// The entry for `id`, if the map knows it.
    fn lookup(&self, id: u32) -> Option<MapEntry<T>>;
}

impl<T, F: Fn(u32) -> Option<MapEntry<T>>> LandmarkMap<T> for F {
    fn lookup(&self, id: u32) -> Option<MapEntry<T>> {
        self(id)
    }
}

/// A map that knows nothing (for pure map building).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoMap;

impl<T> LandmarkMap<T> for NoMap {
    fn lookup(&self, _id: u32) -> Option<MapEntry<T>> {
        None
    }
}

/// Why the manager did nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LandmarkError {
    /// An input was NaN or infinite.
    NonFinite,
    /// Every slot is taken: the new track was not added.
    TableFull,
    /// The track id is not in the table.
    UnknownTrack,
    /// The track was rejected earlier (moving object) and is ignored.
    BannedTrack,
    /// Map-based mode and the map does not know this landmark.
    NotInMap,
    /// The camera ray does not reach the terrain (points at or above the horizon).
    RayMissesTerrain,
    /// The manager has more slots than the filter (`N > F::SLOTS`).
    TooManySlots,
    /// The filter refused the call.
    Filter(FilterError),
}

impl core::fmt::Display for LandmarkError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite => f.write_str("a landmark input was NaN or infinite"),
            Self::TableFull => f.write_str("every landmark slot is taken"),
            Self::UnknownTrack => f.write_str("no such track"),
            Self::BannedTrack => f.write_str("the track was rejected earlier"),
            Self::NotInMap => f.write_str("the map does not know this landmark"),
            Self::RayMissesTerrain => f.write_str("the camera ray does not reach the terrain"),
            Self::TooManySlots => f.write_str("more manager slots than filter slots"),
            Self::Filter(e) => write!(f, "filter: {e}"),
        }
    }
}

impl core::error::Error for LandmarkError {}

impl From<FilterError> for LandmarkError {
    fn from(e: FilterError) -> Self {
        Self::Filter(e)
    }
}

/// One occupied slot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlotEntry<T> {
    /// Tracker's id.
    pub track_id: u32,
    /// Reference position, ECEF relative to the local origin, m.
    pub reference: [T; 3],
    /// Map or map building.
    pub source: ReferenceSource,
    /// Frame of first sight.
    pub first_frame: u32,
    /// Frame of the latest sight.
    pub last_frame: u32,
}

/// What [`LandmarkManager::observe`] decided for one sighting.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sighting<T> {
    /// The track's slot.
    pub slot: usize,
    /// Its reference position (ECEF relative to the local origin), for `update_landmark`.
    pub reference: [T; 3],
    /// The slot was initialised by this call.
    pub initialised: bool,
    /// The filter may be updated with this sighting now (`false` right after a map-building
    /// initialisation: that sighting defined the reference and carries no new information).
    pub use_now: bool,
}

/// The camera ray of normalised image point `z` meets the horizontal terrain plane at height
/// `terrain_height` (m, same datum as `pose.h`): returns the point, ECEF relative to the
/// local origin. The plane is the local level through the point below the camera (flat-Earth
/// over the camera footprint).
///
/// Errors: non-finite input or a ray that does not descend.
pub fn ray_terrain_intersection<T: Real>(
    pose: &NavSnapshot<T>,
    camera_to_body: &Mat3<T>,
    z: [T; 2],
    terrain_height: T,
) -> Result<[T; 3], LandmarkError> {
    if !(pose.is_finite()
        && camera_to_body.is_finite()
        && z.iter().all(|v| v.is_finite())
        && terrain_height.is_finite())
    {
        return Err(LandmarkError::NonFinite);
    }
    let c1 = rotation_enu_to_ecef(pose.lat, pose.lon);
    let a = c1
        .mul_mat(&Mat3::from_rows(pose.c_bn))
        .mul_mat(camera_to_body);
    let ray = a.mul_vec(Vec3::new(z[0], z[1], T::ONE));
    let descent = c1.col(2).dot(ray);
    if !(descent < T::ZERO) {
        return Err(LandmarkError::RayMissesTerrain);
    }
    let t = (terrain_height - pose.h) / descent;
    if !(t > T::ZERO) {
        // Camera at or below the terrain.
        return Err(LandmarkError::RayMissesTerrain);
    }
    let p = Vec3::from_array(pose.r_e) + ray.scale(t);
    if !p.is_finite() {
        return Err(LandmarkError::NonFinite);
    }
    Ok(p.to_array())
}

/// The terrain under a sighting, as the terrain model gives it at the ground point the INS
/// pose puts the camera ray on.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TerrainSample<T> {
    /// Height (m, same datum as the INS altitude).
    pub height: T,
    /// Gradient (dh/dE, dh/dN), m per m: how far the height is off per metre of INS
    /// horizontal position error (see [`LandmarkFilter::init_landmark_map_building`]).
    pub slope: [T; 2],
}

impl<T: Real> TerrainSample<T> {
    /// Level terrain at `height`.
    pub fn level(height: T) -> Self {
        Self {
            height,
            slope: [T::ZERO; 2],
        }
    }

    fn is_finite(&self) -> bool {
        self.height.is_finite() && self.slope.iter().all(|v| v.is_finite())
    }
}

/// Track-id -> slot table for `N` slots.
#[derive(Clone, Debug, PartialEq)]
pub struct LandmarkManager<T, const N: usize> {
    slots: [Option<SlotEntry<T>>; N],
    banned: [u32; BANNED_CAPACITY],
    banned_count: usize,
    mode: LandmarkMode,
    camera_to_body: Mat3<T>,
    max_unseen_frames: u32,
    frame: u32,
}

impl<T: Real, const N: usize> LandmarkManager<T, N> {
    /// An empty table. `camera_to_body` is the camera mount `M` used for map building;
    /// tracks not seen for more than `max_unseen_frames` frames are recycled by
    /// [`Self::expire_stale`].
    pub fn new(mode: LandmarkMode, camera_to_body: Mat3<T>, max_unseen_frames: u32) -> Self {
        Self {
            slots: [None; N],
            banned: [0; BANNED_CAPACITY],
            banned_count: 0,
            mode,
            camera_to_body,
            max_unseen_frames,
            frame: 0,
        }
    }

    /// The current frame number.
    pub fn frame(&self) -> u32 {
        self.frame
    }

    /// Start a new camera frame.
    pub fn begin_frame(&mut self) {
        self.frame = self.frame.wrapping_add(1);
    }

    /// The mode.
    pub fn mode(&self) -> LandmarkMode {
        self.mode
    }

    /// The slot of `track_id`, if it has one.
    pub fn slot_of(&self, track_id: u32) -> Option<usize> {
        self.slots
            .iter()
            .position(|s| s.is_some_and(|e| e.track_id == track_id))
    }

    /// The entry in `slot`.
    pub fn entry(&self, slot: usize) -> Option<SlotEntry<T>> {
        self.slots.get(slot).copied().flatten()
    }

    /// Number of occupied slots.
    pub fn occupied(&self) -> usize {
        self.slots.iter().filter(|s| s.is_some()).count()
    }

    /// Whether `track_id` was rejected earlier.
    pub fn is_banned(&self, track_id: u32) -> bool {
        self.banned[..self.banned_count.min(BANNED_CAPACITY)].contains(&track_id)
    }

    fn check_capacity<F: LandmarkFilter>() -> Result<(), LandmarkError> {
        if N > F::SLOTS {
            Err(LandmarkError::TooManySlots)
        } else {
            Ok(())
        }
    }

    /// Handle one sighting of `track_id` at normalised image point `z` in the current frame:
    /// an existing track returns its slot; a new one gets a free slot, initialised from the
    /// map (`map`) or by map building (ray from `pose` to the terrain at `terrain.height`)
    /// as the mode says.
    ///
    /// `inputs` are the filter's inputs for the same instant as `pose`.
    ///
    /// Errors (table and filter unchanged): see [`LandmarkError`].
    #[allow(clippy::too_many_arguments)]
    pub fn observe<F: LandmarkFilter<Real = T>, M: LandmarkMap<T>>(
        &mut self,
        filter: &mut F,
        inputs: &F::Inputs,
        pose: &NavSnapshot<T>,
        track_id: u32,
        z: [T; 2],
        map: &M,
        terrain: TerrainSample<T>,
    ) -> Result<Sighting<T>, LandmarkError> {
        Self::check_capacity::<F>()?;
        if !(z.iter().all(|v| v.is_finite()) && pose.is_finite() && terrain.is_finite()) {
            return Err(LandmarkError::NonFinite);
        }
        if self.is_banned(track_id) {
            return Err(LandmarkError::BannedTrack);
        }
        if let Some(slot) = self.slot_of(track_id) {
            let frame = self.frame;
            let entry = self.slots[slot]
                .as_mut()
                .ok_or(LandmarkError::UnknownTrack)?;
            entry.last_frame = frame;
            return Ok(Sighting {
                slot,
                reference: entry.reference,
                initialised: false,
                use_now: true,
            });
        }
        let slot = self
            .slots
            .iter()
            .position(|s| s.is_none())
            .ok_or(LandmarkError::TableFull)?;
        let from_map = match self.mode {
            LandmarkMode::MapBuilding => None,
            LandmarkMode::MapBased => Some(map.lookup(track_id).ok_or(LandmarkError::NotInMap)?),
            LandmarkMode::Combined => map.lookup(track_id),
        };
        let (reference, source, use_now) = match from_map {
            Some(entry) => {
                if !(entry.position.iter().all(|v| v.is_finite()) && entry.sigma.is_finite()) {
                    return Err(LandmarkError::NonFinite);
                }
                filter.init_landmark_map_based(slot, entry.sigma)?;
                (entry.position, ReferenceSource::Map, true)
            }
            None => {
                let p = ray_terrain_intersection(pose, &self.camera_to_body, z, terrain.height)?;
                // The filter derives the error of `p` from the same sighting.
                filter.init_landmark_map_building(
                    slot,
                    inputs,
                    z,
                    terrain.height,
                    terrain.slope,
                )?;
                (p, ReferenceSource::Built, false)
            }
        };
        self.slots[slot] = Some(SlotEntry {
            track_id,
            reference,
            source,
            first_frame: self.frame,
            last_frame: self.frame,
        });
        Ok(Sighting {
            slot,
            reference,
            initialised: true,
            use_now,
        })
    }

    /// The tracker reports that `track_id` ended: drop its landmark and free the slot.
    /// Returns the freed slot.
    pub fn end_track<F: LandmarkFilter<Real = T>>(
        &mut self,
        filter: &mut F,
        track_id: u32,
    ) -> Result<usize, LandmarkError> {
        Self::check_capacity::<F>()?;
        let slot = self.slot_of(track_id).ok_or(LandmarkError::UnknownTrack)?;
        filter.drop_landmark(slot)?;
        self.slots[slot] = None;
        Ok(slot)
    }

    /// Reject `track_id` (a moving object): drop its slot and ignore the id from now on.
    /// Returns the freed slot.
    pub fn ban_track<F: LandmarkFilter<Real = T>>(
        &mut self,
        filter: &mut F,
        track_id: u32,
    ) -> Result<usize, LandmarkError> {
        let slot = self.end_track(filter, track_id)?;
        self.banned[self.banned_count % BANNED_CAPACITY] = track_id;
        self.banned_count += 1;
        Ok(slot)
    }

    /// Recycle every slot whose track was not seen for more than `max_unseen_frames` frames;
    /// returns a bit mask of the freed slots (slot `i` -> bit `i`, slots >= 64 not reported).
    /// Slots the filter refuses to drop stay (and the error is returned after the others).
    pub fn expire_stale<F: LandmarkFilter<Real = T>>(
        &mut self,
        filter: &mut F,
    ) -> Result<u64, LandmarkError> {
        Self::check_capacity::<F>()?;
        let mut freed = 0u64;
        let mut failure = None;
        for slot in 0..N {
            let Some(entry) = self.slots[slot] else {
                continue;
            };
            if self.frame.wrapping_sub(entry.last_frame) > self.max_unseen_frames {
                match filter.drop_landmark(slot) {
                    Ok(()) => {
                        self.slots[slot] = None;
                        if slot < 64 {
                            freed |= 1u64 << slot;
                        }
                    }
                    Err(e) => failure = Some(e),
                }
            }
        }
        match failure {
            Some(e) => Err(e.into()),
            None => Ok(freed),
        }
    }

    /// Move a closed-loop correction into `slot`'s reference: `reference -= delta` (the
    /// filter's landmark error estimate is computed − true). The caller then zeroes those
    /// states in the filter.
    pub fn correct_reference(&mut self, slot: usize, delta: [T; 3]) -> Result<(), LandmarkError> {
        if !delta.iter().all(|v| v.is_finite()) {
            return Err(LandmarkError::NonFinite);
        }
        let entry = self
            .slots
            .get_mut(slot)
            .and_then(|s| s.as_mut())
            .ok_or(LandmarkError::UnknownTrack)?;
        for (r, d) in entry.reference.iter_mut().zip(delta) {
            *r -= d;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::ErrorStateFilter;
    use crate::testing::{ReferenceConfig, ReferenceFilter};

    type Filter = ReferenceFilter<f64, 3, 14>;

    fn nadir() -> Mat3<f64> {
        Mat3::from_rows([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    }

    fn filter() -> Filter {
        Filter::new(ReferenceConfig {
            initial_position_sigma: 10.0,
            initial_clock_sigma: [100.0, 1.0],
            position_random_walk: 0.1,
            clock_noise: [0.1, 0.01],
            gnss_sigma: [1.0, 0.1],
            image_sigma: 1.0 / 800.0,
            terrain_sigma: 2.0,
            gate_false_alarm: 1e-4,
            max_dt: 1.0,
            camera_to_body: nadir(),
        })
        .unwrap()
    }

    fn pose() -> NavSnapshot<f64> {
        NavSnapshot {
            lat: 0.84,
            lon: 0.2,
            h: 800.0,
            c_bn: [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]],
            ..Default::default()
        }
    }

    fn map(id: u32) -> Option<MapEntry<f64>> {
        (id < 100).then_some(MapEntry {
            position: [id as f64, 0.0, -300.0],
            sigma: 0.5,
        })
    }

    /// The nadir ray through the image centre lands straight below, 300 m down; an off-centre
    /// point lands where the projection says (the camera model's prediction is the oracle).
    #[test]
    fn ray_meets_terrain_where_the_camera_model_images_it() {
        let p = pose();
        let below = ray_terrain_intersection(&p, &nadir(), [0.0, 0.0], 500.0).unwrap();
        let c1 = rotation_enu_to_ecef(p.lat, p.lon);
        let enu = c1.transpose().mul_vec(Vec3::from_array(below));
        assert!(enu.x.abs() < 1e-9 && enu.y.abs() < 1e-9 && (enu.z + 300.0).abs() < 1e-9);
        let z = [0.12, -0.07];
        let q = ray_terrain_intersection(&p, &nadir(), z, 500.0).unwrap();
        let a = c1.mul_mat(&Mat3::from_rows(p.c_bn)).mul_mat(&nadir());
        let cam = a.transpose().mul_vec(Vec3::from_array(q));
        assert!((cam.x / cam.z - z[0]).abs() < 1e-12 && (cam.y / cam.z - z[1]).abs() < 1e-12);
        // Looking up never meets the ground.
        let mut level = p;
        level.c_bn = [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]];
        let upward = ray_terrain_intersection(&level, &nadir(), [0.0, 0.0], 500.0);
        assert!(
            matches!(upward, Err(LandmarkError::RayMissesTerrain)),
            "{upward:?}"
        );
    }

    #[test]
    fn modes_initialise_from_map_or_by_building() {
        let level = TerrainSample::level(500.0);
        let p = pose();
        let mut f = filter();
        let mut m = LandmarkManager::<f64, 3>::new(LandmarkMode::Combined, nadir(), 2);
        m.begin_frame();
        let a = m
            .observe(&mut f, &p, &p, 7, [0.0, 0.0], &map, level)
            .unwrap();
        assert!(a.initialised && a.use_now);
        assert_eq!(m.entry(a.slot).unwrap().source, ReferenceSource::Map);
        assert_eq!(f.covariance(5 + 3 * a.slot, 5 + 3 * a.slot), Some(0.25));
        let direct = {
            let mut g = f.clone();
            g.init_landmark_map_building(1, &p, [0.1, 0.0], 500.0, [0.0; 2])
                .unwrap();
            g
        };
        let b = m
            .observe(&mut f, &p, &p, 500, [0.1, 0.0], &map, level)
            .unwrap();
        assert!(b.initialised && !b.use_now);
        // The manager hands the filter the sighting and terrain height it built the
        // reference from.
        assert_eq!((b.slot, &f), (1, &direct));
        assert_eq!(m.entry(b.slot).unwrap().source, ReferenceSource::Built);
        // Seen again: same slot, usable.
        let again = m
            .observe(&mut f, &p, &p, 500, [0.1, 0.0], &map, level)
            .unwrap();
        assert_eq!(
            (again.slot, again.initialised, again.use_now),
            (b.slot, false, true)
        );
        // Map-based mode refuses unknown landmarks, map building ignores the map.
        let mut mb = LandmarkManager::<f64, 3>::new(LandmarkMode::MapBased, nadir(), 2);
        let before = f.clone();
        let mut g = filter();
        assert_eq!(
            mb.observe(&mut g, &p, &p, 500, [0.0; 2], &map, level),
            Err(LandmarkError::NotInMap)
        );
        let mut build = LandmarkManager::<f64, 3>::new(LandmarkMode::MapBuilding, nadir(), 2);
        let s = build
            .observe(&mut g, &p, &p, 7, [0.0; 2], &map, level)
            .unwrap();
        assert_eq!(build.entry(s.slot).unwrap().source, ReferenceSource::Built);
        assert_eq!(f, before);
    }

    #[test]
    fn full_table_unknown_track_and_bad_input_change_nothing() {
        let level = TerrainSample::level(500.0);
        let p = pose();
        let mut f = filter();
        let mut m = LandmarkManager::<f64, 3>::new(LandmarkMode::MapBased, nadir(), 2);
        for id in 0..3 {
            m.observe(&mut f, &p, &p, id, [0.0; 2], &map, level)
                .unwrap();
        }
        let (f0, m0) = (f.clone(), m.clone());
        assert_eq!(
            m.observe(&mut f, &p, &p, 3, [0.0; 2], &map, level),
            Err(LandmarkError::TableFull)
        );
        assert_eq!(m.end_track(&mut f, 42), Err(LandmarkError::UnknownTrack));
        assert_eq!(
            m.observe(&mut f, &p, &p, 1, [f64::NAN, 0.0], &map, level),
            Err(LandmarkError::NonFinite)
        );
        let mut bad = p;
        bad.h = f64::INFINITY;
        assert_eq!(
            m.observe(&mut f, &p, &bad, 9, [0.0; 2], &map, level),
            Err(LandmarkError::NonFinite)
        );
        assert_eq!((&f, &m), (&f0, &m0));
        // More manager slots than filter slots is refused.
        let mut big = LandmarkManager::<f64, 4>::new(LandmarkMode::MapBased, nadir(), 2);
        assert_eq!(
            big.observe(&mut f, &p, &p, 1, [0.0; 2], &map, level),
            Err(LandmarkError::TooManySlots)
        );
    }

    #[test]
    fn slots_are_recycled_when_tracks_end_or_go_stale() {
        let level = TerrainSample::level(500.0);
        let p = pose();
        let mut f = filter();
        let mut m = LandmarkManager::<f64, 3>::new(LandmarkMode::MapBased, nadir(), 2);
        m.begin_frame();
        for id in 0..3 {
            m.observe(&mut f, &p, &p, id, [0.0; 2], &map, level)
                .unwrap();
        }
        let freed = m.end_track(&mut f, 1).unwrap();
        assert!(!f.slot_in_use(freed));
        let s = m
            .observe(&mut f, &p, &p, 10, [0.0; 2], &map, level)
            .unwrap();
        assert_eq!(s.slot, freed);
        // Track 0 keeps being seen; 2 and 10 go stale after more than 2 unseen frames.
        for _ in 0..3 {
            m.begin_frame();
            m.observe(&mut f, &p, &p, 0, [0.0; 2], &map, level).unwrap();
            assert_eq!(m.expire_stale(&mut f).unwrap() & 1, 0);
        }
        assert_eq!(m.occupied(), 1);
        assert_eq!(m.slot_of(0), Some(0));
        // A banned track is refused from then on.
        m.ban_track(&mut f, 0).unwrap();
        assert_eq!(
            m.observe(&mut f, &p, &p, 0, [0.0; 2], &map, level),
            Err(LandmarkError::BannedTrack)
        );
        assert_eq!(m.occupied(), 0);
    }
}
