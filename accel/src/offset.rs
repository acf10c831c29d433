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
/// ULPs of the hit triangle's largest vertex coordinate that the offset covers at least
/// ([`offset_ray_origin_tri`]).
const TRI_SCALE: f32 = 32.0;

/// One ULP of a positive finite `m`.
#[inline(always)]
fn ulp(m: f32) -> f32 {
    f32::from_bits(m.to_bits() + 1) - m
}

/// The largest absolute vertex coordinate of a triangle: the scale of the rounding error
/// of intersection tests against it (the argument [`offset_ray_origin_tri`] takes).
#[inline]
pub fn tri_abs_max(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    a.abs().max(b.abs()).max(c.abs()).max_element()
}

/// Move a surface point `p` off its surface along the geometric normal `ng`.
///
/// `ng` must point to the side the new ray leaves towards (flip it for transmission or when
/// the ray leaves from the back face); it need not be normalised exactly, but should be of
/// roughly unit length (the offset scales with it). Each coordinate is moved by
/// `INT_SCALE * ng[i]` ULPs (`INT_SCALE = 256`) in the direction of `ng[i]`, by adding to the
/// integer representation of the float (Wächter & Binder).
///
/// One change to their method: a coordinate is moved by at least `INT_SCALE * ng[i]` ULPs of
/// the point's LARGEST coordinate. The rounding error of the next intersection test against
/// the surface the ray leaves scales with the largest coordinate involved, not with the
/// coordinate along the normal: a point on the wall x = 0 of a 550 mm box has x exactly 0,
/// and W&B's near-zero float offset (1/65536) there is smaller than the error (~550·2⁻²⁴) of
/// the `t` the watertight test computes for that wall, so rays found their own wall again
/// (the Cornell box's x = 0 wall came out up to 13 % too dark). Points near the origin
/// (largest coordinate < 1/32) keep W&B's float offset `ng[i] / 65536`. The offset stays
/// relative to the point's magnitude — never a scene-scale epsilon.
///
/// The ray spawned from the returned point should use `tmin = 0`. Prefer
/// [`offset_ray_origin_tri`] where the hit triangle is known: beside a triangle much larger
/// than `|p|` this offset is too small (see there); this one equals
/// `offset_ray_origin_tri(p, ng, 0.0)`.
#[inline]
pub fn offset_ray_origin(p: Vec3, ng: Vec3) -> Vec3 {
    offset_ray_origin_tri(p, ng, 0.0)
}

/// [`offset_ray_origin`] that also covers the rounding error of the triangle the point lies
/// on: every coordinate moves by at least `32 · ng[i]` ULPs of `vertex_abs_max` (the hit
/// triangle's largest absolute vertex coordinate, [`tri_abs_max`]; pass 0 when unknown).
///
/// Why: the watertight test works on vertex coordinates relative to the ray origin, so its
/// error when the spawned ray is tested against the triangle it leaves scales with the
/// triangle's vertices, not with the point: a sheared coordinate is off by up to `~7u·M`
/// (`u = 2⁻²⁴`, `M = max|v - o|`), which moves the plane at the origin by as much, and `t`
/// (a weighted mean of depths `~M` that cancel) by a few `u·M` more, `~16u·M ≈ 8–16` ULPs of
/// `M` in all. A point near the origin on a ground triangle 2e6 across (`stress:huge-tiny`)
/// has `|p| ~ 1`, so 256 ULPs of `|p|` are ~1e-4 while the error is ~0.1: 15 % of the
/// spawned rays found their own triangle again. `32` ULPs is twice that bound. For triangles
/// of the point's own size the floor from `|p|` (256 ULPs) is larger, so the offset is
/// unchanged there.
#[inline]
pub fn offset_ray_origin_tri(p: Vec3, ng: Vec3, vertex_abs_max: f32) -> Vec3 {
    let m = p.abs().max_element();
    let mut floor = if m < ORIGIN || !m.is_finite() {
        FLOAT_SCALE
    } else {
        INT_SCALE * ulp(m)
    };
    if vertex_abs_max >= ORIGIN && vertex_abs_max.is_finite() {
        floor = floor.max(TRI_SCALE * ulp(vertex_abs_max));
    }
    #[inline(always)]
    fn one(p: f32, n: f32, floor: f32) -> f32 {
        let by_float = p + floor * n;
        let of_i = (INT_SCALE * n) as i32; // saturating, NaN -> 0
        let bits = p.to_bits() as i32;
        let moved = if p < 0.0 {
            bits.wrapping_sub(of_i)
        } else {
            bits.wrapping_add(of_i)
        };
        let by_ulps = f32::from_bits(moved as u32);
        // Whichever moves farther along n.
        if n >= 0.0 {
            by_ulps.max(by_float)
        } else {
            by_ulps.min(by_float)
        }
    }
    Vec3::new(
        one(p.x, ng.x, floor),
        one(p.y, ng.y, floor),
        one(p.z, ng.z, floor),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3;

    #[test]
    fn moves_along_normal() {
        for p in [
            vec3(0.0, 0.0, 0.0),
            vec3(1e5, -1e5, 3.0),
            vec3(-0.01, 0.02, -7.5),
        ] {
            for n in [
                vec3(0.0, 1.0, 0.0),
                vec3(0.0, -1.0, 0.0),
                vec3(0.577, -0.577, 0.577),
            ] {
                let q = offset_ray_origin(p, n);
                assert!(q.is_finite());
                let d = (q - p).dot(n);
                assert!(d > 0.0, "p={p} n={n} q={q}");
                // Small relative to the coordinates.
                assert!((q - p).length() <= 1e-4 * p.abs().max_element().max(1.0));
            }
        }
    }

    #[test]
    fn a_zero_coordinate_beside_large_ones_moves_by_the_large_ones_ulps() {
        // A point on the wall x = 0 of a 550-unit box.
        let p = vec3(0.0, 300.0, 550.0);
        let q = offset_ray_origin(p, vec3(1.0, 0.0, 0.0));
        let ulp550 = f32::from_bits(550f32.to_bits() + 1) - 550.0;
        assert!(q.x >= 256.0 * ulp550, "offset {} too small", q.x);
        assert_eq!((q.y, q.z), (p.y, p.z));
    }
}
