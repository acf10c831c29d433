// texture: a textured material's BSDF, emission and normal at a hit (mirrors texture.rs).
// Compiled in only where the library sets TEXTURES (a scene with a textured material). The
// words follow the accel's (and an environment map's) in bvh_nodes: from scene.tex_base
// three header words per texture (width, height, wrap u | wrap v << 4, first texel word; the
// uv transform's rows, with the level of detail's texture term and the mip levels uploaded
// in their w), then two words per material with an emissive or metallic-roughness texture
// (GpuMaterial.texture_record is its offset: emissive + 1, metallic-roughness + 1, metallic
// and roughness factors; the base colour factor), each texel one word of RGBA f32 bits
// (row-major, row 0 at v = 0; a texture's mip levels after its level 0, finest first); from
// scene.uv_base two words per triangle, (uv0, uv1) and (uv2, 0, 0).
// #import scene
// #import frame

const WRAP_REPEAT: u32 = 0u;
const WRAP_CLAMP: u32 = 1u;
const WRAP_MIRROR: u32 = 2u;

fn texture_wrap(i: i32, n: u32, wrap: u32) -> u32 {
    let m = i32(n);
    if wrap == WRAP_CLAMP {
        return u32(clamp(i, 0, m - 1));
    }
    if wrap == WRAP_MIRROR {
        let p = ((i % (2 * m)) + 2 * m) % (2 * m);
        return u32(select(2 * m - 1 - p, p, p < m));
    }
    return u32(((i % m) + m) % m);
}

// A texel of the level whose size and first word h holds (h.z: the wrap modes).
fn texture_texel(h: vec4<u32>, x: i32, y: i32) -> vec4<f32> {
    let xi = texture_wrap(x, h.x, h.z & 15u);
    let yi = texture_wrap(y, h.y, h.z >> 4u);
    return bitcast<vec4<f32>>(bvh_nodes_get(h.w + yi * h.x + xi));
}

// Bilinear in the level h describes, at transformed coordinates uv.
fn texture_bilinear(h: vec4<u32>, uv: vec2<f32>) -> vec4<f32> {
    let x = uv.x * f32(h.x) - 0.5;
    let y = uv.y * f32(h.y) - 0.5;
    let x0 = floor(x);
    let y0 = floor(y);
    let fx = x - x0;
    let fy = y - y0;
    let i = i32(x0);
    let j = i32(y0);
    let top = mix(texture_texel(h, i, j), texture_texel(h, i + 1, j), fx);
    let bottom = mix(texture_texel(h, i, j + 1), texture_texel(h, i + 1, j + 1), fx);
    return mix(top, bottom, fy);
}

// Level k of the chain whose level 0 header h holds: its size and first word, the wraps kept
// (Texture::with_mips: each level half the one before, rounded up).
fn texture_level(h: vec4<u32>, k: u32) -> vec4<u32> {
    var w = h.x;
    var hh = h.y;
    var first = h.w;
    for (var i = 0u; i < k; i++) {
        first += w * hh;
        w = (w + 1u) / 2u;
        hh = (hh + 1u) / 2u;
    }
    return vec4<u32>(w, hh, h.z, first);
}

// UvTransform::apply: texture t's transform of uv.
fn texture_transform_uv(t: u32, uv: vec2<f32>) -> vec2<f32> {
    let r0 = bitcast<vec4<f32>>(bvh_nodes_get(scene.tex_base + 3u * t + 1u));
    let r1 = bitcast<vec4<f32>>(bvh_nodes_get(scene.tex_base + 3u * t + 2u));
    return vec2<f32>(r0.x * uv.x + r0.y * uv.y + r0.z, r1.x * uv.x + r1.y * uv.y + r1.z);
}

// texture.rs's NO_FOOTPRINT (-inf there; any level of detail this low reads level 0).
const TEXTURE_NO_FOOTPRINT: f32 = -1e30;

// SceneResources::pixel_spread: a camera ray cone's spread angle.
fn texture_pixel_spread() -> f32 {
    return 2.0 * scene.camera.tan_half_y / f32(scene.camera.height);
}

// lod_base: the texture-independent part of a hit's level of detail, from a ray cone of
// spread angle `spread` at distance t along unit dir on flattened triangle prim.
fn texture_lod_base(prim: u32, t: f32, dir: vec3<f32>, spread: f32) -> f32 {
    if spread <= 0.0 {
        return TEXTURE_NO_FOOTPRINT;
    }
    let tri = triangles_get(prim);
    let w0 = bitcast<vec4<f32>>(bvh_nodes_get(scene.uv_base + 2u * prim));
    let w1 = bitcast<vec4<f32>>(bvh_nodes_get(scene.uv_base + 2u * prim + 1u));
    let cr = cross3(tri.p1 - tri.p0, tri.p2 - tri.p0);
    let world = length3(cr);
    let d1 = w0.zw - w0.xy;
    let d2 = w1.xy - w0.xy;
    let uv = abs(d1.x * d2.y - d1.y * d2.x);
    let cosv = abs(dot3(cr, dir) / world);
    let lod = log2(spread * t / cosv) + 0.5 * log2(uv / world);
    if lod != lod || uv == 0.0 || world == 0.0 {
        return TEXTURE_NO_FOOTPRINT;
    }
    return lod;
}

