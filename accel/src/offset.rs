//! Self-intersection avoidance for spawned rays (Wächter & Binder, "A Fast and Robust Method
//! for Avoiding Self-Intersection", Ray Tracing Gems, ch. 6, 2019).

use glam::Vec3;

/// Below this magnitude a coordinate is offset by a fixed float amount instead of ULPs
/// (integer ULP steps are vanishingly small near zero).
const ORIGIN: f32 = 1.0 / 32.0;
/// Float offset scale used near zero.
const FLOAT_SCALE: f32 = 1.0 / 65536.0;
/// Integer (ULP) offset scale.
const INT_SCALE: f32 = 256.0;

/// Move a surface point `p` off its surface along the geometric normal `ng`.
///
/// `ng` must point to the side the new ray leaves towards (flip it for transmission or when
/// the ray leaves from the back face); it need not be normalised exactly, but should be of
/// roughly unit length (the offset scales with it). Each coordinate is moved by
/// `INT_SCALE * ng[i]` ULPs (`INT_SCALE = 256`) in the direction of `ng[i]`, by adding to the
/// integer representation of the float (subtracting for negative coordinates, whose magnitude
/// grows with the bit pattern). Coordinates with `|p[i]| < 1/32` use a plain float offset
/// `p[i] + ng[i] / 65536` instead, because ULPs shrink to nothing near zero. The offset is thus
/// relative to the magnitude of the coordinates, i.e. to the rounding error that the
/// intersection point itself carries, and never a scene-scale epsilon.
///
/// The ray spawned from the returned point should use `tmin = 0`.
#[inline]
pub fn offset_ray_origin(p: Vec3, ng: Vec3) -> Vec3 {
    #[inline(always)]
    fn one(p: f32, n: f32) -> f32 {
        if p.abs() < ORIGIN {
            return p + FLOAT_SCALE * n;
        }
        let of_i = (INT_SCALE * n) as i32; // saturating, NaN -> 0
        let bits = p.to_bits() as i32;
        let moved = if p < 0.0 { bits.wrapping_sub(of_i) } else { bits.wrapping_add(of_i) };
        f32::from_bits(moved as u32)
    }
    Vec3::new(one(p.x, ng.x), one(p.y, ng.y), one(p.z, ng.z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3;

    #[test]
    fn moves_along_normal() {
        for p in [vec3(0.0, 0.0, 0.0), vec3(1e5, -1e5, 3.0), vec3(-0.01, 0.02, -7.5)] {
            for n in [vec3(0.0, 1.0, 0.0), vec3(0.0, -1.0, 0.0), vec3(0.577, -0.577, 0.577)] {
                let q = offset_ray_origin(p, n);
                assert!(q.is_finite());
                let d = (q - p).dot(n);
                assert!(d > 0.0, "p={p} n={n} q={q}");
                // Small relative to the coordinates.
                assert!((q - p).length() <= 1e-4 * p.abs().max_element().max(1.0));
            }
        }
    }
}
