//! Texture lookups at a hit: the texture coordinates interpolated over the hit triangle's
//! vertices (the hit's barycentrics, which a moving instance's local triangle shares), mapped
//! by the texture's uv transform, and a bilinear filter over the texels with the texture's
//! wrap mode per axis. A material's `kd_texture` multiplies its `kd` there, its
//! `emissive_texture` its `ke`, its metallic-roughness texture gives the glossy BSDF of the
//! metallic and roughness there ([`hit_bsdf`]), and a normal map perturbs the shading normal
//! in the tangent frame made from the triangle's positions and texture coordinates (generated
//! tangents: the flattened triangle's, a moving instance's at shutter open). texture.wgsl
//! mirrors this file.

use glam::{Vec2, Vec3, Vec4};
use rayflow_scenes::{Material, MaterialKind, Scene, Texture, Wrap};

use crate::bsdf::Bsdf;
use crate::frame::{luminance, uniform_triangle};

/// Texel index `i` of `n` under `wrap`.
#[inline]
fn wrap_index(i: i64, n: u32, wrap: Wrap) -> u32 {
    let n = n as i64;
    let k = match wrap {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::Clamp => i.clamp(0, n - 1),
        Wrap::Mirror => {
            let p = i.rem_euclid(2 * n);
            if p < n {
                p
            } else {
                2 * n - 1 - p
            }
        }
    };
    k as u32
}

/// Bilinear lookup at (u, v), texel centres at (i + ½) / size.
pub fn sample_bilinear(t: &Texture, uv: Vec2) -> Vec4 {
    bilinear_level(t, 0, uv)
}

/// Bilinear lookup in mip level `k` of `t`.
fn bilinear_level(t: &Texture, k: u32, uv: Vec2) -> Vec4 {
    let (width, height, texels) = t.level(k);
    let x = uv.x * width as f32 - 0.5;
    let y = uv.y * height as f32 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let texel = |i: f32, j: f32| {
        let xi = wrap_index(i as i64, width, t.wrap[0]);
        let yi = wrap_index(j as i64, height, t.wrap[1]);
        Vec4::from_array(texels[(yi * width + xi) as usize])
    };
    let top = texel(x0, y0).lerp(texel(x0 + 1.0, y0), fx);
    let bottom = texel(x0, y0 + 1.0).lerp(texel(x0 + 1.0, y0 + 1.0), fx);
    top.lerp(bottom, fy)
}

/// Texture `t` at the hit's texture coordinates `uv` (its transform applied, then bilinear),
/// at level 0.
#[inline]
pub fn sample(t: &Texture, uv: Vec2) -> Vec4 {
    sample_bilinear(t, t.transform.apply(uv))
}

/// The level-of-detail of a hit without a footprint: every lookup reads level 0.
pub const NO_FOOTPRINT: f32 = f32::NEG_INFINITY;

/// The part of a texture lookup's level of detail that does not depend on the texture, at a
/// hit at distance `t` along unit `dir` on flattened triangle `prim`, for a ray cone that
/// leaves the camera with spread angle `spread` (its width at distance t is `spread` · t):
/// log2(width / |cos θ|) + ½ log2(uv area / world area) of the triangle (Akenine-Möller et
/// al. 2021, "Improved Shader and Texture Level of Detail Using Ray Cones"). A texture adds
/// ½ log2(its texel count × its transform's area scale) ([`level_of_detail`]), so that a
/// texel the size of the footprint is level 0. [`NO_FOOTPRINT`] where `spread` is 0 or the
/// triangle's uv or world area is 0.
pub fn lod_base(scene: &Scene, prim: u32, t: f32, dir: Vec3, spread: f32) -> f32 {
    let g = &scene.geometry;
    if spread <= 0.0 || g.uvs.is_empty() {
        return NO_FOOTPRINT;
    }
    let tri = g.triangles[prim as usize];
    let [a, b, c] = tri.map(|k| g.positions[k as usize]);
    let [ua, ub, uc] = tri.map(|k| g.uvs[k as usize]);
    let cross = (b - a).cross(c - a);
    let world = cross.length();
    let (d1, d2) = (ub - ua, uc - ua);
    let uv = (d1.x * d2.y - d1.y * d2.x).abs();
    let cos = (cross.dot(dir) / world).abs();
    let lod = (spread * t / cos).log2() + 0.5 * (uv / world).log2();
    if lod.is_nan() || uv == 0.0 || world == 0.0 {
        NO_FOOTPRINT
    } else {
        lod
    }
}

