// lights: emissive triangles, point, spot and directional lights, picked as
// scene.light_sampler says: by power
// from one CDF, or by importance at the shading point and its normal down the light BVH
// (mirrors lights.rs and light_bvh.rs with the same arithmetic; the table is encoded from
// the CPU's LightSampler by kernels/src/gpu/upload.rs: records 0..num_lights are the
// lights, the BVH's interior nodes follow, scene.light_root is the root).
// With ENVIRONMENT (the library's flag for a scene whose environment emits) the environment
// is picked first with probability scene.env_pmf, the other lights in the rest (lights.rs).
// SPOT_LIGHTS and DIRECTIONAL_LIGHTS (set for a scene with such lights) compile their code
// in; with bvh the directional lights, which the BVH does not hold, are picked apart with
// probability scene.directional_pmf.
// #import scene
// #import frame
// #if ENVIRONMENT
// #import environment
// #endif
// #if TEXTURES
// #import texture
// #endif

// light_bvh.rs's ZERO_MARGIN, IMPORTANCE_MAX and ONE_MINUS_EPSILON (0x3f7fffff).
const LIGHT_ZERO_MARGIN: f32 = 1e-5;
const LIGHT_IMPORTANCE_MAX: f32 = 1e30;
const LIGHT_ONE_MINUS_EPSILON: f32 = 0.99999994;

struct LightSample {
    ok: bool,
    wi: vec3<f32>,
    dist: f32,
    radiance: vec3<f32>,
    // Solid-angle pdf with the selection probability; 0 for a delta light.
    pdf: f32,
    point: vec3<f32>,
    delta: bool,
    // #if ENVIRONMENT
    // The environment: no point, the shadow ray is unbounded.
    env: bool,
    // #endif
    // #if DIRECTIONAL_LIGHTS
    // A directional light: no point either, the shadow ray is unbounded.
    distant: bool,
    // #endif
}

// A picked light: its record and selection probability (ok false: none can reach p).
struct LightChoice {
    ok: bool,
    light: u32,
    pmf: f32,
}

