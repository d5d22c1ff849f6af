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
    /// The camera ray does not reach the terrain (points at or above the horizon), or meets
    /// the level plane of a triangulated landmark at too shallow an angle to place it.
    RayMissesTerrain,
    /// Map building by triangulation: the new track is held until its ray has turned far
    /// enough from its first sighting's to be intersected with it (not an error of the input;
    /// the sighting is not used).
    Triangulating,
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
            Self::Triangulating => {
                f.write_str("the new track is held until it has parallax enough to triangulate")
            }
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

/// The camera ray of normalised image point `z` from the camera at `pose`, mounted with
/// rotation `camera_to_body` at lever arm `lever` (body axes, m, from the INS reference point),
/// meets the level plane at height `height` (m, same datum as `pose.h`), ascending or
/// descending: returns the point, ECEF relative to the local origin. The camera position and
/// height are the landmark blocks' `S_t` and `cam_h` (`models/blocks/landmarks.ron`), so a
/// reference built here is the one the model's initialisation differentiates. Rays within
/// [`MIN_PLANE_ELEVATION`] of the plane are refused: a height error would move the point
/// along them without bound.
///
/// Errors: non-finite input, a ray along the plane or one that moves away from it.
pub fn ray_level_plane_intersection<T: Real>(
    pose: &NavSnapshot<T>,
    camera_to_body: &Mat3<T>,
    lever: Vec3<T>,
    z: [T; 2],
    height: T,
) -> Result<[T; 3], LandmarkError> {
    if !(pose.is_finite()
        && camera_to_body.is_finite()
        && lever.is_finite()
        && z.iter().all(|v| v.is_finite())
        && height.is_finite())
    {
        return Err(LandmarkError::NonFinite);
    }
    let (camera, ray) = camera_ray(pose, camera_to_body, lever, z);
    let up = rotation_enu_to_ecef(pose.lat, pose.lon).col(2);
    let climb = up.dot(ray);
    let camera_height = pose.h + Mat3::from_rows(pose.c_bn).mul_vec(lever).z;
    if !(climb.abs() >= T::from_f64(MIN_PLANE_ELEVATION) * ray.norm()) {
        return Err(LandmarkError::RayMissesTerrain);
    }
    let t = (height - camera_height) / climb;
    if !(t > T::ZERO) {
        return Err(LandmarkError::RayMissesTerrain);
    }
    let p = camera + ray.scale(t);
    if !p.is_finite() {
        return Err(LandmarkError::NonFinite);
    }
    Ok(p.to_array())
}

/// Sine of the smallest angle between a camera ray and the level plane of a triangulated
/// landmark that [`ray_level_plane_intersection`] accepts (0.1: 5.7 degrees; the plane's
/// height error then moves the point along the ray by at most 10 times as much).
pub const MIN_PLANE_ELEVATION: f64 = 0.1;

/// The camera position (ECEF relative to the local origin) and the ray of image point `z`
/// (ECEF, `[u, v, 1]` in camera axes rotated, not normalised).
fn camera_ray<T: Real>(
    pose: &NavSnapshot<T>,
    camera_to_body: &Mat3<T>,
    lever: Vec3<T>,
    z: [T; 2],
) -> (Vec3<T>, Vec3<T>) {
    let c1 = rotation_enu_to_ecef(pose.lat, pose.lon);
    let body_to_ecef = c1.mul_mat(&Mat3::from_rows(pose.c_bn));
    let camera = Vec3::from_array(pose.r_e) + body_to_ecef.mul_vec(lever);
    let ray = body_to_ecef
        .mul_mat(camera_to_body)
        .mul_vec(Vec3::new(z[0], z[1], T::ONE));
    (camera, ray)
}

/// Why two rays gave no point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoIntersection {
    /// The rays are less than the minimum parallax apart (not yet: wait for more).
    TooLittleParallax,
    /// Parallax enough, but the point is not in front of both cameras, or the input is
    /// degenerate (a zero or non-finite ray): the two sightings do not belong together.
    Inconsistent,
}

