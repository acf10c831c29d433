//! Surface attributes at a hit, read from the scene's geometry: what the intersect stage
//! writes into the surface record and what the motion code evaluates at a time.

use glam::Vec3;
use rayflow_scenes::Scene;

/// Surface attributes of triangle `prim` at barycentrics (u, v).
#[inline]
pub fn surface_at(scene: &Scene, prim: u32, u: f32, v: f32) -> (Vec3, Vec3, Vec3, u32) {
    let g = &scene.geometry;
    let tri = g.triangles[prim as usize];
    let [a, b, c] = [tri[0], tri[1], tri[2]].map(|k| g.positions[k as usize]);
    let w = 1.0 - u - v;
    let p = a * w + b * u + c * v;
    let ng = (b - a).cross(c - a).normalize_or_zero();
    let ns = if g.normals.is_empty() {
        ng
    } else {
        let [na, nb, nc] = [tri[0], tri[1], tri[2]].map(|k| g.normals[k as usize]);
        let n = (na * w + nb * u + nc * v).normalize_or_zero();
        if n == Vec3::ZERO {
            ng
        } else {
            n
        }
    };
    (p, ng, ns, g.tri_material[prim as usize])
}

/// The largest absolute vertex coordinate of triangle `prim` as the flattened tables hold it
/// (a moving instance's at shutter open, as the GPU's `triangles` table): the scale of the
/// rounding error of intersection tests against that triangle, which the offset of rays
/// spawned from it must cover ([`rayflow_accel::offset_ray_origin_tri`]). The surface record
/// carries it in `geo_normal.w`; beside a triangle much larger than the hit point's
/// coordinates (a ground plane 2e6 across) the point's own magnitude is far too small a
/// scale, and 15 % of the rays leaving it hit it again.
pub fn tri_scale(scene: &Scene, prim: u32) -> f32 {
    let g = &scene.geometry;
    let tri = g.triangles[prim as usize];
    let [a, b, c] = [tri[0], tri[1], tri[2]].map(|k| g.positions[k as usize]);
    rayflow_accel::tri_abs_max(a, b, c)
}
