// raytrace: the kernels of the GPU ray-set tracer (kernels/src/gpu/raytrace.rs). They
// call the accel contract the stages call (accel.wgsl and the layout's walk), nothing else:
// `fused` runs accel_trace per ray; `split` runs the walk until it has handed out up to
// LEAF_K leaves (trav_one), then tests them and lowers tmax (isect_one, accel.wgsl's
// test_leaf), and sends the rays whose walk is unfinished back to traverse. The generated
// header (raytrace.rs) sets ANY_HIT, LEAF_K and the entry point of the distribution.
// #import scene
// #import frame
// #import triangle
// #import slab
// #import accel

struct TraceParams {
    // First ray of the chunk the split kernels work on, and the chunk's length.
    ray_base: u32,
    ray_count: u32,
    // Queue capacity (= chunk length), words of one side.
    chunk: u32,
    _pad: u32,
}

@group(0) @binding(0) var<storage, read> rays: array<vec4<f32>>;
// (t, prim, u, v) per ray; prim != MISS_PRIM is "occluded" for any-hit rays.
@group(0) @binding(1) var<storage, read_write> hits: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(3) var<uniform> params: TraceParams;
// Split only: saved walks (WALK_SIZE words per chunk ray), leaf lists (LEAF_K per chunk
// ray), queues (traverse in/out sides, then the intersect list).
@group(0) @binding(4) var<storage, read_write> walks: array<vec2<u32>>;
@group(0) @binding(5) var<storage, read_write> leaf_lists: array<vec2<u32>>;
@group(0) @binding(6) var<storage, read_write> queues: array<u32>;

// Counter words (raytrace.rs's C_*).
const C_TRAV_IN: u32 = 0u;
const C_TRAV_OUT: u32 = 1u;
const C_ISECT: u32 = 2u;
const C_PARITY: u32 = 3u;
const C_WORK: u32 = 4u;
// Queue items: chunk-local ray id in the low 24 bits.
const ID_MASK: u32 = 0x00ffffffu;
const FRESH_BIT: u32 = 0x80000000u;

fn pack_hit(h: Hit) -> vec4<u32> {
    return vec4<u32>(bitcast<u32>(h.t), h.prim, bitcast<u32>(h.u), bitcast<u32>(h.v));
}

fn unpack_hit(w: vec4<u32>) -> Hit {
    return Hit(bitcast<f32>(w.x), w.y, bitcast<f32>(w.z), bitcast<f32>(w.w));
}

// ---- fused ----
fn rays_len() -> u32 {
    return params.ray_count;
}

fn fused_one(i: u32) {
    let o = rays[2u * i];
    let d = rays[2u * i + 1u];
    hits[i] = pack_hit(accel_trace(o.xyz, o.w, d.xyz, d.w, ANY_HIT));
}

// ---- split ----
fn trav_len() -> u32 {
    return atomicLoad(&counters[C_TRAV_IN]);
}

fn isect_len() -> u32 {
    return atomicLoad(&counters[C_ISECT]);
}

fn trav_one(i: u32) {
    let parity = atomicLoad(&counters[C_PARITY]);
    let item = queues[parity * params.chunk + i];
    let id = item & ID_MASK;
    let g = params.ray_base + id;
    let o = rays[2u * g];
    let d = rays[2u * g + 1u];
    let sr = slab_ray(o.xyz, d.xyz, o.w);
    var w: TravWalk;
    var tmax = d.w;
    let base = id * WALK_SIZE;
    if (item & FRESH_BIT) != 0u {
        hits[g] = pack_hit(Hit(f32_inf(), MISS_PRIM, 0.0, 0.0));
        if !ray_precomp(o.xyz, d.xyz).valid {
            return;
        }
        walk_start(&w, sr, tmax);
    } else {
        let h = hits[g];
        if h.y != MISS_PRIM {
            tmax = bitcast<f32>(h.x);
        }
        walk_set(&w, 0u, walks[base]);
        let used = walk_used(&w);
        for (var k = 1u; k < used; k++) {
            walk_set(&w, k, walks[base + k]);
        }
    }
    var n = 0u;
    var done = false;
    loop {
        if n >= LEAF_K {
            break;
        }
        let leaf = walk_next_leaf(&w, sr, tmax);
        if leaf.y == 0u {
            done = true;
            break;
        }
        leaf_lists[id * LEAF_K + n] = leaf;
        n += 1u;
    }
    if !done {
        let used = walk_used(&w);
        for (var k = 0u; k < used; k++) {
            walks[base + k] = walk_get(&w, k);
        }
    }
    if n > 0u {
        let k = atomicAdd(&counters[C_ISECT], 1u);
        queues[2u * params.chunk + k] = id | ((n - 1u) << 24u) | select(0u, FRESH_BIT, done);
    }
}

fn isect_one(i: u32) {
    let item = queues[2u * params.chunk + i];
    let id = item & ID_MASK;
    let n = ((item >> 24u) & 63u) + 1u;
    var finished = (item & FRESH_BIT) != 0u;
    let g = params.ray_base + id;
    let o = rays[2u * g];
    let d = rays[2u * g + 1u];
    let pre = ray_precomp(o.xyz, d.xyz);
    var best = unpack_hit(hits[g]);
    var tmax = select(d.w, best.t, best.prim != MISS_PRIM);
    for (var j = 0u; j < n; j++) {
        tmax = test_leaf(pre, leaf_lists[id * LEAF_K + j], o.w, tmax, ANY_HIT, &best);
        if tmax < 0.0 {
            finished = true;
            break;
        }
    }
    hits[g] = pack_hit(best);
    if !finished {
        let parity = atomicLoad(&counters[C_PARITY]);
        let k = atomicAdd(&counters[C_TRAV_OUT], 1u);
        queues[(1u - parity) * params.chunk + k] = id;
    }
}
