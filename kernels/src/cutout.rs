//! Alpha cut-outs: a hit on a material whose opacity (`Material::opacity` times its base
//! texture's alpha at the hit) cuts it out is skipped, and the ray traced on from just past
//! it, for closest hits (traverse) and for shadow rays (which then need the hits in order).
//! `AlphaMode::Mask` cuts where the opacity is below the cut-off; `Blend` with probability
//! 1 − opacity, drawn from a hash of the ray and the triangle (the same ray through the same
//! triangle decides the same, on the CPU as in WGSL). A scene without cut-outs traces as
//! before; traverse.wgsl and shadow.wgsl compile the loops in under the library's ALPHA flag.

use glam::Vec2;
use rayflow_accel::{Accel, Hit, Ray};
use rayflow_scenes::{AlphaMode, Scene};

use crate::texture::{hit_uv, sample};

/// How many cut-out surfaces one ray passes at most; past that it stops at the next one.
pub const MAX_CUTOUTS: u32 = 64;

/// Whether any material cuts rays out.
pub fn scene_has_cutouts(scene: &Scene) -> bool {
    scene
        .materials
        .iter()
        .any(|m| m.alpha_mode != AlphaMode::Opaque)
}

/// A uniform number in [0, 1) from a ray and a triangle (lowbias32-style mixing).
#[inline]
pub fn cutout_hash(ray: &Ray, prim: u32) -> f32 {
    let a = ray.dir.x.to_bits() ^ ray.origin.y.to_bits();
    let b = ray.dir.y.to_bits() ^ ray.origin.x.to_bits() ^ ray.dir.z.to_bits();
    let mut h = prim.wrapping_mul(0x9e37_79b9) ^ a;
    h ^= h >> 16;
    h = h.wrapping_mul(0x85eb_ca6b);
    h ^= b;
    h ^= h >> 13;
    h = h.wrapping_mul(0xc2b2_ae35);
    h ^= h >> 16;
    (h >> 8) as f32 / (1u32 << 24) as f32
}

/// Whether `ray` passes through its hit on flattened triangle `prim` at barycentrics `bary`.
#[inline]
pub fn passes_through(scene: &Scene, ray: &Ray, prim: u32, bary: Vec2) -> bool {
    let m = &scene.materials[scene.geometry.tri_material[prim as usize] as usize];
    if m.alpha_mode == AlphaMode::Opaque {
        return false;
    }
    let mut opacity = m.opacity;
    if let Some(t) = m.kd_texture {
        opacity *= sample(&scene.textures[t as usize], hit_uv(scene, prim, bary)).w;
    }
    match m.alpha_mode {
        AlphaMode::Opaque => false,
        AlphaMode::Mask(cutoff) => opacity < cutoff,
        AlphaMode::Blend => cutout_hash(ray, prim) >= opacity,
    }
}

/// The smallest f32 above a non-negative `t`: the next segment starts past the hit.
#[inline]
pub fn next_up(t: f32) -> f32 {
    f32::from_bits(t.max(0.0).to_bits() + 1)
}

/// The closest hit of `ray` that is not cut out.
pub fn closest_opaque(accel: &dyn Accel, scene: &Scene, ray: &Ray, time: f32) -> Hit {
    let mut r = *ray;
    let mut h = accel.intersect_at(&r, time);
    let mut passed = 0;
    while h.prim != Hit::MISS_PRIM
        && passed < MAX_CUTOUTS
        && passes_through(scene, ray, h.prim, Vec2::new(h.u, h.v))
    {
        r.tmin = next_up(h.t);
        h = accel.intersect_at(&r, time);
        passed += 1;
    }
    h
}

/// Whether something not cut out lies along `ray` (an any-hit query first: a shadow ray
/// that reaches the light through nothing costs what it did).
pub fn occluded_opaque(accel: &dyn Accel, scene: &Scene, ray: &Ray, time: f32) -> bool {
    if !accel.occluded_at(ray, time) {
        return false;
    }
    closest_opaque(accel, scene, ray, time).prim != Hit::MISS_PRIM
}
