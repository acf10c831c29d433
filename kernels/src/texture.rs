//! Texture lookups at a hit: the texture coordinates interpolated over the hit triangle's
//! vertices (the hit's barycentrics, which a moving instance's local triangle shares), and
//! a bilinear filter over the texels with the texture's wrap mode per axis. A material's
//! `kd_texture` multiplies its `kd` there, and a normal map perturbs the shading normal in
//! the tangent frame made from the triangle's positions and texture coordinates (generated
//! tangents: the flattened triangle's, a moving instance's at shutter open). texture.wgsl
//! mirrors this file.

use glam::{Vec2, Vec3, Vec4};
use rayflow_scenes::{Scene, Texture, Wrap};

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
    let x = uv.x * t.width as f32 - 0.5;
    let y = uv.y * t.height as f32 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let texel = |i: f32, j: f32| {
        let xi = wrap_index(i as i64, t.width, t.wrap[0]);
        let yi = wrap_index(j as i64, t.height, t.wrap[1]);
        Vec4::from_array(t.texels[(yi * t.width + xi) as usize])
    };
    let top = texel(x0, y0).lerp(texel(x0 + 1.0, y0), fx);
    let bottom = texel(x0, y0 + 1.0).lerp(texel(x0 + 1.0, y0 + 1.0), fx);
    top.lerp(bottom, fy)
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

/// The diffuse albedo of material `m` at the hit: `kd`, times its texture where it has one.
#[inline]
pub fn hit_kd(scene: &Scene, m: u32, prim: u32, bary: Vec2) -> Vec3 {
    let mat = &scene.materials[m as usize];
    match mat.kd_texture {
        None => mat.kd,
        Some(t) => {
            let tex = &scene.textures[t as usize];
            mat.kd * sample_bilinear(tex, hit_uv(scene, prim, bary)).truncate()
        }
    }
}

/// The shading normal `ns` at a hit of flattened triangle `prim` perturbed by material `m`'s
/// normal map, if it has one. The tangent runs along increasing u and the bitangent along
/// decreasing v (glTF's +y up in a top-left-origin image), both orthogonalised against `ns`;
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
    let [ua, ub, uc] = tri.map(|k| g.uvs[k as usize]);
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
    let texel = sample_bilinear(&scene.textures[t as usize], hit_uv(scene, prim, bary));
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
        }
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
