//! Orthonormal frames and small geometry helpers.

use glam::Vec3;

/// Orthonormal basis around a unit normal (Duff et al. 2017, branchless).
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub t: Vec3,
    pub b: Vec3,
    pub n: Vec3,
}

impl Frame {
    #[inline]
    pub fn new(n: Vec3) -> Frame {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let t = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let bb = Vec3::new(b, sign + n.y * n.y * a, -n.y);
        Frame { t, b: bb, n }
    }

    #[inline]
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.t), v.dot(self.b), v.dot(self.n))
    }

    #[inline]
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.t * v.x + self.b * v.y + self.n * v.z
    }
}

/// Cosine-weighted direction on the +z hemisphere (Malley's method over a concentric disk).
#[inline]
pub fn cosine_hemisphere(u: [f32; 2]) -> Vec3 {
    let d = concentric_disk(u);
    let z = (1.0 - d[0] * d[0] - d[1] * d[1]).max(0.0).sqrt();
    Vec3::new(d[0], d[1], z)
}

/// Shirley–Chiu concentric map of the unit square to the unit disk.
#[inline]
pub fn concentric_disk(u: [f32; 2]) -> [f32; 2] {
    let a = 2.0 * u[0] - 1.0;
    let b = 2.0 * u[1] - 1.0;
    if a == 0.0 && b == 0.0 {
        return [0.0, 0.0];
    }
    let (r, phi) = if a * a > b * b {
        (a, std::f32::consts::FRAC_PI_4 * (b / a))
    } else {
        (
            b,
            std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (a / b),
        )
    };
    [r * phi.cos(), r * phi.sin()]
}

/// Uniform point on a triangle: barycentrics (b1, b2) (Heitz's low-distortion map is not
/// needed here; the square-root map is exact).
#[inline]
pub fn uniform_triangle(u: [f32; 2]) -> (f32, f32) {
    let su = u[0].sqrt();
    (1.0 - su, u[1] * su)
}

#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

#[inline]
pub fn reflect(wo: Vec3, n: Vec3) -> Vec3 {
    2.0 * wo.dot(n) * n - wo
}

/// [`pack_normal`]'s code for "no normal" (a camera ray's origin): the light BVH's
/// importance then has no cosine term at the receiver.
pub const NO_NORMAL: u32 = 0;

/// Steps of a packed coordinate: 2^-15, so that packing and unpacking are exact (the WGSL
/// twin in frame.wgsl gets the same code from the same normal).
const NORMAL_STEPS: f32 = 32768.0;

/// 1 for x ≥ 0 (−0.0 included), −1 below (pbrt's SignNotZero up to the sign of −0.0).
#[inline]
fn sign_not_zero(x: f32) -> f32 {
    if x >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

#[inline]
fn quantise_coordinate(v: f32) -> u32 {
    let q = (v * NORMAL_STEPS + 0.5)
        .floor()
        .clamp(-(NORMAL_STEPS - 1.0), NORMAL_STEPS - 1.0);
    (q as i32 + NORMAL_STEPS as i32) as u32
}

/// A direction in one `u32` (the path's `prev_normal`): the octahedral map, 16 bits a
/// coordinate in steps of 2^-15, codes 1..=65535 (so a code is never [`NO_NORMAL`]).
/// Zero or non-finite: [`NO_NORMAL`]. The only rounding is the division by the L1 norm
/// (correctly rounded on both sides), so CPU and WGSL give the same code.
#[inline]
pub fn pack_normal(n: Vec3) -> u32 {
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    if !(l1 > 0.0 && l1.is_finite()) {
        return NO_NORMAL;
    }
    let (mut x, mut y) = (n.x / l1, n.y / l1);
    if n.z < 0.0 {
        let (ax, ay) = (x.abs(), y.abs());
        x = (1.0 - ay) * sign_not_zero(x);
        y = (1.0 - ax) * sign_not_zero(y);
    }
    quantise_coordinate(x) | quantise_coordinate(y) << 16
}

/// The unit direction of a [`pack_normal`] code (within about 3e-5 rad of the packed one);
/// [`NO_NORMAL`] gives zero. Exact up to the final normalisation.
#[inline]
pub fn unpack_normal(code: u32) -> Vec3 {
    if code == NO_NORMAL {
        return Vec3::ZERO;
    }
    let coord = |c: u32| (c as i32 - NORMAL_STEPS as i32) as f32 * (1.0 / NORMAL_STEPS);
    let (mut x, mut y) = (coord(code & 0xffff), coord(code >> 16));
    let z = 1.0 - x.abs() - y.abs();
    if z < 0.0 {
        let (ax, ay) = (x.abs(), y.abs());
        x = (1.0 - ay) * sign_not_zero(x);
        y = (1.0 - ax) * sign_not_zero(y);
    }
    let v = Vec3::new(x, y, z);
    v * (1.0 / (v.x * v.x + v.y * v.y + v.z * v.z).sqrt())
}

/// The normal that light selection sees for shading normal `n`: what [`pack_normal`]
/// keeps of it, so that selection and the MIS pmf recomputed from the packed code agree.
#[inline]
pub fn selection_normal(n: Vec3) -> Vec3 {
    unpack_normal(pack_normal(n))
}
