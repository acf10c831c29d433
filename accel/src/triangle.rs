//! Watertight ray/triangle intersection (Woop, Benthin, Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2(1), 2013) with a deterministic top-left tie-break on shared edges and
//! vertices.
//!
//! # The test
//! Per ray (see [`RayPrecomp`]): `kz` is the axis of the largest `|dir|` component, `kx =
//! kz+1 mod 3`, `ky = kx+1 mod 3`, and `kx`/`ky` are swapped when `dir[kz] < 0` so the winding
//! seen in the projection is preserved. The shear `Sx = dx/dz`, `Sy = dy/dz`, `Sz = 1/dz` maps
//! the ray onto the +z axis through the origin (we compute `Sx = dx·Sz`, `Sy = dy·Sz`: any
//! per-ray shear works, as long as every triangle uses the same one). Per triangle, the vertices are made relative to
//! the ray origin, permuted and sheared:
//!
//! ```text
//! A'x = A[kx] - Sx*A[kz]    A'y = A[ky] - Sy*A[kz]    (same for B, C)
//! U = C'x*B'y - C'y*B'x   (edge B->C)   V = A'x*C'y - A'y*C'x   (edge C->A)
//! W = B'x*A'y - B'y*A'x   (edge A->B)   det = U + V + W
//! ```
//!
//! The ray hits iff `U, V, W` do not have mixed signs and `det != 0`. Then
//! `T = U*Sz*A[kz] + V*Sz*B[kz] + W*Sz*C[kz]` and `t = T/det`, `u = V/det` (weight of B),
//! `v = W/det` (weight of C).
//!
//! Why it is watertight: two triangles sharing the edge `PQ` compute the sheared coordinates of
//! `P` and `Q` with the same operations from the same inputs, so they get the same bits; their
//! edge functions for `PQ` are `fl(fl(Qx*Py) - fl(Qy*Px))` and its exact negation (products are
//! commutative, and `fl(a-b) = -fl(b-a)`). Float rounding of a product is monotone, so a
//! computed edge-function sign is either the exact sign (for the sheared, rounded vertex
//! positions) or zero — never the wrong sign. The ray therefore cannot slip between two
//! triangles: either one side is positive and the other negative, or both are exactly zero.
//! All arithmetic is plain `*`/`-`/`+`: Rust never contracts to FMA, which would break the
//! exact negation.
//!
//! # The tie-break (replacing WBW's double-precision fallback)
//! When an edge function is exactly `0` the ray passes (as far as float arithmetic can tell)
//! through that edge, and both triangles sharing it see a zero. Accepting both would count the
//! crossing twice; rejecting both would leave a hole. Rule: orient the edge so that the
//! triangle's interior lies on its LEFT in the sheared `(x', y')` plane, giving the edge vector
//! `d`, and accept the zero iff `d` is a *top-left* edge:
//!
//! ```text
//! top_left(d) = d.y > 0 || (d.y == 0 && d.x < 0)
//! ```
//!
//! Orientation: with the definitions above, `det < 0` exactly when `A', B', C'` run
//! counter-clockwise (interior left of `A->B`, `B->C`, `C->A`), so for `det < 0` we take
//! `d = to - from` in winding order and for `det > 0` we take `d = from - to`. (Multiplying by
//! the sign of `det` makes the rule independent of the mesh winding.)
//!
//! Derivation: `top_left(d)` is the sign of `cross(d, δ)` for the infinitesimal displacement
//! `δ = (-1, -η)`, `0 < η << 1`: `cross(d, δ) = d.x*(-η) - d.y*(-1) = d.y - η d.x`, positive iff
//! `d.y > 0` or (`d.y == 0` and `d.x < 0`). So the rule is "simulation of simplicity": a
//! zero edge function is resolved as if the ray were moved by `δ`, which lands it strictly
//! inside exactly one of the two triangles on either side of the edge (and strictly inside
//! exactly one triangle of a vertex fan, since every incident edge is resolved by the same
//! `δ`). Exactly one of `top_left(d)`, `top_left(-d)` holds for `d != 0`, and the two
//! triangles sharing an edge compute `d` and `-d` (same bits up to sign) when they lie on
//! opposite sides of the edge in the projection. At a silhouette fold they lie on the same
//! side, compute the same `d`, and both or neither accept, which keeps crossing parity right.
//! A zero-length projected edge (`d = 0`) is never accepted.
//!
//! # Degeneracy guard
//! A computed edge-function sign is exact for the *rounded* sheared vertices. For a triangle
//! that is degenerate in 3D (a segment, or a needle narrower than rounding noise), the
//! exact edge functions are all zero or noise: when the ray passes near the segment's line
//! (e.g. an origin on that line), the computed ones can pass the sign test and give a `t`
//! anywhere in the segment's depth range, a "hit" where the ray meets nothing. So a
//! candidate (after the sign and range tests) is dropped when the triangle is degenerate in
//! 3D at float precision: with `e1 = B-A`, `e2 = C-A` and the six products of `e1 × e2`,
//! `|n|₁ <= 8u·Σ|products|` (`u = 2⁻²⁴`; the computed cross product of exactly collinear
//! float vertices is below `~3u·Σ|products|`). This depends on the vertices alone, so it
//! drops the same triangles for every ray: a zero-area triangle removes no area from the
//! mesh, and every other triangle keeps the plain Woop test.
//!
//! Nothing else is rejected. An earlier guard also dropped every candidate whose `det` was
//! within its rounding noise from the sheared coordinates (`~u·depth·size`); a thin, real
//! edge-on crossing (a closed box hit at 1e-6 rad) is below that bound, and since the bound
//! differs between the two triangles of a shared edge, rays escaped between them (the
//! `stress:grazing` leaks, with brute force too). Watertightness needs no such guard: shared
//! edges get the same bits on both sides, so some triangle always claims the crossing.
//! Rejecting ray origins within rounding noise of the plane was left out for the same
//! reason (a per-triangle bound, so neighbours would disagree).
//!
//! # Edge-on crossings (noise-level projections)
//! When `|det| <= u·(8·M·S + 4·Σ|products|)` (`S = Σ(|x'|+|y'|)`, `M = max|z| + S`: the
//! worst-case noise of `det` from the sheared coordinates and the products), the projection
//! is at rounding-noise level: the ray grazes the triangle (or passes within noise of it),
//! and which of the neighbouring triangles claims the crossing is decided by rounding. The
//! claim is kept, but its `t = T/det` is a convex combination of the vertex depths from
//! noisy weights: the point can lie beyond the triangle's bounding box by up to the box's
//! size, where a BVH's box test would not look for it, so BVH and brute force would disagree
//! on the closest hit. Such a claim gets the `t` where the ray crosses the triangle's plane
//! (`noisy_hit_t`; the same for coplanar neighbours, and negative for a spawned ray leaving
//! the plane, so no self-hit), clamped to the range in which the ray
//! passes through the triangle's box dilated by `8ε·M` (`M = max|v - o|`; the ray passes
//! within the sheared-coordinate error `~7u·M` of a triangle that claims it, so the range is
//! not empty), below the traversals' box dilation: the traversals then never cull it. A ray
//! that lies in the triangle's plane beside it (all edge functions exactly 0 in exact
//! arithmetic; found at 1e7 where coordinates are integers) misses the box: no hit. The
//! range test applies to the clamped `t` (a test on the raw `t` would make the result
//! depend on the order in which triangles are tested). Other candidates are unchanged.
//!
//! # Range and degenerate cases
//! * `det == 0` (ray in the triangle's plane, or a degenerate triangle) is a miss. A triangle
//!   with a repeated vertex always misses (two of its edge functions are exact negations and
//!   the third is exactly zero).
//! * The returned `t` satisfies `tmin <= t <= tmax` and is finite (checked before the
//!   degeneracy guard and the tie-break, which only run for in-range candidates). Unlike WBW, who compare the
//!   scaled `T` against `det*tmax` to save a division, we divide first (only for rays that
//!   passed the edge tests) and compare `t` itself: the scaled comparison with its sign
//!   handling is not monotone in `tmax` under rounding, and the tie policy of the traversals
//!   (equal `t` → smallest prim) needs "hit with `tmax = t_best`" to be decided by `t` alone.
//! * A ray whose origin lies exactly on the triangle gets a `t` of rounding size and either
//!   sign: with `tmin = 0` it is reported iff the computed `t >= 0`. When the triangle lies
//!   in the plane through the origin perpendicular to the ray's dominant axis `kz` (e.g. an
//!   axis-aligned triangle, the origin in its plane, the largest direction component along
//!   its normal), `T` is exactly 0, so `t = 0` and it is reported with `tmin = 0`.
//!   Spawned rays must be offset with [`crate::offset_ray_origin`], not protected by `tmin`.
//! * Zero direction components are fine (the shear divides by the largest component only); a
//!   zero or non-finite direction never hits; NaN inputs never produce a hit.