/// Where two sightings of one landmark put it: the midpoint of the shortest segment between
/// the rays `camera_a + s ray_a` and `camera_b + t ray_b` (any lengths), if the rays are at
/// least `min_parallax` (rad) apart and the point lies in front of both cameras.
pub fn triangulate<T: Real>(
    camera_a: Vec3<T>,
    ray_a: Vec3<T>,
    camera_b: Vec3<T>,
    ray_b: Vec3<T>,
    min_parallax: T,
) -> Result<Vec3<T>, NoIntersection> {
    let (na, nb) = (ray_a.norm(), ray_b.norm());
    if !(na > T::ZERO && nb > T::ZERO) {
        return Err(NoIntersection::Inconsistent);
    }
    let (da, db) = (ray_a.scale(T::ONE / na), ray_b.scale(T::ONE / nb));
    let cos = da.dot(db);
    let sin2 = T::ONE - cos * cos;
    let min_sin = min_parallax.sin();
    if !(cos > T::ZERO) {
        // Rays 90 degrees or more apart (or NaN): no landmark is seen like that.
        return Err(NoIntersection::Inconsistent);
    }
    if sin2 < min_sin * min_sin {
        return Err(NoIntersection::TooLittleParallax);
    }
    let w = camera_a - camera_b;
    let (d, e) = (da.dot(w), db.dot(w));
    let s = (cos * e - d) / sin2;
    let t = (e - cos * d) / sin2;
    if !(s > T::ZERO && t > T::ZERO) {
        return Err(NoIntersection::Inconsistent);
    }
    let p = (camera_a + da.scale(s) + camera_b + db.scale(t)).scale(T::from_f64(0.5));
    if p.is_finite() {
        Ok(p)
    } else {
        Err(NoIntersection::Inconsistent)
    }
}

/// How many new tracks the manager holds for triangulation (oldest replaced first). More than
/// a tracker keeps at once (EuRoC: at most 38 per frame), so that a waiting track is not
/// evicted and restarted: on EuRoC, 64 and 96 give the same run, 32 a drift of 1.1 %, 24 of
/// 3.7 % and 16 of 34 % (measured with `--example euroc`).
pub const CANDIDATE_CAPACITY: usize = 64;

