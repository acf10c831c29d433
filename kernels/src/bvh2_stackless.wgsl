// bvh2_stackless: the walk of the stackless BVH2 layout (kernels/src/gpu/threaded.rs):
// depth-first nodes with escape indices, no stack. Node words as bvh2.wgsl's, with
// `link` the escape index and `count` THREAD_INNER or a leaf piece (first << 5 | (n - 1)).
// The walk interface is bvh2.wgsl's (see there); same hits, fixed left-first order.
// #import scene
// #import frame
// #import slab

const THREAD_END: u32 = 0xffffffffu;
const THREAD_INNER: u32 = 0xffffffffu;

struct TravWalk {
    node: u32,
}

const WALK_SIZE: u32 = 1u;

fn walk_start(w: ptr<function, TravWalk>, sr: SlabRay, tmax: f32) {
    (*w).node = 0u;
}

fn walk_next_leaf(w: ptr<function, TravWalk>, sr: SlabRay, tmax: f32) -> vec2<u32> {
    var i = (*w).node;
    loop {
        if i == THREAD_END {
            break;
        }
        let a = bvh_nodes_get(2u * i);
        let b = bvh_nodes_get(2u * i + 1u);
        let r = box_range(sr, bitcast<vec3<f32>>(a.xyz), bitcast<vec3<f32>>(b.xyz), tmax);
        if r.x <= r.y {
            if b.w == THREAD_INNER {
                i += 1u;
                continue;
            }
            (*w).node = a.w;
            return vec2<u32>(b.w >> 5u, (b.w & 31u) + 1u);
        }
        i = a.w;
    }
    (*w).node = THREAD_END;
    return vec2<u32>(0u);
}

fn walk_used(w: ptr<function, TravWalk>) -> u32 {
    return 1u;
}

fn walk_get(w: ptr<function, TravWalk>, k: u32) -> vec2<u32> {
    return vec2<u32>((*w).node, 0u);
}

fn walk_set(w: ptr<function, TravWalk>, k: u32, v: vec2<u32>) {
    (*w).node = v.x;
}
