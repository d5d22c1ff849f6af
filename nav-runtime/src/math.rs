//! Small fixed-size linear algebra and the [`Real`] trait that makes the runtime generic over
//! `f32` and `f64` without `std` (transcendentals come from `libm`).

use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A floating-point scalar the runtime can compute with: `f32` on single-precision targets,
/// `f64` on the host and on double-precision FPUs.
pub trait Real:
    Copy
    + PartialOrd
    + core::fmt::Debug
    + Default
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
{
    /// Additive identity.
    const ZERO: Self;
    /// Multiplicative identity.
    const ONE: Self;
    /// The ratio `r / s` (noise over innovation variance) below which a scalar update of a
    /// packed filter is applied to the covariance at once instead of held
    /// ([`crate::packed::gated_update`]). The held form subtracts each term from the
    /// covariance stored before it, so its rounding relative to the true covariance is about
    /// `epsilon * s / r` per held term: 0.25 in single precision (about 5e-7, the f32
    /// filter's own precision), 1e-4 in double (about 2e-12; the 16 terms a buffer holds
    /// add up to under 4e-11, a twenty-fifth of the 1e-9 to which the f64 filters are
    /// proven equal to the dense reference).
    const STRONG_UPDATE: Self;
    /// Convert from `f64` (rounding on `f32`).
    fn from_f64(v: f64) -> Self;
    /// Widen to `f64`.
    fn to_f64(self) -> f64;
    /// The IEEE 754 bits (of an `f32` in the low 32): equal bits, the same value, told apart
    /// from `0.0 == -0.0`.
    fn bits(self) -> u64;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Sine.
    fn sin(self) -> Self;
    /// Cosine.
    fn cos(self) -> Self;
    /// Tangent.
    fn tan(self) -> Self;
    /// Arc sine.
    fn asin(self) -> Self;
    /// Arc cosine.
    fn acos(self) -> Self;
    /// Arc tangent.
    fn atan(self) -> Self;
    /// Four-quadrant arc tangent of `self / x`.
    fn atan2(self, x: Self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// `true` unless NaN or infinite.
    fn is_finite(self) -> bool;
    /// Power with a real exponent.
    fn powf(self, e: Self) -> Self;
    /// Exponential.
    fn exp(self) -> Self;
    /// Natural logarithm.
    fn ln(self) -> Self;
}

/// Single-precision square root: the FPU's `vsqrt.f32` on Arm targets with hardware floating
/// point (the `eabihf` ones: Cortex-M4F, M7), `libm` elsewhere. Both are correctly rounded
/// (IEEE 754), so they give the same bits for every number (a NaN's payload may differ: the
/// filters refuse NaN anyway); libm's is integer arithmetic, some 50 instructions per call on
/// a Cortex-M7 (a few thousand per filter cycle), and no stable `core` function reaches the
/// instruction. Generated filters call it for every `sqrt` in single precision.
#[inline]
pub fn sqrtf(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        let root: u32;
        // SAFETY: register-only FPU instructions (no memory or stack touched); every eabihf
        // Arm target has a VFP unit with VSQRT. The operands go through core registers
        // because the `sreg` class needs the `vfp2` feature, which single-precision FPUs
        // (Cortex-M4F) lack; s15 is declared clobbered. VSQRT sets FPSCR's cumulative
        // exception flags (inexact, invalid), so `preserves_flags` is not claimed.
        #[allow(unsafe_code)]
        unsafe {
            core::arch::asm!(
                "vmov s15, {x}",
                "vsqrt.f32 s15, s15",
                "vmov {root}, s15",
                x = in(reg) x.to_bits(),
                root = lateout(reg) root,
                out("s15") _,
                options(pure, nomem, nostack),
            );
        }
        f32::from_bits(root)
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    {
        libm::sqrtf(x)
    }
}

/// `sin` and `cos` of the last angle asked for. A generated filter keeps one per input angle
/// (latitude, longitude) that its updates take the sine and cosine of: every update of a GNSS
/// epoch gets the same inputs, and each `sin`/`cos` in libm is some 30 instructions on a
/// Cortex-M. The values are libm's, bit for bit. It is a cache, so equality ignores it (a
/// rejected update that filled it changed nothing else).
#[derive(Clone, Copy, Debug, Default)]
pub struct SinCosMemo<T> {
    angle: u64,
    sin: T,
    cos: T,
    filled: bool,
}

impl<T: Real> SinCosMemo<T> {
    /// An empty memo.
    pub const fn new() -> Self {
        Self {
            angle: 0,
            sin: T::ZERO,
            cos: T::ZERO,
            filled: false,
        }
    }

    /// `(sin angle, cos angle)`, from the memo when it holds this angle (the same bits).
    #[inline]
    pub fn of(&mut self, angle: T) -> (T, T) {
        let bits = angle.bits();
        if !(self.filled && self.angle == bits) {
            self.fill(angle, bits);
        }
        (self.sin, self.cos)
    }

    /// Out of line: inlined at every use, libm's `sin` and `cos` would cost flash in each.
    #[cold]
    #[inline(never)]
    fn fill(&mut self, angle: T, bits: u64) {
        *self = Self {
            angle: bits,
            sin: angle.sin(),
            cos: angle.cos(),
            filled: true,
        };
    }
}

impl<T> PartialEq for SinCosMemo<T> {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

macro_rules! impl_real {
    ($t:ty, $strong:expr, $sqrt:path, $sin:ident, $cos:ident, $tan:ident, $asin:ident, $acos:ident, $atan:ident, $atan2:ident, $fabs:ident, $pow:ident, $exp:ident, $log:ident) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const STRONG_UPDATE: Self = $strong;
            #[inline]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn bits(self) -> u64 {
                u64::from(self.to_bits())
            }
            #[inline]
            fn sqrt(self) -> Self {
                $sqrt(self)
            }
            #[inline]
            fn sin(self) -> Self {
                libm::$sin(self)
            }
            #[inline]
            fn cos(self) -> Self {
                libm::$cos(self)
            }
            #[inline]
            fn tan(self) -> Self {
                libm::$tan(self)
            }
            #[inline]
            fn asin(self) -> Self {
                libm::$asin(self)
            }
            #[inline]
            fn acos(self) -> Self {
                libm::$acos(self)
            }
            #[inline]
            fn atan(self) -> Self {
                libm::$atan(self)
            }
            #[inline]
            fn atan2(self, x: Self) -> Self {
                libm::$atan2(self, x)
            }
            #[inline]
            fn abs(self) -> Self {
                libm::$fabs(self)
            }
            #[inline]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            #[inline]
            fn powf(self, e: Self) -> Self {
                libm::$pow(self, e)
            }
            #[inline]
            fn exp(self) -> Self {
                libm::$exp(self)
            }
            #[inline]
            fn ln(self) -> Self {
                libm::$log(self)
            }
        }
    };
}