/// A new track's first sighting, held until it can be triangulated.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Candidate<T> {
    track_id: u32,
    camera: Vec3<T>,
    ray: Vec3<T>,
    frame: u32,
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
    camera_lever: Vec3<T>,
    max_unseen_frames: u32,
    frame: u32,
    min_parallax: Option<T>,
    candidates: [Option<Candidate<T>>; CANDIDATE_CAPACITY],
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
            camera_lever: Vec3::zero(),
            max_unseen_frames,
            frame: 0,
            min_parallax: None,
            candidates: [None; CANDIDATE_CAPACITY],
        }
    }

    /// The camera's lever arm from the INS reference point (body axes, m), as the model's
    /// camera block declares it: map building references landmarks from the camera there.
    pub fn with_camera_lever(mut self, lever: Vec3<T>) -> Self {
        self.camera_lever = lever;
        self
    }

    /// Map building by triangulation instead of the terrain: a new track is held (up to
    /// [`CANDIDATE_CAPACITY`] at a time) until its ray has turned by `min_parallax` (rad)
    /// from its first sighting's; the two rays are intersected, and the slot is initialised
    /// through the model's map-building initialisation on the level plane through that point
    /// (its height stands for `h_ground`, the model's `sigma_terrain` for the triangulation's
    /// height error). For scenes that are not a terrain below the camera, e.g. indoors.
    pub fn with_triangulation(mut self, min_parallax: T) -> Self {
        self.min_parallax = Some(min_parallax);
        self
    }

    /// Whether map building triangulates (see [`Self::with_triangulation`]).
    pub fn triangulates(&self) -> bool {
        self.min_parallax.is_some()
    }

    /// The height (same datum as `pose.h`) of the level plane through `slot`'s reference,
    /// seen from `pose`: where the moving-object screen intersects a triangulated landmark's
    /// rays.
    pub fn reference_height(&self, slot: usize, pose: &NavSnapshot<T>) -> Option<T> {
        let entry = self.entry(slot)?;
        let up = rotation_enu_to_ecef(pose.lat, pose.lon).col(2);
        let offset = Vec3::from_array(entry.reference) - Vec3::from_array(pose.r_e);
        Some(pose.h + up.dot(offset))
    }

    /// The triangulated height of `track_id` seen at `z` from `pose`, or why not yet: the
    /// first sighting is stored, too little parallax keeps it waiting, a failed intersection
    /// (behind a camera, e.g. a re-associated track) restarts it from this sighting.
    fn triangulated_height(
        &mut self,
        pose: &NavSnapshot<T>,
        track_id: u32,
        z: [T; 2],
        min_parallax: T,
    ) -> Result<T, LandmarkError> {
        let (camera, ray) = camera_ray(pose, &self.camera_to_body, self.camera_lever, z);
        let now = Candidate {
            track_id,
            camera,
            ray,
            frame: self.frame,
        };
        let held = self
            .candidates
            .iter()
            .position(|c| c.is_some_and(|c| c.track_id == track_id));
        let Some(k) = held else {
            // A free entry, else the oldest.
            let age =
                |c: &Option<Candidate<T>>| c.map_or(u32::MAX, |c| self.frame.wrapping_sub(c.frame));
            let k = (0..CANDIDATE_CAPACITY)
                .max_by_key(|&k| age(&self.candidates[k]))
                .unwrap_or(0);
            self.candidates[k] = Some(now);
            return Err(LandmarkError::Triangulating);
        };
        let Some(first) = self.candidates[k] else {
            return Err(LandmarkError::UnknownTrack);
        };
        let p = match triangulate(first.camera, first.ray, camera, ray, min_parallax) {
            Ok(p) => p,
            Err(NoIntersection::TooLittleParallax) => return Err(LandmarkError::Triangulating),
            Err(NoIntersection::Inconsistent) => {
                // The sightings do not belong together (e.g. a re-associated track): restart.
                self.candidates[k] = Some(now);
                return Err(LandmarkError::Triangulating);
            }
        };
        let up = rotation_enu_to_ecef(pose.lat, pose.lon).col(2);
        Ok(pose.h + up.dot(p - Vec3::from_array(pose.r_e)))
    }

    fn forget_candidate(&mut self, track_id: u32) {
        for c in &mut self.candidates {
            if c.is_some_and(|c| c.track_id == track_id) {
                *c = None;
            }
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
        let free = self.slots.iter().position(|s| s.is_none());
        let from_map = match self.mode {
            LandmarkMode::MapBuilding => None,
            LandmarkMode::MapBased => Some(map.lookup(track_id).ok_or(LandmarkError::NotInMap)?),
            LandmarkMode::Combined => map.lookup(track_id),
        };
        let (slot, reference, source, use_now) = match from_map {
            Some(entry) => {
                let slot = free.ok_or(LandmarkError::TableFull)?;
                if !(entry.position.iter().all(|v| v.is_finite()) && entry.sigma.is_finite()) {
                    return Err(LandmarkError::NonFinite);
                }
                filter.init_landmark_map_based(slot, entry.sigma)?;
                (slot, entry.position, ReferenceSource::Map, true)
            }
            None => {
                // Held tracks are recorded even while the table is full, so that they are
                // ready when a slot frees.
                let (p, height, slope) = match self.min_parallax {
                    Some(min) => {
                        let height = self.triangulated_height(pose, track_id, z, min)?;
                        let p = ray_level_plane_intersection(
                            pose,
                            &self.camera_to_body,
                            self.camera_lever,
                            z,
                            height,
                        )?;
                        (p, height, [T::ZERO; 2])
                    }
                    None => {
                        // No work for a sighting that cannot get a slot.
                        free.ok_or(LandmarkError::TableFull)?;
                        let p = ray_terrain_intersection(
                            pose,
                            &self.camera_to_body,
                            z,
                            terrain.height,
                        )?;
                        (p, terrain.height, terrain.slope)
                    }
                };
                let slot = free.ok_or(LandmarkError::TableFull)?;
                // The filter derives the error of `p` from the same sighting.
                filter.init_landmark_map_building(slot, inputs, z, height, slope)?;
                self.forget_candidate(track_id);
                (slot, p, ReferenceSource::Built, false)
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

    /// The camera model's image of ECEF point `l` from `pose` with mount `m` at `lever`: the
    /// oracle for the triangulation tests.
    fn image_of(
        pose: &NavSnapshot<f64>,
        m: &Mat3<f64>,
        lever: Vec3<f64>,
        l: Vec3<f64>,
    ) -> [f64; 2] {
        let c = rotation_enu_to_ecef(pose.lat, pose.lon).mul_mat(&Mat3::from_rows(pose.c_bn));
        let camera = Vec3::from_array(pose.r_e) + c.mul_vec(lever);
        let q = c.mul_mat(m).transpose().mul_vec(l - camera);
        [q.x / q.z, q.y / q.z]
    }

    /// Moved `east` metres east at the same height (flat Earth over the baseline).
    fn moved(pose: &NavSnapshot<f64>, east: f64) -> NavSnapshot<f64> {
        let step = rotation_enu_to_ecef(pose.lat, pose.lon).mul_vec(Vec3::new(east, 0.0, 0.0));
        NavSnapshot {
            r_e: (Vec3::from_array(pose.r_e) + step).to_array(),
            ..*pose
        }
    }

    /// The level-plane intersection puts the point where the camera, lever arm included,
    /// images it; it takes rays that climb to a plane above, and refuses rays that move away
    /// from the plane or run along it.
    #[test]
    fn level_plane_intersection_follows_the_camera_model_with_its_lever_arm() {
        let p = pose();
        let lever = Vec3::new(0.4, -0.3, 0.2);
        let z = [0.12, -0.07];
        let q = ray_level_plane_intersection(&p, &nadir(), lever, z, 500.0).unwrap();
        let back = image_of(&p, &nadir(), lever, Vec3::from_array(q));
        assert!((back[0] - z[0]).abs() < 1e-12 && (back[1] - z[1]).abs() < 1e-12);
        let up = rotation_enu_to_ecef(p.lat, p.lon).col(2);
        let height = p.h + up.dot(Vec3::from_array(q) - Vec3::from_array(p.r_e));
        assert!((height - 500.0).abs() < 1e-9, "{height}");
        // Looking up: a plane above is reached, one below is not.
        let mut upward = p;
        upward.c_bn = Mat3::<f64>::identity().m;
        assert!(ray_level_plane_intersection(&upward, &nadir(), lever, [0.0; 2], 900.0).is_ok());
        let below = ray_level_plane_intersection(&upward, &nadir(), lever, [0.0; 2], 700.0);
        assert_eq!(below, Err(LandmarkError::RayMissesTerrain));
        // Looking east, image x up: a ray climbing 3 degrees (under MIN_PLANE_ELEVATION) is
        // refused, one climbing 10 degrees reaches the plane above.
        let mut east = p;
        east.c_bn = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let climbing = |deg: f64| [deg.to_radians().tan(), 0.0];
        let along = ray_level_plane_intersection(&east, &nadir(), lever, climbing(3.0), 900.0);
        assert_eq!(along, Err(LandmarkError::RayMissesTerrain));
        assert!(
            ray_level_plane_intersection(&east, &nadir(), lever, climbing(10.0), 900.0).is_ok()
        );
        let nan = ray_level_plane_intersection(&p, &nadir(), lever, [f64::NAN, 0.0], 500.0);
        assert_eq!(nan, Err(LandmarkError::NonFinite));
    }

    /// Two rays through a known point meet there; too little parallax or a point behind a
    /// camera gives nothing.
    #[test]
    fn triangulation_finds_the_point_both_rays_see() {
        let l = Vec3::new(3.0, -2.0, 10.0);
        let (a, b) = (Vec3::new(0.0, 0.0, 0.0), Vec3::new(2.0, 0.5, 0.0));
        let p = triangulate(a, (l - a).scale(3.0), b, l - b, 5f64.to_radians()).unwrap();
        assert!((p - l).norm() < 1e-12, "{p:?}");
        // 11.4 degrees apart: refused at 12, accepted at 11.
        assert_eq!(
            triangulate(a, l - a, b, l - b, 12f64.to_radians()),
            Err(NoIntersection::TooLittleParallax)
        );
        assert!(triangulate(a, l - a, b, l - b, 11f64.to_radians()).is_ok());
        // Rays that diverge (the point would be behind the cameras).
        assert_eq!(
            triangulate(a, a - l, b, b - l, 5f64.to_radians()),
            Err(NoIntersection::Inconsistent)
        );
        assert_eq!(
            triangulate(a, Vec3::zero(), b, l - b, 5f64.to_radians()),
            Err(NoIntersection::Inconsistent)
        );
    }

    /// With triangulation on, a new track is held (filter untouched) until its ray has turned
    /// by the minimum parallax; then the slot is initialised on the level plane through the
    /// point, which the reference lands on, as the filter's own map-building initialisation
    /// with that height would do.
    #[test]
    fn triangulated_map_building_waits_for_parallax_then_references_the_point() {
        let lever = Vec3::new(0.4, -0.3, 0.2);
        let p1 = pose();
        let landmark = Vec3::from_array(
            ray_level_plane_intersection(&p1, &nadir(), lever, [0.05, -0.02], 500.0).unwrap(),
        );
        let mut f = filter();
        let untouched = f.clone();
        let mut m = LandmarkManager::<f64, 3>::new(LandmarkMode::MapBuilding, nadir(), 50)
            .with_camera_lever(lever)
            .with_triangulation(5f64.to_radians());
        assert!(m.triangulates());
        let level = TerrainSample::level(0.0); // ignored when triangulating
        let sight = |m: &mut LandmarkManager<f64, 3>, f: &mut Filter, east: f64| {
            let p = moved(&p1, east);
            m.begin_frame();
            m.observe(
                f,
                &p,
                &p,
                42,
                image_of(&p, &nadir(), lever, landmark),
                &NoMap,
                level,
            )
        };
        // 300 m below: 10 m east is 1.9 degrees, 40 m is 7.6.
        assert_eq!(
            sight(&mut m, &mut f, 0.0),
            Err(LandmarkError::Triangulating)
        );
        assert_eq!(
            sight(&mut m, &mut f, 10.0),
            Err(LandmarkError::Triangulating)
        );
        assert_eq!((&f, m.occupied()), (&untouched, 0));
        let s = sight(&mut m, &mut f, 40.0).unwrap();
        assert!(s.initialised && !s.use_now);
        assert!((Vec3::from_array(s.reference) - landmark).norm() < 1e-6);
        let p3 = moved(&p1, 40.0);
        let mut direct = untouched.clone();
        let z3 = image_of(&p3, &nadir(), lever, landmark);
        direct
            .init_landmark_map_building(s.slot, &p3, z3, 500.0, [0.0; 2])
            .unwrap();
        let (i, n) = (5 + 3 * s.slot, 5 + 3 * 3);
        for r in i..i + 3 {
            for c in 0..n {
                let (got, want) = (
                    f.covariance(r, c).unwrap(),
                    direct.covariance(r, c).unwrap(),
                );
                assert!(
                    (got - want).abs() <= 1e-6 * want.abs().max(1.0),
                    "P[{r}][{c}] {got} {want}"
                );
            }
        }
        assert!((m.reference_height(s.slot, &p3).unwrap() - 500.0).abs() < 1e-6);
        // The held first sighting is gone: the track now has its slot.
        let again = sight(&mut m, &mut f, 41.0).unwrap();
        assert_eq!(
            (again.slot, again.initialised, again.use_now),
            (s.slot, false, true)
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