/// Texture `t`'s level of detail for a hit's [`lod_base`]: the mip level whose texel matches
/// the footprint, clamped to the chain (fractional: trilinear).
#[inline]
pub fn level_of_detail(t: &Texture, lod_base: f32) -> f32 {
    (lod_base + level_of_detail_term(t)).clamp(0.0, t.mips.len() as f32)
}

/// Texture `t`'s part of a level of detail: ½ log2(its texel count × its transform's area
/// scale).
pub fn level_of_detail_term(t: &Texture) -> f32 {
    let texels = t.width as f32 * t.height as f32 * t.transform.area_scale();
    0.5 * texels.log2()
}

/// Texture `t` at `uv` for a hit's [`lod_base`]: at level 0 where the footprint is no larger
/// than a texel (exactly [`sample`]), else trilinear between the two levels around its
/// level of detail.
#[inline]
pub fn sample_at(t: &Texture, uv: Vec2, lod_base: f32) -> Vec4 {
    if lod_base == NO_FOOTPRINT || t.mips.is_empty() {
        return sample(t, uv);
    }
    let lod = level_of_detail(t, lod_base);
    if lod <= 0.0 {
        return sample(t, uv);
    }
    let uv = t.transform.apply(uv);
    let k = lod.floor();
    let fine = bilinear_level(t, k as u32, uv);
    let f = lod - k;
    if f == 0.0 {
        return fine;
    }
    fine.lerp(bilinear_level(t, k as u32 + 1, uv), f)
}

/// Texture coordinates of flattened triangle `prim` at barycentrics (u, v); (0, 0) for a
/// scene without them.
#[inline]
pub fn hit_uv(scene: &Scene, prim: u32, bary: Vec2) -> Vec2 {
    let g = &scene.geometry;
    if g.uvs.is_empty() {
        return Vec2::ZERO;
    }
    let t = g.triangles[prim as usize];
    let [a, b, c] = t.map(|k| g.uvs[k as usize]);
    a * (1.0 - bary.x - bary.y) + b * bary.x + c * bary.y
}

/// Whether material `m` reads a texture where it is shaded (its BSDF or its emission): a
/// hit on it needs its level of detail.
#[inline]
pub fn material_is_textured(m: &Material) -> bool {
    bsdf_is_textured(m) || m.emissive_texture.is_some()
}

/// Whether material `m`'s BSDF varies over its surface (a base colour or
/// metallic-roughness texture), so that [`hit_bsdf`] must be asked at every hit.
#[inline]
pub fn bsdf_is_textured(m: &Material) -> bool {
    m.kd_texture.is_some() || m.metal_rough.is_some()
}

/// The BSDF of material `m` at the hit, from `bsdf` (its constant BSDF, `Bsdf::from_material`),
/// its textures read at the hit's level of detail `lod` ([`lod_base`], or [`NO_FOOTPRINT`]):
/// with a metallic-roughness texture the glossy mapping of the factors times the texel
/// (metallic × B, roughness × G: kd = base·(1 − m), ks = mix(0.04, base, m), α = max(r²,
/// 0.001), the lobe chosen by the luminances of that kd and ks), then kd times the base
/// colour texture.
#[inline]
pub fn hit_bsdf(scene: &Scene, bsdf: &Bsdf, m: u32, prim: u32, bary: Vec2, lod: f32) -> Bsdf {
    let mat = &scene.materials[m as usize];
    let mut out = *bsdf;
    if mat.kd_texture.is_none() && mat.metal_rough.is_none() {
        return out;
    }
    let uv = hit_uv(scene, prim, bary);
    if let Some(mr) = &mat.metal_rough {
        let texel = sample_at(&scene.textures[mr.texture as usize], uv, lod);
        let metallic = (mr.metallic * texel.z).clamp(0.0, 1.0);
        let roughness = (mr.roughness * texel.y).clamp(0.0, 1.0);
        let kd = mr.base * (1.0 - metallic);
        let ks = Vec3::splat(0.04).lerp(mr.base, metallic);
        let (ld, ls) = (luminance(kd), luminance(ks));
        out = Bsdf {
            kind: MaterialKind::Glossy,
            kd,
            ks,
            alpha: (roughness * roughness).max(MIN_GLOSSY_ALPHA),
            p_spec: if ld + ls > 0.0 { ls / (ld + ls) } else { 0.0 },
            ..out
        };
    }
    if let Some(t) = mat.kd_texture {
        out.kd *= sample_at(&scene.textures[t as usize], uv, lod).truncate();
    }
    out
}

