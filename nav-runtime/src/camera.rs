//! Camera model for optical landmark measurements: pinhole intrinsics with radial-tangential
//! distortion, pixel ↔ normalized image plane conversion, the camera→body mount, and the
//! prediction of a landmark's image point by the collinearity equation `P = S + N·A·P′`.
//!
//! # Conventions
//! - Camera frame `c`: x right, y down (in the image), z forward along the optical axis.
//! - Normalized image plane: the plane z = 1 of the camera frame. A camera-frame vector `q`
//!   images at `P′ = (q_x/q_z, q_y/q_z, 1)`, so the collinearity scale is `N = q_z` (range along
//!   the optical axis; with a metric focal length f, image-plane metres are `f·P′` and N is q_z/f).
//! - Pixels: `u = f_x·x_d + c_x`, `v = f_y·y_d + c_y`, with `(x_d, y_d)` the distorted normalized
//!   point; pixel centres sit at integer coordinates (OpenCV), so the image covers
//!   `u ∈ [−½, width − ½]`, `v ∈ [−½, height − ½]`.
//! - Distortion: Brown-Conrady radial-tangential (OpenCV `k1 k2 p1 p2`), see [`Distortion`].
//! - `A = C1·C·M`: camera → ECEF, with `M` camera → body (FRD) from [`CameraMount`], `C` body →
//!   ENU from the INS, `C1` ENU → ECEF at the camera's latitude and longitude.
//!
//! Absolute ECEF positions are `f64` (the crate's precision policy, see [`crate::geodesy`]);
//! the difference `P − S` is formed in `f64` and only then converted to `T`.

use crate::geodesy::rotation_enu_to_ecef;
use crate::math::{Mat3, Real, Vec3};

/// Iteration limit of [`Intrinsics::undistort`].
pub const UNDISTORT_MAX_ITERATIONS: usize = 100;
/// Largest pixel residual [`Intrinsics::undistort`] accepts as converged.
pub const UNDISTORT_MAX_RESIDUAL_PX: f64 = 1e-3;
/// Tolerance on `MᵀM − I` accepted by [`CameraMount::new`].
pub const MOUNT_ORTHONORMALITY_TOLERANCE: f64 = 1e-6;

/// Why a camera computation was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraError {
    /// An input was NaN or infinite.
    NonFinite,
    /// Focal lengths or image size not positive.
    InvalidIntrinsics,
    /// The mount matrix is not a proper rotation.
    InvalidMount,
    /// The point lies beyond the region where the distortion polynomial is one-to-one.
    OutsideDistortionDomain,
    /// The fixed-point undistortion did not converge.
    UndistortionDidNotConverge,
    /// A negative minimum range was given to [`Camera::predict`].
    NegativeMinRange,
}

impl core::fmt::Display for CameraError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let msg = match self {
            Self::NonFinite => "camera input is NaN or infinite",
            Self::InvalidIntrinsics => "focal lengths and image size must be positive",
            Self::InvalidMount => "camera mount is not a proper rotation matrix",
            Self::OutsideDistortionDomain => {
                "point outside the one-to-one region of the distortion"
            }
            Self::UndistortionDidNotConverge => {
                "undistortion fixed-point iteration did not converge"
            }
            Self::NegativeMinRange => "minimum range must not be negative",
        };
        f.write_str(msg)
    }
}

impl core::error::Error for CameraError {}

/// A point on the normalized image plane (camera frame z = 1).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImagePoint<T> {
    /// `q_x / q_z`.
    pub x: T,
    /// `q_y / q_z`.
    pub y: T,
}

/// A pixel position (continuous; centres at integers).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pixel<T> {
    /// Column coordinate, increasing to the right.
    pub u: T,
    /// Row coordinate, increasing downwards.
    pub v: T,
}

/// Radial-tangential (Brown-Conrady, OpenCV) distortion of a normalized point `(x, y)`, r² = x²+y²:
/// `x_d = x(1 + k1 r² + k2 r⁴) + 2 p1 x y + p2 (r² + 2x²)`,
/// `y_d = y(1 + k1 r² + k2 r⁴) + p1 (r² + 2y²) + 2 p2 x y`. All zero means no distortion.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Distortion<T> {
    /// Second-order radial coefficient.
    pub k1: T,
    /// Fourth-order radial coefficient.
    pub k2: T,
    /// First tangential coefficient.
    pub p1: T,
    /// Second tangential coefficient.
    pub p2: T,
}

