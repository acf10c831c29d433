// slab: what every GPU accel layout shares: the hit record, the tie rule, and the
// conservative ray/box slab test (Ize 2013) with a box dilation (accel/src/bvh2/traverse.rs
// is the CPU's), so that a box containing a hit point is never missed. One fma per plane
// from per-ray terms, and min/max on operands that are never NaN.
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

// The box dilation in units of F32_EPSILON: accel's 16, plus 8 for the FMA form's roundings
// (see slab_ray).
const SLAB_DILATION: f32 = 24.0;
// 2^40: the largest |1/d_i| the box test uses, relative to 1 / max|d| (see slab_ray).
const SLAB_INV_CAP: f32 = 1099511627776.0;

struct SlabRay {
    // The origin shifted by +delta (for the min planes) and -delta (for the max planes),
    // and 1 / d with +inf for a zero component: the kd-tree walk's split test.
    lo: vec3<f32>,
    hi: vec3<f32>,
    inv: vec3<f32>,
    // The box test's terms: a min plane b is crossed at fma(b, rinv, nlo), a max plane at
    // fma(b, rinv, nhi); finite, so the test needs no NaN handling.
    rinv: vec3<f32>,
    nlo: vec3<f32>,
    nhi: vec3<f32>,
    tmin: f32,
}

fn finite_mask(v: vec3<f32>) -> vec3<bool> {
    return (bitcast<vec3<u32>>(v) & vec3<u32>(0x7f800000u)) != vec3<u32>(0x7f800000u);
}

// The per-ray terms of the box test. The box is dilated by delta = 24 eps * (max|o| +
// max|scene|) on every side (the origin o' shifted by -/+delta for the min/max planes):
// accel's 16 eps covers what the watertight test reports (accel/src/bvh2/traverse.rs). The
// FMA form rounds where the subtraction b - o' did not: -(o' * r), the fma, a second fma
// where the plane is decoded inside it (cwbvh.wgsl), and the products of a driver whose fma
// is not fused; in position along the axis that is at most 7u * (max|o| + max|scene|) in
// all (u = eps / 2), under the other 8 eps.
// A component below max|d| * 2^-40 (a zero one included) takes +/-2^40 / max|d| as its
// 1 / d_i (its own sign, + for zero). For a hit point p in a box, with m = max|o| +
// max|scene|, the ray has moved under 2^-40 * 2m along that axis on its way to p, far under
// delta, so the shifted origins lie inside the dilated slab and the capped interval spans at
// least +/-delta * 2^40 / max|d|, far beyond p's t <= 2m / max|d|: the axis still never
// culls a box holding a hit, and needs no infinity (a plane at b = o' gives 0, not NaN). An
// axis whose terms overflow (an origin beyond about 2^87 * max|d|) gets rinv = 0,
// nlo = -inf, nhi = +inf: it never culls.
fn slab_ray(o: vec3<f32>, d: vec3<f32>, tmin: f32) -> SlabRay {
    // -0 -> +0 so that a zero component gives +inf.
    let dz = select(d, vec3<f32>(0.0), d == vec3<f32>(0.0));
    let inv = vec3<f32>(rcp_rn(dz.x), rcp_rn(dz.y), rcp_rn(dz.z));
    let ao = abs(o);
    let m = max(ao.x, max(ao.y, ao.z)) + scene.scene_abs_max;
    let delta = vec3<f32>(m * (SLAB_DILATION * F32_EPSILON));
    let lo = o + delta;
    let hi = o - delta;
    let ad = abs(d);
    let cap = SLAB_INV_CAP / max(ad.x, max(ad.y, ad.z));
    let capped = select(vec3<f32>(cap), vec3<f32>(-cap), d < vec3<f32>(0.0));
    let rinv0 = select(capped, inv, abs(inv) <= vec3<f32>(cap));
    let nlo0 = -(lo * rinv0);
    let nhi0 = -(hi * rinv0);
    let ok = finite_mask(rinv0) & finite_mask(nlo0) & finite_mask(nhi0);
    let pinf = vec3<f32>(f32_inf());
    return SlabRay(
        lo,
        hi,
        inv,
        select(vec3<f32>(0.0), rinv0, ok),
        select(-pinf, nlo0, ok),
        select(pinf, nhi0, ok),
        tmin,
    );
}

// (tnear, tfar) of a box; it is hit iff tnear <= tfar. Every term is finite or an infinity
// of a never-culling axis, so plain min and max hold (no NaN reaches them).
fn box_range(sr: SlabRay, bmin: vec3<f32>, bmax: vec3<f32>, tmax: f32) -> vec2<f32> {
    let t0 = fma(bmin, sr.rinv, sr.nlo);
    let t1 = fma(bmax, sr.rinv, sr.nhi);
    let tn = min(t0, t1);
    let tf = max(t0, t1);
    let near = max(max(tn.x, tn.y), max(tn.z, sr.tmin));
    let far = min(min(tf.x, tf.y), tf.z) * SLAB_TFAR_SCALE;
    return vec2<f32>(near, min(far, tmax));
}

// The tie rule of every backend: equal t, the smallest original prim wins.
fn hit_is_better(t: f32, prim: u32, best_t: f32, best_prim: u32) -> bool {
    return t < best_t || (t == best_t && prim < best_prim);
}