// A hit's level of detail as shade, material and the cache lookup take it: the camera ray's
// footprint at depth 0, level 0 after a bounce.
fn texture_hit_lod(prim: u32, t: f32, dir: vec3<f32>, depth: u32) -> f32 {
    if depth != 0u {
        return TEXTURE_NO_FOOTPRINT;
    }
    return texture_lod_base(prim, t, dir, texture_pixel_spread());
}

// sample_at: level 0 where the footprint is no larger than a texel (exactly texture_sample),
// else trilinear between the two levels around the level of detail.
fn texture_sample_at(t: u32, uv_in: vec2<f32>, lod_base: f32) -> vec4<f32> {
    let h = bvh_nodes_get(scene.tex_base + 3u * t);
    let r0 = bitcast<vec4<f32>>(bvh_nodes_get(scene.tex_base + 3u * t + 1u));
    let levels = bvh_nodes_get(scene.tex_base + 3u * t + 2u).w;
    if levels <= 1u {
        return texture_sample(t, uv_in);
    }
    let lod = clamp(lod_base + r0.w, 0.0, f32(levels - 1u));
    if lod <= 0.0 {
        return texture_sample(t, uv_in);
    }
    let uv = texture_transform_uv(t, uv_in);
    let k = floor(lod);
    let fine = texture_bilinear(texture_level(h, u32(k)), uv);
    let f = lod - k;
    if f == 0.0 {
        return fine;
    }
    return mix(fine, texture_bilinear(texture_level(h, u32(k) + 1u), uv), f);
}

// sample: the texture's uv transform, then sample_bilinear (texel centres at (i + 1/2) /
// size).
fn texture_sample(t: u32, uv_in: vec2<f32>) -> vec4<f32> {
    let h = bvh_nodes_get(scene.tex_base + 3u * t);
    return texture_bilinear(h, texture_transform_uv(t, uv_in));
}

// hit_uv: the triangle's texture coordinates at barycentrics (u, v).
fn texture_hit_uv(prim: u32, bary: vec2<f32>) -> vec2<f32> {
    let w0 = bitcast<vec4<f32>>(bvh_nodes_get(scene.uv_base + 2u * prim));
    let w1 = bitcast<vec4<f32>>(bvh_nodes_get(scene.uv_base + 2u * prim + 1u));
    return w0.xy * (1.0 - bary.x - bary.y) + w0.zw * bary.x + w1.xy * bary.y;
}

// texture.rs's MIN_GLOSSY_ALPHA.
const TEXTURE_MIN_GLOSSY_ALPHA: f32 = 1e-3;

// hit_bsdf: with a metallic-roughness texture the glossy mapping of the factors times the
// texel, then kd times the base colour texture (kd_texture = texture index + 1; 0: none).
fn texture_hit_bsdf(m: GpuMaterial, prim: u32, bary: vec2<f32>, lod: f32) -> GpuMaterial {
    var out = m;
    if m.kd_texture == 0u && m.texture_record == 0u {
        return out;
    }
    let uv = texture_hit_uv(prim, bary);
    if m.texture_record != 0u {
        let rec = bvh_nodes_get(scene.tex_base + m.texture_record);
        if rec.y != 0u {
            let base = bitcast<vec4<f32>>(bvh_nodes_get(scene.tex_base + m.texture_record + 1u)).xyz;
            let texel = texture_sample_at(rec.y - 1u, uv, lod);
            let metallic = clamp(bitcast<f32>(rec.z) * texel.z, 0.0, 1.0);
            let roughness = clamp(bitcast<f32>(rec.w) * texel.y, 0.0, 1.0);
            let kd = base * (1.0 - metallic);
            let ks = mix(vec3<f32>(0.04), base, metallic);
            let ld = luminance(kd);
            let ls = luminance(ks);
            out.kind = MAT_GLOSSY;
            out.kd = kd;
            out.ks = ks;
            out.alpha = max(roughness * roughness, TEXTURE_MIN_GLOSSY_ALPHA);
            out.p_spec = select(0.0, ls / (ld + ls), ld + ls > 0.0);
        }
    }
    if m.kd_texture != 0u {
        out.kd = out.kd * texture_sample_at(m.kd_texture - 1u, uv, lod).xyz;
    }
    return out;
}