impl_real!(
    f64,
    1e-4,
    libm::sqrt,
    sin,
    cos,
    tan,
    asin,
    acos,
    atan,
    atan2,
    fabs,
    pow,
    exp,
    log
);
impl_real!(
    f32, 0.25, sqrtf, sinf, cosf, tanf, asinf, acosf, atanf, atan2f, fabsf, powf, expf, logf
);

/// A 3-vector.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3<T> {
    /// First component.
    pub x: T,
    /// Second component.
    pub y: T,
    /// Third component.
    pub z: T,
}

impl<T: Real> Vec3<T> {
    /// Build from components.
    #[inline]
    pub const fn new(x: T, y: T, z: T) -> Self {
        Self { x, y, z }
    }
    /// The zero vector.
    #[inline]
    pub fn zero() -> Self {
        Self::new(T::ZERO, T::ZERO, T::ZERO)
    }
    /// Components as an array.
    #[inline]
    pub fn to_array(self) -> [T; 3] {
        [self.x, self.y, self.z]
    }
    /// From an array.
    #[inline]
    pub fn from_array(a: [T; 3]) -> Self {
        Self::new(a[0], a[1], a[2])
    }
    /// Dot product.
    #[inline]
    pub fn dot(self, o: Self) -> T {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    /// Cross product.
    #[inline]
    pub fn cross(self, o: Self) -> Self {
        Self::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }
    /// Euclidean norm.
    #[inline]
    pub fn norm(self) -> T {
        self.dot(self).sqrt()
    }
    /// Scale by a scalar.
    #[inline]
    pub fn scale(self, s: T) -> Self {
        Self::new(self.x * s, self.y * s, self.z * s)
    }
    /// `true` when every component is finite.
    #[inline]
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
    /// Convert the scalar type.
    #[inline]
    pub fn cast<U: Real>(self) -> Vec3<U> {
        Vec3::new(
            U::from_f64(self.x.to_f64()),
            U::from_f64(self.y.to_f64()),
            U::from_f64(self.z.to_f64()),
        )
    }
}

impl<T: Real> Add for Vec3<T> {
    type Output = Self;
    #[inline]
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}
impl<T: Real> Sub for Vec3<T> {
    type Output = Self;
    #[inline]
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}
impl<T: Real> Neg for Vec3<T> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        Self::new(-self.x, -self.y, -self.z)
    }
}
impl<T: Real> Mul<T> for Vec3<T> {
    type Output = Self;
    #[inline]
    fn mul(self, s: T) -> Self {
        self.scale(s)
    }
}
impl<T: Real> AddAssign for Vec3<T> {
    #[inline]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl<T: Real> SubAssign for Vec3<T> {
    #[inline]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}

/// A 3x3 matrix, row-major: `m[row][col]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Mat3<T> {
    /// Rows.
    pub m: [[T; 3]; 3],
}

