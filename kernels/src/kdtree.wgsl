// kdtree: the walk of accel's SAH kd-tree (accel/src/kdtree), a port of
// accel/src/kdtree/traverse.rs: front-to-back descent, the child the ray enters first
// first, the other deferred on a stack as deep as the tree (the builder bounds the depth by
// 8 + 1.3 log2 N), each cell's [tnear, tfar] computed conservatively from the dilated
// split planes exactly as on the CPU, deferred cells skipped once their tnear passes tmax.
// A hit beyond the current cell never ends the walk: the caller lowers tmax and the walk
// goes on until no deferred cell can hold a nearer hit.
//
// Layout (kernels/src/gpu/kdtree.rs): bvh_nodes[0] = (root min bits, node count),
// bvh_nodes[1] = (root max bits, depth); from bvh_nodes[2] two 8-byte KdNodes per vec4
// (node i at word 2 + i/2, .xy for even i, .zw for odd). A node is (a, b): b & 3 = split
// axis with a = split bits and b >> 2 = the above child (the below child is i + 1), or
// b & 3 = 3 for a leaf with a = its first triangle in bvh_tris and b >> 2 its count;
// bvh_tris holds every leaf's triangles in leaf order (a triangle once per leaf).
//
// The walk interface of bvh2.wgsl. A saved walk is word 0 = (node, sp), word 1 =
// (tnear, tfar) bits, then two stack slots per deferred cell: (node, tnear), (tfar, 0).
// Saving the whole stack (rather than restarting from the root at the last leaf's exit
// distance, kd-restart) keeps the split scheme exact: with dilated, overlapping cell
// intervals the leaves' exit distances are not monotone along the ray, so a restart could
// skip a sliver cell.
// #import scene
// #import frame
// #import slab
// #import walk_stack

// `TravWalk.node` when the next call has to pop.
const KD_POP: u32 = 0xffffffffu;

struct TravWalk {
    node: u32,
    sp: u32,
    tn: f32,
    tf: f32,
    // Deferred cells, two slots each (WALK_STACK = 2 x the tree's depth).
    stack: WalkStack,
}

const WALK_SIZE: u32 = 2u + WALK_STACK;

// Component k of v (selects: naga's SPIR-V backend mishandles a dynamic vector index here).
fn kd_axis(v: vec3<f32>, k: u32) -> f32 {
    return select(select(v.x, v.y, k == 1u), v.z, k == 2u);
}

fn kd_node(i: u32) -> vec2<u32> {
    let w = bvh_nodes_get(2u + (i >> 1u));
    return select(w.xy, w.zw, (i & 1u) == 1u);
}

fn walk_start(w: ptr<function, TravWalk>, sr: SlabRay, tmax: f32) {
    (*w).sp = 0u;
    let w0 = bvh_nodes_get(0);
    let w1 = bvh_nodes_get(1);
    let lo = bitcast<vec3<f32>>(w0.xyz);
    let hi = bitcast<vec3<f32>>(w1.xyz);
    let r = box_range(sr, lo, hi, tmax);
    (*w).tn = r.x;
    (*w).tf = r.y;
    (*w).node = select(KD_POP, 0u, r.x <= r.y);
}

// The next deferred cell whose tnear <= tmax, into the walk; false when none.
fn kd_pop(w: ptr<function, TravWalk>, tmax: f32) -> bool {
    loop {
        if (*w).sp < 2u {
            (*w).sp = 0u;
            return false;
        }
        (*w).sp -= 2u;
        let a = stack_get(w, (*w).sp);
        let tn = bitcast<f32>(a.y);
        if tn <= tmax {
            (*w).node = a.x;
            (*w).tn = tn;
            (*w).tf = bitcast<f32>(stack_get(w, (*w).sp + 1u).x);
            return true;
        }
    }
    return false;
}

fn walk_next_leaf(w: ptr<function, TravWalk>, sr: SlabRay, tmax: f32) -> vec2<u32> {
    if (*w).node == KD_POP && !kd_pop(w, tmax) {
        return vec2<u32>(0u);
    }
    loop {
        let node = (*w).node;
        let n = kd_node(node);
        let flags = n.y & 3u;
        if flags == 3u {
            // The pop waits for the next call, which sees the tmax this leaf leaves.
            (*w).node = KD_POP;
            let count = n.y >> 2u;
            if count != 0u {
                return vec2<u32>(n.x, count);
            }
            if !kd_pop(w, tmax) {
                return vec2<u32>(0u);
            }
            continue;
        }
        let s = bitcast<f32>(n.x);
        let inv = kd_axis(sr.inv, flags);
        // Bounds of the dilated half-spaces below (x <= s + delta) and above (x >= s - delta).
        let tb = (s - kd_axis(sr.hi, flags)) * inv;
        let ta = (s - kd_axis(sr.lo, flags)) * inv;
        let below = node + 1u;
        let above = n.y >> 2u;
        let pos = inv > 0.0;
        let first = select(above, below, pos);
        let second = select(below, above, pos);
        let first_far = min_sse(select(ta, tb, pos) * SLAB_TFAR_SCALE, (*w).tf);
        let second_near = max_sse(select(tb, ta, pos), (*w).tn);
        let first_ok = (*w).tn <= first_far;
        let second_ok = second_near <= (*w).tf && second_near <= tmax;
        if first_ok {
            if second_ok && (*w).sp + 2u <= WALK_STACK {
                stack_set(w, (*w).sp, vec2<u32>(second, bitcast<u32>(second_near)));
                stack_set(w, (*w).sp + 1u, vec2<u32>(bitcast<u32>((*w).tf), 0u));
                (*w).sp += 2u;
            }
            (*w).node = first;
            (*w).tf = first_far;
            continue;
        }
        if second_ok {
            (*w).node = second;
            (*w).tn = second_near;
            continue;
        }
        if !kd_pop(w, tmax) {
            (*w).node = KD_POP;
            return vec2<u32>(0u);
        }
    }
    return vec2<u32>(0u);
}

fn walk_used(w: ptr<function, TravWalk>) -> u32 {
    return 2u + (*w).sp;
}

fn walk_get(w: ptr<function, TravWalk>, k: u32) -> vec2<u32> {
    if k == 0u {
        return vec2<u32>((*w).node, (*w).sp);
    }
    if k == 1u {
        return vec2<u32>(bitcast<u32>((*w).tn), bitcast<u32>((*w).tf));
    }
    return stack_get(w, k - 2u);
}

fn walk_set(w: ptr<function, TravWalk>, k: u32, v: vec2<u32>) {
    if k == 0u {
        (*w).node = v.x;
        (*w).sp = v.y;
    } else if k == 1u {
        (*w).tn = bitcast<f32>(v.x);
        (*w).tf = bitcast<f32>(v.y);
    } else {
        stack_set(w, k - 2u, v);
    }
}