/// The GGX α a metallic-roughness texture's roughness is held above (glTF's mapping of
/// docs/scenes.md: below it a factor-only metal is a mirror).
pub const MIN_GLOSSY_ALPHA: f32 = 1e-3;

/// The diffuse albedo of material `m` at the hit: `kd`, times its texture where it has one
/// (the metallic-roughness texture's kd where it has one).
#[inline]
pub fn hit_kd(scene: &Scene, bsdf: &Bsdf, m: u32, prim: u32, bary: Vec2, lod: f32) -> Vec3 {
    hit_bsdf(scene, bsdf, m, prim, bary, lod).kd
}

/// The radiance that stands for material `m`'s emission over flattened triangle `prim` where
/// one number must (its power for light selection): `ke`, times its emissive texture's mean
/// over the triangle, estimated from 16 stratified points at the mip level whose texels are
/// a sixteenth of the triangle's uv area (so the points average what lies between them).
pub fn emission_proxy(scene: &Scene, m: &Material, prim: u32) -> Vec3 {
    let Some(t) = m.emissive_texture else {
        return m.ke;
    };
    let g = &scene.geometry;
    let tex = &scene.textures[t as usize];
    if g.uvs.is_empty() {
        return m.ke * sample(tex, Vec2::ZERO).truncate();
    }
    let [ua, ub, uc] = g.triangles[prim as usize].map(|k| g.uvs[k as usize]);
    let (d1, d2) = (ub - ua, uc - ua);
    let uv_area = 0.5 * (d1.x * d2.y - d1.y * d2.x).abs();
    let lod = 0.5 * (uv_area / 16.0).log2();
    let lod = if lod.is_finite() { lod } else { NO_FOOTPRINT };
    let mut sum = Vec3::ZERO;
    for i in 0..4 {
        for j in 0..4 {
            let (b0, b1) = uniform_triangle([(i as f32 + 0.5) / 4.0, (j as f32 + 0.5) / 4.0]);
            // The point a·b0 + b·b1 + c·(1 − b0 − b1) as the hit's barycentrics.
            let uv = ua * b0 + ub * b1 + uc * (1.0 - b0 - b1);
            sum += sample_at(tex, uv, lod).truncate();
        }
    }
    m.ke * sum / 16.0
}

/// The radiance material `m` emits at the hit: `ke`, times its emissive texture's RGB where
/// it has one (at level of detail `lod`).
#[inline]
pub fn hit_emission(scene: &Scene, m: u32, prim: u32, bary: Vec2, lod: f32) -> Vec3 {
    let mat = &scene.materials[m as usize];
    match mat.emissive_texture {
        None => mat.ke,
        Some(t) => {
            let tex = &scene.textures[t as usize];
            mat.ke * sample_at(tex, hit_uv(scene, prim, bary), lod).truncate()
        }
    }
}