impl<T: Real> Mat3<T> {
    /// From rows.
    #[inline]
    pub const fn from_rows(m: [[T; 3]; 3]) -> Self {
        Self { m }
    }
    /// The identity.
    #[inline]
    pub fn identity() -> Self {
        let (o, z) = (T::ONE, T::ZERO);
        Self::from_rows([[o, z, z], [z, o, z], [z, z, o]])
    }
    /// The zero matrix.
    #[inline]
    pub fn zero() -> Self {
        Self::from_rows([[T::ZERO; 3]; 3])
    }
    /// Diagonal matrix from a vector.
    #[inline]
    pub fn diag(v: Vec3<T>) -> Self {
        let z = T::ZERO;
        Self::from_rows([[v.x, z, z], [z, v.y, z], [z, z, v.z]])
    }
    /// Skew-symmetric (cross-product) matrix: `skew(a) * b == a.cross(b)`.
    #[inline]
    pub fn skew(v: Vec3<T>) -> Self {
        let z = T::ZERO;
        Self::from_rows([[z, -v.z, v.y], [v.z, z, -v.x], [-v.y, v.x, z]])
    }
    /// Transpose.
    #[inline]
    pub fn transpose(self) -> Self {
        let m = self.m;
        Self::from_rows([
            [m[0][0], m[1][0], m[2][0]],
            [m[0][1], m[1][1], m[2][1]],
            [m[0][2], m[1][2], m[2][2]],
        ])
    }
    /// Row `i` as a vector (`i` in 0..3).
    #[inline]
    pub fn row(&self, i: usize) -> Vec3<T> {
        let r = self.m[i % 3];
        Vec3::new(r[0], r[1], r[2])
    }
    /// Column `j` as a vector (`j` in 0..3).
    #[inline]
    pub fn col(&self, j: usize) -> Vec3<T> {
        let j = j % 3;
        Vec3::new(self.m[0][j], self.m[1][j], self.m[2][j])
    }
    /// Matrix-vector product.
    #[inline]
    pub fn mul_vec(&self, v: Vec3<T>) -> Vec3<T> {
        Vec3::new(self.row(0).dot(v), self.row(1).dot(v), self.row(2).dot(v))
    }
    /// Matrix-matrix product.
    #[inline]
    pub fn mul_mat(&self, o: &Self) -> Self {
        let mut r = Self::zero();
        for i in 0..3 {
            for j in 0..3 {
                r.m[i][j] = self.row(i).dot(o.col(j));
            }
        }
        r
    }
    /// Scale every entry.
    #[inline]
    pub fn scale(&self, s: T) -> Self {
        let mut r = *self;
        for row in r.m.iter_mut() {
            for e in row.iter_mut() {
                *e *= s;
            }
        }
        r
    }
    /// Entry-wise sum.
    #[inline]
    pub fn add(&self, o: &Self) -> Self {
        let mut r = *self;
        for i in 0..3 {
            for j in 0..3 {
                r.m[i][j] += o.m[i][j];
            }
        }
        r
    }
    /// `true` when every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.m.iter().flatten().all(|e| e.is_finite())
    }
}

impl<T: Real> Mul<Vec3<T>> for Mat3<T> {
    type Output = Vec3<T>;
    #[inline]
    fn mul(self, v: Vec3<T>) -> Vec3<T> {
        self.mul_vec(v)
    }
}
impl<T: Real> Mul for Mat3<T> {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        self.mul_mat(&o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skew_is_cross() {
        let a = Vec3::new(1.0, -2.0, 0.5);
        let b = Vec3::new(0.3, 4.0, -1.0);
        assert_eq!(Mat3::skew(a) * b, a.cross(b));
    }

    #[test]
    fn the_sin_cos_memo_gives_libm_values_of_the_angle_asked_for() {
        let mut memo = SinCosMemo::<f32>::new();
        for angle in [0.7f32, 0.7, -1.3, 0.0, -0.0, 0.7, f32::NAN, 3.0e4] {
            let (s, c) = memo.of(angle);
            assert_eq!(s.to_bits(), libm::sinf(angle).to_bits(), "sin {angle}");
            assert_eq!(c.to_bits(), libm::cosf(angle).to_bits(), "cos {angle}");
        }
        let mut other = SinCosMemo::<f32>::new();
        other.of(2.0);
        assert!(memo == other, "a cache: equality ignores it");
    }

    #[test]
    fn f32_and_f64_agree() {
        let v64 = Vec3::new(0.1f64, 0.2, 0.3);
        let v32: Vec3<f32> = v64.cast();
        assert!((v32.norm().to_f64() - v64.norm()).abs() < 1e-6);
    }
}