/// Pinhole camera intrinsics (pixels).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics<T> {
    fx: T,
    fy: T,
    cx: T,
    cy: T,
    width: T,
    height: T,
    distortion: Distortion<T>,
}

impl<T: Real> Intrinsics<T> {
    /// Build and validate: focal lengths `fx, fy` and image size `width, height` (pixels) must be
    /// positive, everything finite.
    pub fn new(
        fx: T,
        fy: T,
        cx: T,
        cy: T,
        width: T,
        height: T,
        distortion: Distortion<T>,
    ) -> Result<Self, CameraError> {
        let d = distortion;
        let all = [fx, fy, cx, cy, width, height, d.k1, d.k2, d.p1, d.p2];
        if !all.iter().all(|v| v.is_finite()) {
            return Err(CameraError::NonFinite);
        }
        if !(fx > T::ZERO && fy > T::ZERO && width > T::ZERO && height > T::ZERO) {
            return Err(CameraError::InvalidIntrinsics);
        }
        Ok(Self {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
            distortion,
        })
    }

    /// Focal lengths `(fx, fy)` in pixels.
    pub fn focal(&self) -> (T, T) {
        (self.fx, self.fy)
    }

    /// Principal point `(cx, cy)` in pixels.
    pub fn principal_point(&self) -> Pixel<T> {
        Pixel {
            u: self.cx,
            v: self.cy,
        }
    }

    /// The distortion coefficients.
    pub fn distortion(&self) -> Distortion<T> {
        self.distortion
    }

    /// Apply the distortion model to an undistorted normalized point.
    pub fn distort(&self, p: ImagePoint<T>) -> ImagePoint<T> {
        let Distortion { k1, k2, p1, p2 } = self.distortion;
        let two = T::from_f64(2.0);
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = T::ONE + k1 * r2 + k2 * r2 * r2;
        ImagePoint {
            x: x * radial + two * p1 * x * y + p2 * (r2 + two * x * x),
            y: y * radial + p1 * (r2 + two * y * y) + two * p2 * x * y,
        }
    }

    /// `true` while `r ↦ r(1 + k1 r² + k2 r⁴)` is still increasing at the point's radius, i.e. the
    /// radial distortion has not folded back (points beyond the fold can alias into the image).
    fn in_distortion_domain(&self, p: ImagePoint<T>) -> bool {
        let r2 = p.x * p.x + p.y * p.y;
        let d = &self.distortion;
        T::ONE + T::from_f64(3.0) * d.k1 * r2 + T::from_f64(5.0) * d.k2 * r2 * r2 > T::ZERO
    }

    /// Invert [`Self::distort`] by the fixed-point iteration
    /// `x ← (x_d − tangential(x)) / radial(x)` started at `x_d` (the OpenCV scheme), then verify
    /// the residual is below [`UNDISTORT_MAX_RESIDUAL_PX`] pixels.
    pub fn undistort(&self, pd: ImagePoint<T>) -> Result<ImagePoint<T>, CameraError> {
        if !(pd.x.is_finite() && pd.y.is_finite()) {
            return Err(CameraError::NonFinite);
        }
        let Distortion { k1, k2, p1, p2 } = self.distortion;
        let two = T::from_f64(2.0);
        let focal = if self.fx > self.fy { self.fx } else { self.fy };
        let mut p = pd;
        for _ in 0..UNDISTORT_MAX_ITERATIONS {
            let (x, y) = (p.x, p.y);
            let r2 = x * x + y * y;
            let radial = T::ONE + k1 * r2 + k2 * r2 * r2;
            if !radial.is_finite() || radial <= T::ZERO {
                return Err(CameraError::OutsideDistortionDomain);
            }
            let dx = two * p1 * x * y + p2 * (r2 + two * x * x);
            let dy = p1 * (r2 + two * y * y) + two * p2 * x * y;
            let next = ImagePoint {
                x: (pd.x - dx) / radial,
                y: (pd.y - dy) / radial,
            };
            let change = (next.x - x).abs() + (next.y - y).abs();
            p = next;
            // Stop once the update is far below a pixel; the residual check decides success.
            if change * focal < T::from_f64(1e-9) {
                break;
            }
        }
        let back = self.distort(p);
        let residual = ((back.x - pd.x).abs() + (back.y - pd.y).abs()) * focal;
        if !(residual.is_finite() && residual < T::from_f64(UNDISTORT_MAX_RESIDUAL_PX)) {
            return Err(CameraError::UndistortionDidNotConverge);
        }
        if !self.in_distortion_domain(p) {
            return Err(CameraError::OutsideDistortionDomain);
        }
        Ok(p)
    }