/// The shading normal `ns` at a hit of flattened triangle `prim` perturbed by material `m`'s
/// normal map, if it has one. The tangent runs along increasing u and the bitangent along
/// decreasing v of the map's (transformed) coordinates (glTF's +y up in a top-left-origin image), both orthogonalised against `ns`;
/// a triangle whose texture coordinates span no area keeps `ns`.
#[inline]
pub fn normal_mapped(scene: &Scene, m: u32, prim: u32, bary: Vec2, ns: Vec3) -> Vec3 {
    let Some(t) = scene.materials[m as usize].normal_texture else {
        return ns;
    };
    let g = &scene.geometry;
    if g.uvs.is_empty() {
        return ns;
    }
    let tri = g.triangles[prim as usize];
    let [a, b, c] = tri.map(|k| g.positions[k as usize]);
    // The tangent frame follows the coordinates the map is read at: the map's transform
    // applied to the vertices' (affine, so the same as transforming the interpolated uv).
    let map = &scene.textures[t as usize];
    let [ua, ub, uc] = tri.map(|k| map.transform.apply(g.uvs[k as usize]));
    let (dp1, dp2) = (b - a, c - a);
    let (duv1, duv2) = (ub - ua, uc - ua);
    let det = duv1.x * duv2.y - duv1.y * duv2.x;
    if det == 0.0 || !det.is_finite() {
        return ns;
    }
    let dpdu = (dp1 * duv2.y - dp2 * duv1.y) / det;
    let dpdv = (dp2 * duv1.x - dp1 * duv2.x) / det;
    let tangent = (dpdu - ns * ns.dot(dpdu)).normalize_or_zero();
    let bitangent = (-dpdv - ns * ns.dot(-dpdv) - tangent * tangent.dot(-dpdv)).normalize_or_zero();
    if tangent == Vec3::ZERO || bitangent == Vec3::ZERO {
        return ns;
    }
    let texel = sample(map, hit_uv(scene, prim, bary));
    let local = texel.truncate() * 2.0 - Vec3::ONE;
    let n = (tangent * local.x + bitangent * local.y + ns * local.z).normalize_or_zero();
    if n == Vec3::ZERO {
        ns
    } else {
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tex(wrap: Wrap) -> Texture {
        Texture {
            source: "test".into(),
            width: 2,
            height: 1,
            texels: vec![[0.0, 0.0, 0.0, 1.0], [1.0, 0.5, 0.25, 1.0]],
            wrap: [wrap, wrap],
            transform: Default::default(),
            mips: Vec::new(),
        }
    }

    #[test]
    fn sample_at_reads_level_0_without_a_footprint_and_blends_two_levels_with_one() {
        let t = Texture {
            source: "test".into(),
            width: 2,
            height: 2,
            texels: vec![[1.0; 4], [0.0; 4], [0.0; 4], [1.0; 4]],
            wrap: [Wrap::Repeat; 2],
            transform: Default::default(),
            mips: Vec::new(),
        }
        .with_mips();
        let uv = Vec2::new(0.25, 0.25);
        assert_eq!(sample_at(&t, uv, NO_FOOTPRINT), sample(&t, uv));
        // level_of_detail_term is ½ log2(4) = 1: a base of −1 is level 0, −0.5 half way to
        // level 1 (the mean, 0.5), 0 and above level 1.
        assert_eq!(level_of_detail(&t, -1.0), 0.0);
        assert_eq!(sample_at(&t, uv, -1.0).x, 1.0);
        assert!((sample_at(&t, uv, -0.5).x - 0.75).abs() < 1e-6);
        assert!((sample_at(&t, uv, 5.0).x - 0.5).abs() < 1e-6);
    }

    #[test]
    fn bilinear_interpolates_between_texel_centres_and_wraps() {
        let t = tex(Wrap::Repeat);
        // At a texel centre: the texel.
        assert_eq!(sample_bilinear(&t, Vec2::new(0.75, 0.5)).x, 1.0);
        // Half way between the centres.
        assert!((sample_bilinear(&t, Vec2::new(0.5, 0.5)).x - 0.5).abs() < 1e-6);
        // Repeat: u = 0 lies half way between texel 1 (wrapped) and texel 0.
        assert!((sample_bilinear(&t, Vec2::new(0.0, 0.5)).x - 0.5).abs() < 1e-6);
        // Clamp: u = 0 is texel 0.
        assert_eq!(
            sample_bilinear(&tex(Wrap::Clamp), Vec2::new(0.0, 0.5)).x,
            0.0
        );
        // Mirror: u = 1.25 mirrors back onto 0.75.
        assert!((sample_bilinear(&tex(Wrap::Mirror), Vec2::new(1.25, 0.5)).x - 1.0).abs() < 1e-6);
    }
}
