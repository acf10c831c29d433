// bvh2: closest-hit and any-hit traversal of accel's flat BVH2 (Bvh2Node / TriVerts), a
// port of accel/src/bvh2/traverse.rs: near child first, a stack of MAX_DEPTH entries,
// both children of a node tested together, the conservative NaN-safe slab test (Ize 2013)
// with the same box dilation, and the same tie policy (equal t: smallest prim).
// #import scene
// #import frame
// #import triangle
// #import bvh_layout

const BVH_MAX_DEPTH: u32 = 64u;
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

fn hit_is_better(t: f32, prim: u32, best_t: f32, best_prim: u32) -> bool {
    return t < best_t || (t == best_t && prim < best_prim);
}

// Closest hit (any_hit = false) or the first hit found (any_hit = true: prim != MISS_PRIM
// means occluded) with t in [tmin, tmax].
fn bvh_trace(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax_in: f32, any_hit: bool) -> Hit {
    var best = Hit(f32_inf(), MISS_PRIM, 0.0, 0.0);
    let pre = ray_precomp(o, d);
    if !pre.valid {
        return best;
    }
    let sr = slab_ray(o, d, tmin);
    var tmax = tmax_in;
    var node = bvh_nodes[0];
    let root = box_range(sr, node.min, node.max, tmax);
    if !(root.x <= root.y) {
        return best;
    }
    var stack_node: array<u32, BVH_MAX_DEPTH>;
    var stack_t: array<f32, BVH_MAX_DEPTH>;
    var sp = 0u;
    loop {
        if node.count != 0u {
            let first = node.left_or_first;
            let end = first + node.count;
            for (var k = first; k < end; k++) {
                let tri = bvh_tris[k];
                let h = intersect_triangle(pre, tri.v0.xyz, tri.v1.xyz, tri.v2.xyz, tmin, tmax);
                if h.hit {
                    let prim = bitcast<u32>(tri.v0.w);
                    if any_hit {
                        return Hit(h.t, prim, h.u, h.v);
                    }
                    if hit_is_better(h.t, prim, best.t, best.prim) {
                        best = Hit(h.t, prim, h.u, h.v);
                        tmax = h.t;
                    }
                }
            }
        } else {
            let c = node.left_or_first;
            let na = bvh_nodes[c];
            let nb = bvh_nodes[c + 1u];
            let ra = box_range(sr, na.min, na.max, tmax);
            let rb = box_range(sr, nb.min, nb.max, tmax);
            let hit_a = ra.x <= ra.y;
            let hit_b = rb.x <= rb.y;
            if hit_a && hit_b {
                var far = c + 1u;
                var tfar = rb.x;
                node = na;
                if !(ra.x <= rb.x) {
                    far = c;
                    tfar = ra.x;
                    node = nb;
                }
                if sp < BVH_MAX_DEPTH {
                    stack_node[sp] = far;
                    stack_t[sp] = tfar;
                    sp += 1u;
                }
                continue;
            }
            if hit_a {
                node = na;
                continue;
            }
            if hit_b {
                node = nb;
                continue;
            }
        }
        // Pop the next entry that can still hold a hit at t <= tmax.
        var found = false;
        loop {
            if sp == 0u {
                break;
            }
            sp -= 1u;
            if stack_t[sp] <= tmax {
                node = bvh_nodes[stack_node[sp]];
                found = true;
                break;
            }
        }
        if !found {
            break;
        }
    }
    return best;
}

const THREAD_END: u32 = 0xffffffffu;
const THREAD_INNER: u32 = 0xffffffffu;

// The stackless layout (kernels/src/gpu/threaded.rs): depth-first nodes with escape indices
// in left_or_first; count is THREAD_INNER or a leaf piece (first << 5 | (n - 1)). Same hits.
fn bvh_trace_stackless(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax_in: f32, any_hit: bool) -> Hit {
    var best = Hit(f32_inf(), MISS_PRIM, 0.0, 0.0);
    let pre = ray_precomp(o, d);
    if !pre.valid {
        return best;
    }
    let sr = slab_ray(o, d, tmin);
    var tmax = tmax_in;
    var i = 0u;
    loop {
        if i == THREAD_END {
            break;
        }
        let node = bvh_nodes[i];
        let r = box_range(sr, node.min, node.max, tmax);
        if r.x <= r.y {
            if node.count == THREAD_INNER {
                i += 1u;
                continue;
            }
            let first = node.count >> 5u;
            let end = first + (node.count & 31u) + 1u;
            for (var k = first; k < end; k++) {
                let tri = bvh_tris[k];
                let h = intersect_triangle(pre, tri.v0.xyz, tri.v1.xyz, tri.v2.xyz, tmin, tmax);
                if h.hit {
                    let prim = bitcast<u32>(tri.v0.w);
                    if any_hit {
                        return Hit(h.t, prim, h.u, h.v);
                    }
                    if hit_is_better(h.t, prim, best.t, best.prim) {
                        best = Hit(h.t, prim, h.u, h.v);
                        tmax = h.t;
                    }
                }
            }
        }
        i = node.left_or_first;
    }
    return best;
}

fn bvh_closest(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax: f32) -> Hit {
    if BVH_STACKLESS {
        return bvh_trace_stackless(o, tmin, d, tmax, false);
    }
    return bvh_trace(o, tmin, d, tmax, false);
}

fn bvh_occluded(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax: f32) -> bool {
    if BVH_STACKLESS {
        return bvh_trace_stackless(o, tmin, d, tmax, true).prim != MISS_PRIM;
    }
    return bvh_trace(o, tmin, d, tmax, true).prim != MISS_PRIM;
}