    /// Undistorted normalized point → pixel (distortion applied). Errors: non-finite input, or a
    /// point beyond the distortion's one-to-one region.
    pub fn normalized_to_pixel(&self, p: ImagePoint<T>) -> Result<Pixel<T>, CameraError> {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Err(CameraError::NonFinite);
        }
        if !self.in_distortion_domain(p) {
            return Err(CameraError::OutsideDistortionDomain);
        }
        let d = self.distort(p);
        Ok(Pixel {
            u: self.fx * d.x + self.cx,
            v: self.fy * d.y + self.cy,
        })
    }

    /// Pixel → undistorted normalized point (see [`Self::undistort`] for the errors).
    pub fn pixel_to_normalized(&self, px: Pixel<T>) -> Result<ImagePoint<T>, CameraError> {
        if !(px.u.is_finite() && px.v.is_finite()) {
            return Err(CameraError::NonFinite);
        }
        self.undistort(ImagePoint {
            x: (px.u - self.cx) / self.fx,
            y: (px.v - self.cy) / self.fy,
        })
    }

    /// `true` when the pixel lies on the image (`u ∈ [−½, width − ½]`, `v ∈ [−½, height − ½]`).
    pub fn contains(&self, px: Pixel<T>) -> bool {
        let half = T::from_f64(0.5);
        px.u >= -half && px.u <= self.width - half && px.v >= -half && px.v <= self.height - half
    }
}

/// How the camera sits on the body: rotation `M` (camera → body FRD) and lever arm (m, body FRD)
/// from the INS reference point to the camera's optical centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraMount<T> {
    camera_to_body: Mat3<T>,
    lever_arm_body: Vec3<T>,
}

impl<T: Real> CameraMount<T> {
    /// Build and validate: `M` must be orthonormal (to [`MOUNT_ORTHONORMALITY_TOLERANCE`]) with
    /// determinant +1, everything finite.
    pub fn new(camera_to_body: Mat3<T>, lever_arm_body: Vec3<T>) -> Result<Self, CameraError> {
        if !(camera_to_body.is_finite() && lever_arm_body.is_finite()) {
            return Err(CameraError::NonFinite);
        }
        let mtm = camera_to_body.transpose().mul_mat(&camera_to_body);
        let tol = T::from_f64(MOUNT_ORTHONORMALITY_TOLERANCE);
        for i in 0..3 {
            for j in 0..3 {
                let id = if i == j { T::ONE } else { T::ZERO };
                if (mtm.m[i][j] - id).abs() > tol {
                    return Err(CameraError::InvalidMount);
                }
            }
        }
        let det = camera_to_body
            .col(0)
            .cross(camera_to_body.col(1))
            .dot(camera_to_body.col(2));
        if det <= T::ZERO {
            return Err(CameraError::InvalidMount);
        }
        Ok(Self {
            camera_to_body,
            lever_arm_body,
        })
    }

    /// `M`, camera → body.
    pub fn camera_to_body(&self) -> Mat3<T> {
        self.camera_to_body
    }

    /// Lever arm (m, body FRD).
    pub fn lever_arm_body(&self) -> Vec3<T> {
        self.lever_arm_body
    }
}

/// Where the camera is and how it is turned, in ECEF: `S` and `A = C1·C·M`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraPose<T> {
    /// Optical centre S, ECEF (m, `f64` by the precision policy).
    pub position_ecef: Vec3<f64>,
    /// `A`, camera → ECEF.
    pub camera_to_ecef: Mat3<T>,
}