use std::cmp::Ordering;

use glam::Vec3;

use crate::ray::Ray;

/// Per-ray constants of the watertight test.
#[derive(Clone, Copy, Debug)]
pub struct RayPrecomp {
    pub(crate) kx: usize,
    pub(crate) ky: usize,
    pub(crate) kz: usize,
    pub(crate) sx: f32,
    pub(crate) sy: f32,
    pub(crate) sz: f32,
    /// Origin permuted: `(o[kx], o[ky], o[kz])`.
    pub(crate) ox: f32,
    pub(crate) oy: f32,
    pub(crate) oz: f32,
    pub(crate) valid: bool,
}

impl RayPrecomp {
    #[inline]
    pub fn new(ray: &Ray) -> Self {
        let d = ray.dir;
        let ad = d.abs();
        // Largest |component|; ties resolve to the lower axis, deterministically.
        let kz = if ad.x >= ad.y && ad.x >= ad.z {
            0
        } else if ad.y >= ad.z {
            1
        } else {
            2
        };
        let mut kx = if kz == 2 { 0 } else { kz + 1 };
        let mut ky = if kx == 2 { 0 } else { kx + 1 };
        let da = d.to_array();
        if da[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let dz = da[kz];
        let o = ray.origin.to_array();
        let valid = dz != 0.0 && d.is_finite();
        RayPrecomp {
            kx,
            ky,
            kz,
            sx: da[kx] * (1.0 / dz),
            sy: da[ky] * (1.0 / dz),
            sz: 1.0 / dz,
            ox: o[kx],
            oy: o[ky],
            oz: o[kz],
            valid,
        }
    }

    /// `false` for a zero or non-finite direction: such a ray never hits anything.
    #[inline]
    pub fn is_valid(&self) -> bool {
        self.valid
    }
}

/// Watertight ray/triangle test. Returns `(t, u, v)` with the hit point
/// `(1-u-v)*a + u*b + v*c`, or `None`. See the module documentation for the exact rules.
#[inline]
pub fn intersect_triangle(
    p: &RayPrecomp,
    a: Vec3,
    b: Vec3,
    c: Vec3,
    tmin: f32,
    tmax: f32,
) -> Option<(f32, f32, f32)> {
    let a = [a.x, a.y, a.z, 0.0];
    let b = [b.x, b.y, b.z, 0.0];
    let c = [c.x, c.y, c.z, 0.0];
    intersect_tri_core(p, &a, &b, &c, tmin, tmax)
}

/// The test on vertices stored as `[x, y, z, w]` (`w` ignored), as in [`crate::TriVerts`].
#[inline(always)]
pub(crate) fn intersect_tri_core(
    p: &RayPrecomp,
    a: &[f32; 4],
    b: &[f32; 4],
    c: &[f32; 4],
    tmin: f32,
    tmax: f32,
) -> Option<(f32, f32, f32)> {
    // `& 3` lets the compiler drop the bounds checks (indices are 0..=2).
    let (kx, ky, kz) = (p.kx & 3, p.ky & 3, p.kz & 3);
    let (sx, sy) = (p.sx, p.sy);

    // Origin-relative, permuted coordinates.
    let az = a[kz] - p.oz;
    let bz = b[kz] - p.oz;
    let cz = c[kz] - p.oz;
    // Sheared 2D coordinates. Two separate roundings (product, then difference): no FMA.
    let ax = (a[kx] - p.ox) - sx * az;
    let ay = (a[ky] - p.oy) - sy * az;
    let bx = (b[kx] - p.ox) - sx * bz;
    let by = (b[ky] - p.oy) - sy * bz;
    let cx = (c[kx] - p.ox) - sx * cz;
    let cy = (c[ky] - p.oy) - sy * cz;

    // Edge functions.
    let (p_cb, p_cb2) = (cx * by, cy * bx);
    let (p_ac, p_ac2) = (ax * cy, ay * cx);
    let (p_ba, p_ba2) = (bx * ay, by * ax);
    let u = p_cb - p_cb2;
    let v = p_ac - p_ac2;
    let w = p_ba - p_ba2;

    // Mixed signs: a miss. (min < 0 iff some < 0, max > 0 iff some > 0; -0.0 counts as 0.
    // A NaN may slip through here but then fails the range test on t.)
    if (fmin(fmin(u, v), w) < 0.0) & (fmax(fmax(u, v), w) > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }

    let sz = p.sz;
    let t_scaled = u * (sz * az) + v * (sz * bz) + w * (sz * cz);
    let mut t = t_scaled / det;
    // A projection at rounding-noise level (module docs, "Edge-on crossings"): `t` is not
    // accurate, put it where the ray passes the triangle.
    let zmax = fmax(fmax(az.abs(), bz.abs()), cz.abs());
    let sum = ((ax.abs() + ay.abs()) + (bx.abs() + by.abs())) + (cx.abs() + cy.abs());
    let prods =
        ((p_cb.abs() + p_cb2.abs()) + (p_ac.abs() + p_ac2.abs())) + (p_ba.abs() + p_ba2.abs());
    if det.abs() <= NOISE_U * (8.0 * (zmax + sum) * sum + 4.0 * prods) {
        t = noisy_hit_t(p, a, b, c, t)?;
    }
    // NaN-safe: a NaN t fails `t >= tmin`. `t <= f32::MAX` rejects +inf even when tmax = inf.
    if !(t >= tmin && t <= tmax && t <= f32::MAX) {
        return None;
    }

    // Degeneracy guard (module docs).
    if degenerate_in_3d(a, b, c) {
        return None;
    }
    if (u == 0.0 || v == 0.0 || w == 0.0)
        && !zero_edge_accept(det, u, v, w, [ax, ay, bx, by, cx, cy])
    {
        return None;
    }
    Some((t, v / det, w / det))
}

/// Unit roundoff `u = 2⁻²⁴` of the noise bound on `det` (module docs).
pub(crate) const NOISE_U: f32 = f32::EPSILON * 0.5;

/// Dilation of the triangle's box for [`noisy_hit_t`], per unit of `M = max|v - o|` (the
/// largest origin-relative vertex coordinate): `8ε = 16u`, twice the worst sheared-coordinate
/// error (`~7u·M`), and below the traversals' box dilation (`16ε·(max|o| + max|scene|)`,
/// [`crate::bvh2::traverse`]), so a clamped `t` lies inside every enclosing box they test.
pub(crate) const NOISY_BOX_DILATION: f32 = 8.0 * f32::EPSILON;

/// `t` of a candidate whose projection is at rounding-noise level (module docs,
/// "Edge-on crossings"): where the ray crosses the triangle's plane (the given `t` if that
/// is not finite), clamped to the range in which the ray (as the test
/// models it, `(sx·z, sy·z, z)` in origin-relative permuted coordinates, `t = z·sz`) lies in
/// the triangle's bounding box dilated by `NOISY_BOX_DILATION · max|v - o|`; `None`
/// when it never does (or `t` is NaN). Plain operations in a fixed order (triangle.wgsl
/// mirrors them).
#[cold]
#[inline(never)]
pub(crate) fn noisy_hit_t(
    p: &RayPrecomp,
    a: &[f32; 4],
    b: &[f32; 4],
    c: &[f32; 4],
    t: f32,
) -> Option<f32> {
    if t.is_nan() {
        return None;
    }
    let (kx, ky, kz) = (p.kx & 3, p.ky & 3, p.kz & 3);
    // Origin-relative, permuted (kx, ky, kz) vertex coordinates.
    let rel = |v: &[f32; 4]| [v[kx] - p.ox, v[ky] - p.oy, v[kz] - p.oz];
    let (ra, rb, rc) = (rel(a), rel(b), rel(c));
    // Where the ray crosses the triangle's plane, in the test's model of the ray: accurate
    // where the noisy weights are not (it is the same for coplanar neighbours, and negative
    // for a ray leaving the plane: no self-hit). The raw `t` when the plane gives none.
    let e1 = [rb[0] - ra[0], rb[1] - ra[1], rb[2] - ra[2]];
    let e2 = [rc[0] - ra[0], rc[1] - ra[1], rc[2] - ra[2]];
    let n = [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ];
    let num = (n[0] * ra[0] + n[1] * ra[1]) + n[2] * ra[2];
    let den = (n[0] * p.sx + n[1] * p.sy) + n[2];
    let t_plane = (num / den) * p.sz;
    let t = if t_plane.is_finite() { t_plane } else { t };
    // The triangle's box in these coordinates, dilated by the sheared-coordinate error
    // bound, which scales with the origin-relative coordinates.
    let amax = |r: &[f32; 3]| fmax(fmax(r[0].abs(), r[1].abs()), r[2].abs());
    let m_rel = fmax(fmax(amax(&ra), amax(&rb)), amax(&rc));
    let dil = NOISY_BOX_DILATION * m_rel;
    let range = |k: usize| -> (f32, f32) {
        (
            fmin(fmin(ra[k], rb[k]), rc[k]) - dil,
            fmax(fmax(ra[k], rb[k]), rc[k]) + dil,
        )
    };
    let (mut lo, mut hi) = range(2);
    // The ray's sheared coordinates s·z within [rlo, rhi].
    for (s, (rlo, rhi)) in [(p.sx, range(0)), (p.sy, range(1))] {
        if s > 0.0 {
            lo = fmax(lo, rlo / s);
            hi = fmin(hi, rhi / s);
        } else if s < 0.0 {
            lo = fmax(lo, rhi / s);
            hi = fmin(hi, rlo / s);
        } else if !(rlo <= 0.0 && 0.0 <= rhi) {
            return None;
        }
    }
    // An empty interval, or a NaN bound.
    if lo.partial_cmp(&hi).is_none_or(Ordering::is_gt) {
        return None;
    }
    let sz = p.sz;
    let (tlo, thi) = if sz > 0.0 {
        (lo * sz, hi * sz)
    } else {
        (hi * sz, lo * sz)
    };
    Some(fmin(fmax(t, tlo), thi))
}

/// The guard's bound: `8u` with `u = 2⁻²⁴` (module docs, "Degeneracy guard").
pub(crate) const DEGENERATE_3D: f32 = 4.0 * f32::EPSILON;

/// `true` if the triangle is degenerate in 3D at float precision: the L1 norm of the
/// computed `(B-A) × (C-A)` is at most `8u` times the sum of its six products' magnitudes.
/// Plain `*`, `-`, `+` in a fixed order (mirrored by the 4-wide test and triangle.wgsl).
#[inline(always)]
pub(crate) fn degenerate_in_3d(a: &[f32; 4], b: &[f32; 4], c: &[f32; 4]) -> bool {
    let (e1x, e1y, e1z) = (b[0] - a[0], b[1] - a[1], b[2] - a[2]);
    let (e2x, e2y, e2z) = (c[0] - a[0], c[1] - a[1], c[2] - a[2]);
    let (px, px2) = (e1y * e2z, e1z * e2y);
    let (py, py2) = (e1z * e2x, e1x * e2z);
    let (pz, pz2) = (e1x * e2y, e1y * e2x);
    let n = ((px - px2).abs() + (py - py2).abs()) + (pz - pz2).abs();
    let prods = ((px.abs() + px2.abs()) + (py.abs() + py2.abs())) + (pz.abs() + pz2.abs());
    n <= DEGENERATE_3D * prods
}

/// `max` without NaN handling (`maxss`; inputs here are never NaN when it matters).
#[inline(always)]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// `min` without NaN handling (`minss`).
#[inline(always)]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// `true` if `d` is a top-left edge vector: `d.y > 0 || (d.y == 0 && d.x < 0)`.
#[inline(always)]
fn top_left(dx: f32, dy: f32) -> bool {
    dy > 0.0 || (dy == 0.0 && dx < 0.0)
}

/// Resolve exactly-zero edge functions (see module docs): every zero edge must be top-left
/// when oriented with the interior on its left.
#[cold]
#[inline(never)]
pub(crate) fn zero_edge_accept(det: f32, u: f32, v: f32, w: f32, s: [f32; 6]) -> bool {
    let [ax, ay, bx, by, cx, cy] = s;
    // det < 0: A',B',C' counter-clockwise, interior left of winding-order edges: d = to - from.
    // det > 0: clockwise, reverse: d = from - to.
    let ccw = det < 0.0;
    let edge_ok = |e: f32, fx: f32, fy: f32, tx: f32, ty: f32| -> bool {
        if e != 0.0 {
            return true;
        }
        if ccw {
            top_left(tx - fx, ty - fy)
        } else {
            top_left(fx - tx, fy - ty)
        }
    };
    edge_ok(u, bx, by, cx, cy) && edge_ok(v, cx, cy, ax, ay) && edge_ok(w, ax, ay, bx, by)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3;

    #[test]
    fn simple_hit_and_barycentrics() {
        let ray = Ray::new(vec3(0.25, 0.25, -1.0), vec3(0.0, 0.0, 1.0));
        let p = RayPrecomp::new(&ray);
        let a = vec3(0.0, 0.0, 0.0);
        let b = vec3(1.0, 0.0, 0.0);
        let c = vec3(0.0, 1.0, 0.0);
        let (t, u, v) = intersect_triangle(&p, a, b, c, 0.0, f32::INFINITY).unwrap();
        assert_eq!(t, 1.0);
        assert!((u - 0.25).abs() < 1e-7 && (v - 0.25).abs() < 1e-7);
        // Reversed winding hits too (no culling), same barycentrics per vertex.
        let (t2, u2, v2) = intersect_triangle(&p, a, c, b, 0.0, f32::INFINITY).unwrap();
        assert_eq!(t2, 1.0);
        assert!((u2 - 0.25).abs() < 1e-7 && (v2 - 0.25).abs() < 1e-7);
        // Range.
        assert!(intersect_triangle(&p, a, b, c, 0.0, 0.999).is_none());
        assert!(intersect_triangle(&p, a, b, c, 1.001, 2.0).is_none());
        assert!(intersect_triangle(&p, a, b, c, 1.0, 1.0).is_some());
    }

    #[test]
    fn shared_edge_exactly_once() {
        // Quad split along the diagonal x == y; rays exactly on the diagonal.
        let q = [
            vec3(0.0, 0.0, 0.0),
            vec3(1.0, 0.0, 0.0),
            vec3(1.0, 1.0, 0.0),
            vec3(0.0, 1.0, 0.0),
        ];
        let t1 = [q[0], q[1], q[2]];
        let t2 = [q[0], q[2], q[3]];
        for i in 1..100 {
            let s = i as f32 / 100.0;
            for dir in [
                vec3(0.0, 0.0, 1.0),
                vec3(0.0, 0.0, -1.0),
                vec3(0.3, -0.2, 1.0),
            ] {
                let o = vec3(s, s, 0.0) - dir * 2.0;
                let ray = Ray::new(o, dir);
                let p = RayPrecomp::new(&ray);
                let h1 = intersect_triangle(&p, t1[0], t1[1], t1[2], 0.0, f32::INFINITY);
                let h2 = intersect_triangle(&p, t2[0], t2[1], t2[2], 0.0, f32::INFINITY);
                assert_eq!(
                    h1.is_some() as u32 + h2.is_some() as u32,
                    1,
                    "s={s} dir={dir}"
                );
            }
        }
    }

    #[test]
    fn degenerate_and_zero_dir() {
        let a = vec3(0.0, 0.0, 0.0);
        let b = vec3(1.0, 0.0, 0.0);
        let ray = Ray::new(vec3(0.0, 0.0, -1.0), vec3(0.0, 0.0, 1.0));
        let p = RayPrecomp::new(&ray);
        assert!(intersect_triangle(&p, a, a, b, 0.0, f32::INFINITY).is_none());
        assert!(intersect_triangle(&p, a, a, a, 0.0, f32::INFINITY).is_none());
        let zero = Ray::new(vec3(0.1, 0.1, 0.0), Vec3::ZERO);
        let pz = RayPrecomp::new(&zero);
        assert!(!pz.is_valid());
        assert!(intersect_triangle(&pz, a, b, vec3(0.0, 1.0, 0.0), 0.0, f32::INFINITY).is_none());
    }
}