// hit_kd: the diffuse albedo of hit_bsdf.
fn texture_hit_kd(m: GpuMaterial, prim: u32, bary: vec2<f32>, lod: f32) -> vec3<f32> {
    return texture_hit_bsdf(m, prim, bary, lod).kd;
}

// hit_emission: ke times the material's emissive texture where it has one.
fn texture_hit_emission(m: GpuMaterial, prim: u32, bary: vec2<f32>, lod: f32) -> vec3<f32> {
    if m.texture_record == 0u {
        return m.ke;
    }
    let rec = bvh_nodes_get(scene.tex_base + m.texture_record);
    if rec.x == 0u {
        return m.ke;
    }
    return m.ke * texture_sample_at(rec.x - 1u, texture_hit_uv(prim, bary), lod).xyz;
}

// normal_mapped: the shading normal ns perturbed by the material's normal map
// (normal_texture = index + 1; 0: none), in the tangent frame of the flattened triangle.
fn texture_normal_mapped(m: GpuMaterial, prim: u32, bary: vec2<f32>, ns: vec3<f32>) -> vec3<f32> {
    if m.normal_texture == 0u {
        return ns;
    }
    let tri = triangles_get(prim);
    let w0 = bitcast<vec4<f32>>(bvh_nodes_get(scene.uv_base + 2u * prim));
    let w1 = bitcast<vec4<f32>>(bvh_nodes_get(scene.uv_base + 2u * prim + 1u));
    // The tangent frame of the map's transformed coordinates (texture.rs).
    let t = m.normal_texture - 1u;
    let uva = texture_transform_uv(t, w0.xy);
    let uvb = texture_transform_uv(t, w0.zw);
    let uvc = texture_transform_uv(t, w1.xy);
    let dp1 = tri.p1 - tri.p0;
    let dp2 = tri.p2 - tri.p0;
    let duv1 = uvb - uva;
    let duv2 = uvc - uva;
    let det = duv1.x * duv2.y - duv1.y * duv2.x;
    if det == 0.0 || !is_finite(det) {
        return ns;
    }
    let dpdu = (dp1 * duv2.y - dp2 * duv1.y) / det;
    let dpdv = (dp2 * duv1.x - dp1 * duv2.x) / det;
    let tangent = normalize_or_zero3(dpdu - ns * dot3(ns, dpdu));
    let bitangent = normalize_or_zero3(-dpdv - ns * dot3(ns, -dpdv) - tangent * dot3(tangent, -dpdv));
    if all(tangent == vec3<f32>(0.0)) || all(bitangent == vec3<f32>(0.0)) {
        return ns;
    }
    let texel = texture_sample(t, texture_hit_uv(prim, bary));
    let local = texel.xyz * 2.0 - vec3<f32>(1.0);
    let n = normalize_or_zero3(tangent * local.x + bitangent * local.y + ns * local.z);
    if all(n == vec3<f32>(0.0)) {
        return ns;
    }
    return n;
}

// cutout.rs's cutout_hash: a uniform number in [0, 1) from a ray and a triangle.
fn cutout_hash(o: vec3<f32>, d: vec3<f32>, prim: u32) -> f32 {
    let a = bitcast<u32>(d.x) ^ bitcast<u32>(o.y);
    let b = bitcast<u32>(d.y) ^ bitcast<u32>(o.x) ^ bitcast<u32>(d.z);
    var h = (prim * 0x9e3779b9u) ^ a;
    h ^= h >> 16u;
    h *= 0x85ebca6bu;
    h ^= b;
    h ^= h >> 13u;
    h *= 0xc2b2ae35u;
    h ^= h >> 16u;
    return f32(h >> 8u) / 16777216.0;
}

// cutout.rs's passes_through: whether the ray (o, d) passes its hit on prim at bary.
fn texture_passes_through(o: vec3<f32>, d: vec3<f32>, prim: u32, bary: vec2<f32>) -> bool {
    let m = materials_get(triangles_get(prim).material);
    if m.alpha_mode == ALPHA_OPAQUE {
        return false;
    }
    var opacity = m.opacity;
    if m.kd_texture != 0u {
        opacity *= texture_sample(m.kd_texture - 1u, texture_hit_uv(prim, bary)).w;
    }
    if m.alpha_mode == ALPHA_MASK {
        return opacity < m.alpha_cutoff;
    }
    return cutout_hash(o, d, prim) >= opacity;
}

// cutout.rs's next_up: the smallest f32 above a non-negative t.
fn cutout_next_up(t: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(max(t, 0.0)) + 1u);
}

// cutout.rs's MAX_CUTOUTS.
const MAX_CUTOUTS: u32 = 64u;