impl<T: Real> CameraPose<T> {
    /// Pose from the INS: body reference point `body_position_ecef` (m), its latitude/longitude
    /// (rad, for `C1`), attitude `c_bn` (body → ENU) and the mount.
    /// `S = r + C1·C·l`, `A = C1·C·M`. Errors: non-finite input.
    pub fn from_ins(
        body_position_ecef: Vec3<f64>,
        latitude: T,
        longitude: T,
        c_bn: &Mat3<T>,
        mount: &CameraMount<T>,
    ) -> Result<Self, CameraError> {
        if !(body_position_ecef.is_finite()
            && latitude.is_finite()
            && longitude.is_finite()
            && c_bn.is_finite())
        {
            return Err(CameraError::NonFinite);
        }
        let c1c = rotation_enu_to_ecef(latitude, longitude).mul_mat(c_bn);
        let lever: Vec3<f64> = c1c.mul_vec(mount.lever_arm_body).cast();
        Ok(Self {
            position_ecef: body_position_ecef + lever,
            camera_to_ecef: c1c.mul_mat(&mount.camera_to_body),
        })
    }
}

/// Whether a predicted landmark can be measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Visibility {
    /// In front of the camera and on the image.
    Visible,
    /// Depth `q_z` not above the minimum range (includes points behind the camera).
    TooCloseOrBehind,
    /// In front, but imaged off the sensor (or beyond the distortion's one-to-one region).
    OutsideImage,
}

/// The prediction of one landmark's image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection<T> {
    /// `q = Aᵀ (P − S)`, the landmark in the camera frame (m).
    pub camera_vector: Vec3<T>,
    /// Collinearity scale `N = q_z` (m along the optical axis).
    pub scale: T,
    /// `P′ = q / N` on the normalized image plane, when the depth exceeds the minimum range.
    pub image: Option<ImagePoint<T>>,
    /// The pixel of `P′` (distortion applied), when it exists.
    pub pixel: Option<Pixel<T>>,
    /// The visibility verdict.
    pub visibility: Visibility,
}

/// A calibrated camera: intrinsics plus mount.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera<T> {
    /// Intrinsics.
    pub intrinsics: Intrinsics<T>,
    /// Mount on the body.
    pub mount: CameraMount<T>,
}

