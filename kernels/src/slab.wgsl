// slab: what every GPU accel layout shares: the hit record, the tie rule, and the
// conservative NaN-safe ray/box slab test (Ize 2013) with accel's box dilation (a port of
// accel/src/bvh2/traverse.rs), so that a box containing a hit point is never missed.
// #import scene
// #import frame

// 1 + 2*gamma_3 rounded up: 1 + 4 * f32::EPSILON.
const SLAB_TFAR_SCALE: f32 = 1.000000476837158203125;

struct Hit {
    t: f32,
    prim: u32,
    u: f32,
    v: f32,
}

// SSE semantics: a < b ? a : b and a > b ? a : b (a NaN operand yields the second one).
fn min_sse(a: f32, b: f32) -> f32 {
    return select(b, a, a < b);
}

fn max_sse(a: f32, b: f32) -> f32 {
    return select(b, a, a > b);
}

struct SlabRay {
    lo: vec3<f32>,
    hi: vec3<f32>,
    inv: vec3<f32>,
    tmin: f32,
}

fn slab_ray(o: vec3<f32>, d: vec3<f32>, tmin: f32) -> SlabRay {
    // -0 -> +0 so that a zero component gives +inf.
    let dz = select(d, vec3<f32>(0.0), d == vec3<f32>(0.0));
    let inv = vec3<f32>(rcp_rn(dz.x), rcp_rn(dz.y), rcp_rn(dz.z));
    let ao = abs(o);
    let m = max(ao.x, max(ao.y, ao.z)) + scene.scene_abs_max;
    let delta = vec3<f32>(m * (16.0 * F32_EPSILON));
    return SlabRay(o + delta, o - delta, inv, tmin);
}

// (tnear, tfar) of a box; it is hit iff tnear <= tfar.
fn box_range(sr: SlabRay, bmin: vec3<f32>, bmax: vec3<f32>, tmax: f32) -> vec2<f32> {
    let t0 = (bmin - sr.lo) * sr.inv;
    let t1 = (bmax - sr.hi) * sr.inv;
    let nx = max_sse(min_sse(t1.x, t0.x), sr.tmin);
    let ny = max_sse(min_sse(t1.y, t0.y), sr.tmin);
    let nz = max_sse(min_sse(t1.z, t0.z), sr.tmin);
    let fx = min_sse(max_sse(t0.x, t1.x) * SLAB_TFAR_SCALE, tmax);
    let fy = min_sse(max_sse(t0.y, t1.y) * SLAB_TFAR_SCALE, tmax);
    let fz = min_sse(max_sse(t0.z, t1.z) * SLAB_TFAR_SCALE, tmax);
    return vec2<f32>(max_sse(max_sse(nx, ny), nz), min_sse(min_sse(fx, fy), fz));
}

// The tie rule of every backend: equal t, the smallest original prim wins.
fn hit_is_better(t: f32, prim: u32, best_t: f32, best_prim: u32) -> bool {
    return t < best_t || (t == best_t && prim < best_prim);
}
