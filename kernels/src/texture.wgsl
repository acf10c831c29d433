// texture: a textured material's diffuse albedo at a hit (mirrors texture.rs). Compiled in
// only where the library sets TEXTURES (a scene with a textured material). The words follow
// the accel's (and an environment map's) in bvh_nodes: from scene.tex_base one header per
// texture (width, height, wrap u | wrap v << 4, first texel word), each texel one word of
// RGBA f32 bits (row-major, row 0 at v = 0); from scene.uv_base two words per triangle,
// (uv0, uv1) and (uv2, 0, 0).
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

fn texture_texel(h: vec4<u32>, x: i32, y: i32) -> vec4<f32> {
    let xi = texture_wrap(x, h.x, h.z & 15u);
    let yi = texture_wrap(y, h.y, h.z >> 4u);
    return bitcast<vec4<f32>>(bvh_nodes_get(h.w + yi * h.x + xi));
}

// sample_bilinear: texel centres at (i + 1/2) / size.
fn texture_sample(t: u32, uv: vec2<f32>) -> vec4<f32> {
    let h = bvh_nodes_get(scene.tex_base + t);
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

// hit_uv: the triangle's texture coordinates at barycentrics (u, v).
fn texture_hit_uv(prim: u32, bary: vec2<f32>) -> vec2<f32> {
    let w0 = bitcast<vec4<f32>>(bvh_nodes_get(scene.uv_base + 2u * prim));
    let w1 = bitcast<vec4<f32>>(bvh_nodes_get(scene.uv_base + 2u * prim + 1u));
    return w0.xy * (1.0 - bary.x - bary.y) + w0.zw * bary.x + w1.xy * bary.y;
}

// hit_kd: kd times the material's texture (kd_texture = texture index + 1; 0: none).
fn texture_hit_kd(m: GpuMaterial, prim: u32, bary: vec2<f32>) -> vec3<f32> {
    if m.kd_texture == 0u {
        return m.kd;
    }
    return m.kd * texture_sample(m.kd_texture - 1u, texture_hit_uv(prim, bary)).xyz;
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
    let dp1 = tri.p1 - tri.p0;
    let dp2 = tri.p2 - tri.p0;
    let duv1 = w0.zw - w0.xy;
    let duv2 = w1.xy - w0.xy;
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
    let texel = texture_sample(m.normal_texture - 1u, texture_hit_uv(prim, bary));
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