impl<T: Real> Camera<T> {
    /// Predict the image of landmark `P` (ECEF, m) from `pose` by the collinearity equation
    /// `P′ = (1/N)·Aᵀ·(P − S)`, `N = q_z`. `min_range` (m, ≥ 0) is the smallest accepted depth.
    /// Errors: non-finite input or a negative `min_range`. Visibility is a verdict, not an error.
    pub fn predict(
        &self,
        landmark_ecef: Vec3<f64>,
        pose: &CameraPose<T>,
        min_range: T,
    ) -> Result<Projection<T>, CameraError> {
        if !(landmark_ecef.is_finite()
            && pose.position_ecef.is_finite()
            && pose.camera_to_ecef.is_finite()
            && min_range.is_finite())
        {
            return Err(CameraError::NonFinite);
        }
        if min_range < T::ZERO {
            return Err(CameraError::NegativeMinRange);
        }
        let delta: Vec3<T> = (landmark_ecef - pose.position_ecef).cast();
        let q = pose.camera_to_ecef.transpose().mul_vec(delta);
        let mut projection = Projection {
            camera_vector: q,
            scale: q.z,
            image: None,
            pixel: None,
            visibility: Visibility::TooCloseOrBehind,
        };
        // Inputs are finite, so q is too: plain comparisons are safe here.
        if q.z <= min_range || q.z <= T::ZERO {
            return Ok(projection);
        }
        let image = ImagePoint {
            x: q.x / q.z,
            y: q.y / q.z,
        };
        projection.image = Some(image);
        projection.visibility = Visibility::OutsideImage;
        if let Ok(px) = self.intrinsics.normalized_to_pixel(image) {
            projection.pixel = Some(px);
            if self.intrinsics.contains(px) {
                projection.visibility = Visibility::Visible;
            }
        }
        Ok(projection)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geodesy::{geodetic_to_ecef, Geodetic};
    use crate::quat::Quat;

    fn intrinsics(d: Distortion<f64>) -> Intrinsics<f64> {
        Intrinsics::new(800.0, 810.0, 320.5, 240.25, 640.0, 480.0, d).unwrap()
    }
    fn lens() -> Distortion<f64> {
        Distortion {
            k1: -0.28,
            k2: 0.07,
            p1: 1.2e-3,
            p2: -8e-4,
        }
    }
    /// Nadir camera: optical axis = body down, image right = body right, image down = body back.
    fn nadir_mount(lever: Vec3<f64>) -> CameraMount<f64> {
        // Columns are the camera axes in body coordinates.
        let m = Mat3::from_rows([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]);
        CameraMount::new(m, lever).unwrap()
    }
    fn site() -> (f64, f64, Vec3<f64>) {
        let g = Geodetic::from_degrees(48.1, 11.6, 600.0);
        (
            g.latitude_rad,
            g.longitude_rad,
            geodetic_to_ecef(&g).unwrap(),
        )
    }

    #[test]
    fn distortion_matches_hand_computed_value() {
        // x = 0.3, y = −0.2: r² = 0.13, radial = 1 − 0.28·0.13 + 0.07·0.0169 = 0.964783,
        // x_d = 0.2894349 + 2·1.2e-3·(−0.06) + (−8e-4)(0.13 + 0.18) = 0.2890429,
        // y_d = −0.1929566 + 1.2e-3·(0.13 + 0.08) + 2·(−8e-4)(−0.06) = −0.1926086.
        let d = intrinsics(lens()).distort(ImagePoint { x: 0.3, y: -0.2 });
        assert!((d.x - 0.289_042_9).abs() < 1e-9, "{}", d.x);
        assert!((d.y + 0.192_608_6).abs() < 1e-9, "{}", d.y);
    }

    #[test]
    fn pixel_normalized_round_trips_with_distortion() {
        let cam = intrinsics(lens());
        let mut worst: f64 = 0.0;
        for i in 0..=16 {
            for j in 0..=12 {
                let px = Pixel {
                    u: i as f64 * 40.0 - 0.5,
                    v: j as f64 * 40.0 - 0.5,
                };
                let n = cam.pixel_to_normalized(px).unwrap();
                let back = cam.normalized_to_pixel(n).unwrap();
                worst = worst.max((back.u - px.u).abs() + (back.v - px.v).abs());
            }
        }
        std::println!("undistortion round trip worst: {worst:.2e} px");
        assert!(worst < 1e-6, "{worst}");
        // Without distortion the conversion is the affine map exactly.
        let plain = intrinsics(Distortion::default());
        let n = plain
            .pixel_to_normalized(Pixel { u: 720.5, v: 40.25 })
            .unwrap();
        assert!((n.x - 0.5).abs() < 1e-15 && (n.y + 200.0 / 810.0).abs() < 1e-15);
    }

    #[test]
    fn landmark_below_nadir_camera_hits_principal_point() {
        let (lat, lon, r) = site();
        let camera = Camera {
            intrinsics: intrinsics(lens()),
            mount: nadir_mount(Vec3::zero()),
        };
        let c_bn = Quat::from_euler(0.0, 0.0, 0.7).to_dcm();
        let pose = CameraPose::from_ins(r, lat, lon, &c_bn, &camera.mount).unwrap();
        let below = r + rotation_enu_to_ecef(lat, lon) * Vec3::new(0.0, 0.0, -120.0);
        let p = camera.predict(below, &pose, 1.0).unwrap();
        assert_eq!(p.visibility, Visibility::Visible);
        assert!((p.scale - 120.0).abs() < 1e-8);
        let px = p.pixel.unwrap();
        assert!(
            (px.u - 320.5).abs() < 1e-6 && (px.v - 240.25).abs() < 1e-6,
            "{px:?}"
        );
    }

    #[test]
    fn offsets_project_by_similar_triangles() {
        let (lat, lon, r) = site();
        let camera = Camera {
            intrinsics: intrinsics(Distortion::default()),
            mount: nadir_mount(Vec3::zero()),
        };
        let c1 = rotation_enu_to_ecef(lat, lon);
        // Heading north: 10 m north (forward) and 5 m east (right), 100 m below.
        let pose = CameraPose::from_ins(
            r,
            lat,
            lon,
            &Quat::from_euler(0.0, 0.0, 0.0).to_dcm(),
            &camera.mount,
        )
        .unwrap();
        let p = camera
            .predict(r + c1 * Vec3::new(5.0, 10.0, -100.0), &pose, 1.0)
            .unwrap();
        let px = p.pixel.unwrap();
        // Forward is image-up (negative v); right is image-right.
        assert!(
            (px.u - (320.5 + 800.0 * 5.0 / 100.0)).abs() < 1e-6,
            "{px:?}"
        );
        assert!(
            (px.v - (240.25 - 810.0 * 10.0 / 100.0)).abs() < 1e-6,
            "{px:?}"
        );
        // Heading east: the same 10 m forward is now 10 m east.
        let east = core::f64::consts::FRAC_PI_2;
        let pose = CameraPose::from_ins(
            r,
            lat,
            lon,
            &Quat::from_euler(0.0, 0.0, east).to_dcm(),
            &camera.mount,
        )
        .unwrap();
        let p = camera
            .predict(r + c1 * Vec3::new(10.0, 0.0, -100.0), &pose, 1.0)
            .unwrap();
        let px = p.pixel.unwrap();
        assert!((px.u - 320.5).abs() < 1e-6 && (px.v - (240.25 - 81.0)).abs() < 1e-6);
        // Roll right (right wing down) by a small angle: the belly, and the camera, turn to the
        // left, so the nadir point moves to the image right.
        let roll = 0.05f64;
        let pose = CameraPose::from_ins(
            r,
            lat,
            lon,
            &Quat::from_euler(roll, 0.0, 0.0).to_dcm(),
            &camera.mount,
        )
        .unwrap();
        let p = camera
            .predict(r + c1 * Vec3::new(0.0, 0.0, -100.0), &pose, 1.0)
            .unwrap();
        let px = p.pixel.unwrap();
        assert!((px.u - (320.5 + 800.0 * roll.tan())).abs() < 1e-6, "{px:?}");
        assert!((px.v - 240.25).abs() < 1e-6, "{px:?}");
    }

    #[test]
    fn collinearity_reconstructs_the_landmark() {
        // P = S + N·A·P′ must give back the landmark exactly (equation (1) of the method).
        let (lat, lon, r) = site();
        let mount = CameraMount::new(
            Quat::from_rotation_vector(Vec3::new(0.1, -0.2, 0.3)).to_dcm(),
            Vec3::new(0.3, -0.1, 0.2),
        )
        .unwrap();
        let camera = Camera {
            intrinsics: intrinsics(lens()),
            mount,
        };
        let c_bn = Quat::from_euler(0.2, -0.1, 2.0).to_dcm();
        let pose = CameraPose::from_ins(r, lat, lon, &c_bn, &mount).unwrap();
        let ax = pose.camera_to_ecef.col(2); // optical axis in ECEF
        let landmark = pose.position_ecef + ax.scale(80.0) + pose.camera_to_ecef.col(0).scale(7.0);
        let p = camera.predict(landmark, &pose, 1.0).unwrap();
        let img = p.image.unwrap();
        let rebuilt =
            pose.position_ecef + pose.camera_to_ecef * Vec3::new(img.x, img.y, 1.0).scale(p.scale);
        assert!((rebuilt - landmark).norm() < 1e-7);
        // The lever arm moves S by C1·C·l.
        let expected_s = r + rotation_enu_to_ecef(lat, lon) * (c_bn * mount.lever_arm_body());
        assert!((pose.position_ecef - expected_s).norm() < 1e-9);
    }

    #[test]
    fn visibility_verdicts() {
        let (lat, lon, r) = site();
        let camera = Camera {
            intrinsics: intrinsics(lens()),
            mount: nadir_mount(Vec3::zero()),
        };
        let c1 = rotation_enu_to_ecef(lat, lon);
        let c_bn = Quat::from_euler(0.0, 0.0, 0.0).to_dcm();
        let pose = CameraPose::from_ins(r, lat, lon, &c_bn, &camera.mount).unwrap();
        let above = camera
            .predict(r + c1 * Vec3::new(0.0, 0.0, 50.0), &pose, 1.0)
            .unwrap();
        assert_eq!(above.visibility, Visibility::TooCloseOrBehind);
        assert!(above.image.is_none());
        let near = camera
            .predict(r + c1 * Vec3::new(0.0, 0.0, -0.5), &pose, 1.0)
            .unwrap();
        assert_eq!(near.visibility, Visibility::TooCloseOrBehind);
        // 300 m east at 100 m depth: x = 3, far off the 640 px sensor.
        let wide = camera
            .predict(r + c1 * Vec3::new(300.0, 0.0, -100.0), &pose, 1.0)
            .unwrap();
        assert_eq!(wide.visibility, Visibility::OutsideImage);
        // 30 m east: x = 0.3 → u ≈ 320.5 + 800·0.3·(distorted) < 640, inside.
        let inside = camera
            .predict(r + c1 * Vec3::new(30.0, 0.0, -100.0), &pose, 1.0)
            .unwrap();
        assert_eq!(inside.visibility, Visibility::Visible);
        // 50 m east: x = 0.5 → distorted x ≈ 0.47, u ≈ 697 > 639.5, outside.
        let edge = camera
            .predict(r + c1 * Vec3::new(50.0, 0.0, -100.0), &pose, 1.0)
            .unwrap();
        assert_eq!(edge.visibility, Visibility::OutsideImage);
        assert!(edge.pixel.unwrap().u > 639.5);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let d = Distortion::default();
        assert_eq!(
            Intrinsics::new(0.0, 800.0, 0.0, 0.0, 640.0, 480.0, d),
            Err(CameraError::InvalidIntrinsics)
        );
        assert_eq!(
            Intrinsics::new(f64::NAN, 800.0, 0.0, 0.0, 640.0, 480.0, d),
            Err(CameraError::NonFinite)
        );
        assert_eq!(
            CameraMount::new(Mat3::diag(Vec3::new(1.0, 1.0, -1.0)), Vec3::zero()),
            Err(CameraError::InvalidMount)
        );
        assert_eq!(
            CameraMount::new(Mat3::diag(Vec3::new(1.0, 1.1, 1.0)), Vec3::zero()),
            Err(CameraError::InvalidMount)
        );
        let cam = intrinsics(lens());
        assert_eq!(
            cam.pixel_to_normalized(Pixel {
                u: f64::NAN,
                v: 0.0
            }),
            Err(CameraError::NonFinite)
        );
        // With k1 = −0.5, r(1 + k1 r²) folds back at r = √(2/3) ≈ 0.816: beyond it the pixel map
        // is refused (such points would alias into the image), before it it is accepted.
        let folding = Intrinsics::new(
            800.0,
            800.0,
            320.0,
            240.0,
            640.0,
            480.0,
            Distortion {
                k1: -0.5,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(
            folding.normalized_to_pixel(ImagePoint { x: 0.85, y: 0.0 }),
            Err(CameraError::OutsideDistortionDomain)
        );
        assert!(folding
            .normalized_to_pixel(ImagePoint { x: 0.78, y: 0.0 })
            .is_ok());
        let (lat, lon, r) = site();
        let camera = Camera {
            intrinsics: cam,
            mount: nadir_mount(Vec3::zero()),
        };
        let pose = CameraPose::from_ins(r, lat, lon, &Mat3::identity(), &camera.mount).unwrap();
        assert_eq!(
            camera.predict(Vec3::new(f64::NAN, 0.0, 0.0), &pose, 1.0),
            Err(CameraError::NonFinite)
        );
        assert_eq!(
            CameraPose::from_ins(r, f64::INFINITY, lon, &Mat3::identity(), &camera.mount),
            Err(CameraError::NonFinite)
        );
    }

    #[test]
    fn works_in_f32() {
        let cam = Intrinsics::<f32>::new(
            800.0,
            810.0,
            320.5,
            240.25,
            640.0,
            480.0,
            Distortion {
                k1: -0.28,
                k2: 0.07,
                p1: 1.2e-3,
                p2: -8e-4,
            },
        )
        .unwrap();
        let px = Pixel { u: 600.0, v: 30.0 };
        let back = cam
            .normalized_to_pixel(cam.pixel_to_normalized(px).unwrap())
            .unwrap();
        assert!((back.u - px.u).abs() < 1e-3 && (back.v - px.v).abs() < 1e-3);
    }
}