// partition_point(|c| c <= u), clamped to the last light.
fn light_select_power(u: f32) -> u32 {
    var lo = 0u;
    var hi = scene.num_lights;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        if lights_get(mid).cdf <= u {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return min(lo, scene.num_lights - 1u);
}

fn light_safe_sqrt(x: f32) -> f32 {
    return sqrt(max(x, 0.0));
}

// cos(θa − θb), 1 when θa < θb (pbrt's cosSubClamped).
fn light_cos_sub_clamped(sin_a: f32, cos_a: f32, sin_b: f32, cos_b: f32) -> f32 {
    if cos_a > cos_b {
        return 1.0;
    }
    return cos_a * cos_b + sin_a * sin_b;
}

// sin(θa − θb), 0 when θa < θb (pbrt's sinSubClamped).
fn light_sin_sub_clamped(sin_a: f32, cos_a: f32, sin_b: f32, cos_b: f32) -> f32 {
    if cos_a > cos_b {
        return 0.0;
    }
    return sin_a * cos_b - cos_a * sin_b;
}

// LightNode::importance: pbrt-v4's LightBounds::Importance(p, n), with the receiver's
// cosine bound cos(max(0, θi − θb)) where nrm is not zero (same operations as the CPU).
fn light_importance(node: GpuLight, p: vec3<f32>, nrm: vec3<f32>) -> f32 {
    let d = p - node.center;
    let d2 = dot3(d, d);
    if !(d2 >= 0.0) {
        return 0.0; // p is NaN
    }
    let r2 = node.radius * node.radius;
    let len = sqrt(d2);
    var cos_w = 1.0;
    if d2 > 0.0 {
        cos_w = clamp(dot3(node.axis, d) / len, -1.0, 1.0);
    }
    let sin_w = light_safe_sqrt(1.0 - cos_w * cos_w);
    var cos_b = -1.0;
    var sin_b = 0.0;
    if d2 > r2 {
        let sin2 = r2 / d2;
        cos_b = light_safe_sqrt(1.0 - sin2);
        sin_b = sqrt(sin2);
    }
    let sin_o = light_safe_sqrt(1.0 - node.cos_theta_o * node.cos_theta_o);
    let cos_x = light_cos_sub_clamped(sin_w, cos_w, sin_o, node.cos_theta_o);
    let sin_x = light_sin_sub_clamped(sin_w, cos_w, sin_o, node.cos_theta_o);
    let cos_p = light_cos_sub_clamped(sin_x, cos_x, sin_b, cos_b);
    if cos_p <= node.cos_theta_e - LIGHT_ZERO_MARGIN {
        return 0.0;
    }
    var importance = node.phi * max(cos_p, LIGHT_ZERO_MARGIN) / max(d2, r2);
    if any(nrm != vec3<f32>(0.0)) {
        // From inside the sphere (cos_b = −1, and at d = 0) the bound is 1.
        var cos_i = 1.0;
        if d2 > 0.0 {
            let c = abs(dot3(nrm, d) / len);
            cos_i = select(c, 1.0, c > 1.0);
        }
        let sin_i = light_safe_sqrt(1.0 - cos_i * cos_i);
        let cos_pi = light_cos_sub_clamped(sin_i, cos_i, sin_b, cos_b);
        importance *= select(LIGHT_ZERO_MARGIN, cos_pi, cos_pi > LIGHT_ZERO_MARGIN);
    }
    if importance > 0.0 {
        return min(importance, LIGHT_IMPORTANCE_MAX);
    }
    return 0.0;
}

// LightBvh::children_importance: an interior node's two children and their importance at
// p (normal nrm), the step light_select_bvh and light_bvh_pmf both take at every level.
struct LightChildren {
    nodes: vec2<u32>,
    importance: vec2<f32>,
}

fn light_children(node: u32, p: vec3<f32>, nrm: vec3<f32>) -> LightChildren {
    let c0 = lights_get(node).index;
    let c1 = lights_get(node).second;
    return LightChildren(
        vec2<u32>(c0, c1),
        vec2<f32>(light_importance(lights_get(c0), p, nrm), light_importance(lights_get(c1), p, nrm)),
    );
}

// LightBvh::select: descend choosing a child by importance, rescaling u.
fn light_select_bvh(p: vec3<f32>, nrm: vec3<f32>, u_in: f32) -> LightChoice {
    var out: LightChoice;
    out.ok = false;
    var node = scene.light_root;
    if node < scene.num_lights {
        out.ok = light_importance(lights_get(node), p, nrm) > 0.0;
        out.light = node;
        out.pmf = 1.0;
        return out;
    }
    var u = u_in;
    var pmf = 1.0;
    while node >= scene.num_lights {
        let ch = light_children(node, p, nrm);
        let c0 = ch.nodes.x;
        let c1 = ch.nodes.y;
        let i0 = ch.importance.x;
        let i1 = ch.importance.y;
        let total = i0 + i1;
        if total == 0.0 {
            return out;
        }
        let p0 = i0 / total;
        if i1 == 0.0 || (i0 > 0.0 && u < p0) {
            u = min(u / p0, LIGHT_ONE_MINUS_EPSILON);
            pmf *= p0;
            node = c0;
        } else {
            u = clamp((u - p0) / (1.0 - p0), 0.0, LIGHT_ONE_MINUS_EPSILON);
            pmf *= i1 / total;
            node = c1;
        }
    }
    out.ok = true;
    out.light = node;
    out.pmf = pmf;
    return out;
}

// LightBvh::pmf: the probability light_select_bvh picks the light with bit trail `trail`.
fn light_bvh_pmf(p: vec3<f32>, nrm: vec3<f32>, trail_in: u32) -> f32 {
    var trail = trail_in;
    var node = scene.light_root;
    var pmf = 1.0;
    while node >= scene.num_lights {
        let ch = light_children(node, p, nrm);
        let c0 = ch.nodes.x;
        let c1 = ch.nodes.y;
        let i0 = ch.importance.x;
        let i1 = ch.importance.y;
        let total = i0 + i1;
        if total == 0.0 {
            return 0.0;
        }
        let second = (trail & 1u) == 1u;
        pmf *= select(i0, i1, second) / total;
        node = select(c0, c1, second);
        trail = trail >> 1u;
    }
    return pmf;
}

// #if DIRECTIONAL_LIGHTS
// LightSampler::select with bvh: a directional light (records first_directional..num_lights),
// uniformly, with probability scene.directional_pmf, else the BVH with u rescaled.
fn light_select_bvh_directional(p: vec3<f32>, nrm: vec3<f32>, u: f32) -> LightChoice {
    let p_dir = scene.directional_pmf;
    if u < p_dir {
        let count = scene.num_lights - scene.first_directional;
        var out: LightChoice;
        out.ok = true;
        out.light = scene.first_directional + min(u32(u / p_dir * f32(count)), count - 1u);
        out.pmf = p_dir / f32(count);
        return out;
    }
    var c = light_select_bvh(p, nrm, min((u - p_dir) / (1.0 - p_dir), LIGHT_ONE_MINUS_EPSILON));
    c.pmf *= 1.0 - p_dir;
    return c;
}
// #endif

// #if SPOT_LIGHTS
// rayflow_scenes::spot_falloff: glTF's clamp(cos θ · scale + offset, 0, 1)², the step where
// inner = outer.
fn light_spot_falloff(cos_theta: f32, cos_outer: f32, cos_inner: f32) -> f32 {
    if cos_theta <= cos_outer {
        return 0.0;
    }
    if cos_theta >= cos_inner {
        return 1.0;
    }
    let scale = 1.0 / (cos_inner - cos_outer);
    let offset = -cos_outer * scale;
    let t = clamp(cos_theta * scale + offset, 0.0, 1.0);
    return t * t;
}
// #endif

// LightSampler::select (nrm: the receiver normal, zero for none; power ignores it).
fn light_select(p: vec3<f32>, nrm: vec3<f32>, u: f32) -> LightChoice {
    if scene.light_sampler == LIGHT_SAMPLER_BVH {
        // #if DIRECTIONAL_LIGHTS
        if scene.directional_pmf > 0.0 {
            return light_select_bvh_directional(p, nrm, u);
        }
        // #endif
        return light_select_bvh(p, nrm, u);
    }
    var out: LightChoice;
    out.ok = true;
    out.light = light_select_power(u);
    out.pmf = lights_get(out.light).pmf;
    return out;
}

// LightSampler::pdf_triangle_hit: the solid-angle pdf of light sampling at `origin` (normal
// `nrm` as selection saw it there) for a hit on emissive triangle `tri` at `dist` with
// cosine `cos_light` at the light.
fn light_pdf_triangle_hit(origin: vec3<f32>, nrm: vec3<f32>, tri: u32, dist: f32, cos_light: f32) -> f32 {
    let t = triangles_get(tri);
    let area = t.area;
    // light_pmf (by power) is 0 exactly for the triangles that are no light.
    if t.light_pmf == 0.0 || cos_light <= 0.0 || area <= 0.0 {
        return 0.0;
    }
    var p = t.light_pmf;
    if scene.light_sampler == LIGHT_SAMPLER_BVH {
        p = light_bvh_pmf(origin, nrm, t.light_trail);
        if p == 0.0 {
            return 0.0;
        }
        // #if DIRECTIONAL_LIGHTS
        if scene.directional_pmf > 0.0 {
            p *= 1.0 - scene.directional_pmf;
        }
        // #endif
    }
    // #if ENVIRONMENT
    p *= 1.0 - scene.env_pmf;
    // #endif
    return p * dist * dist / (cos_light * area);
}

fn light_sample(p: vec3<f32>, nrm: vec3<f32>, u_sel_in: f32, u: vec2<f32>) -> LightSample {
    var out: LightSample;
    out.ok = false;
    var u_sel = u_sel_in;
    // #if DIRECTIONAL_LIGHTS
    out.distant = false;
    // #endif
    // #if ENVIRONMENT
    out.env = false;
    if u_sel < scene.env_pmf {
        let es = env_sample(u);
        if !es.ok {
            return out;
        }
        out.ok = true;
        out.env = true;
        out.wi = es.wi;
        out.dist = 1.0;
        out.radiance = es.radiance;
        out.pdf = scene.env_pmf * es.pdf;
        out.point = p + es.wi;
        out.delta = false;
        return out;
    }
    u_sel = min((u_sel - scene.env_pmf) / (1.0 - scene.env_pmf), LIGHT_ONE_MINUS_EPSILON);
    // #endif
    if scene.num_lights == 0u {
        return out;
    }
    let choice = light_select(p, nrm, u_sel);
    if !choice.ok {
        return out;
    }
    let l = lights_get(choice.light);
    var pmf = choice.pmf;
    // #if ENVIRONMENT
    pmf *= 1.0 - scene.env_pmf;
    // #endif
    if l.kind == LIGHT_TRIANGLE {
        let tri = triangles_get(l.index);
        let a = tri.p0;
        let b = tri.p1;
        let c = tri.p2;
        let bb = uniform_triangle(u);
        let q = a * bb.x + b * bb.y + c * (1.0 - bb.x - bb.y);
        let cr = cross3(b - a, c - a);
        let area = 0.5 * length3(cr);
        let n = normalize3(cr);
        let d = q - p;
        let dist2 = dot3(d, d);
        if dist2 <= 0.0 || area <= 0.0 {
            return out;
        }
        let dist = sqrt(dist2);
        let wi = d / dist;
        let cos_l = -dot3(wi, n);
        if cos_l <= 0.0 {
            return out;
        }
        out.ok = true;
        out.wi = wi;
        out.dist = dist;
        // #if TEXTURES
        // q's barycentrics as a hit's (the weights of b and c): the emission texture there.
        out.radiance = texture_hit_emission(materials_get(tri.material), l.index, vec2<f32>(bb.y, 1.0 - bb.x - bb.y), TEXTURE_NO_FOOTPRINT);
        // #else
        out.radiance = materials_get(tri.material).ke;
        // #endif
        out.pdf = pmf * dist2 / (cos_l * area);
        out.point = q;
        out.delta = false;
        return out;
    }
    // #if DIRECTIONAL_LIGHTS
    if l.kind == LIGHT_DIRECTIONAL {
        // Beyond everything, as the environment is: the shadow ray is unbounded.
        out.ok = true;
        out.distant = true;
        out.wi = -l.axis;
        out.dist = 1.0;
        out.radiance = l.intensity / pmf;
        out.pdf = 0.0;
        out.point = p - l.axis;
        out.delta = true;
        return out;
    }
    // #endif
    // A point (or spot) light's position is its record's center.
    let d = l.center - p;
    let dist2 = dot3(d, d);
    if dist2 <= 0.0 {
        return out;
    }
    let dist = sqrt(dist2);
    out.ok = true;
    out.wi = d / dist;
    out.dist = dist;
    out.radiance = l.intensity / (dist2 * pmf);
    // #if SPOT_LIGHTS
    if l.kind == LIGHT_SPOT {
        // The cosine between the axis and the direction from the light to p.
        let falloff = light_spot_falloff(-dot3(out.wi, l.axis), l.cos_outer, l.cos_inner);
        if falloff <= 0.0 {
            out.ok = false;
            return out;
        }
        out.radiance = l.intensity * (falloff / (dist2 * pmf));
    }
    // #endif
    out.pdf = 0.0;
    out.point = l.center;
    out.delta = true;
    return out;
}
