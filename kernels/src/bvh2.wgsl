// bvh2: the walk of accel's flat BVH2 (Bvh2Node, two vec4 words per node in bvh_nodes;
// TriVerts in bvh_tris), a port of accel/src/bvh2/traverse.rs: near child first, both
// children of a node tested together, a stack as deep as the tree (walk_stack; accel bounds
// the depth), the dilated slab test of slab.wgsl.
//
// Every layout module exports the same walk interface, which accel.wgsl (closest and any
// hit) and the split scheme of kernels/src/gpu/raytrace.rs build on:
//   struct TravWalk; const WALK_SIZE (vec2 words of a saved walk);
//   walk_start(w, sr, tmax); walk_next_leaf(w, sr, tmax) -> (first tri, count), count 0 = done;
//   walk_used(w) -> words in use; walk_get(w, k) / walk_set(w, k, v): save and restore
//   (word 0 first: after walk_set(w, 0, v) alone, walk_used must be right).
// A leaf is a range of bvh_tris; the caller tests it and may lower tmax before the next call.
// #import scene
// #import frame
// #import slab
// #import walk_stack

// `TravWalk.node` when the next call has to pop.
const WALK_POP: u32 = 0xffffffffu;

struct Bvh2Box {
    lo: vec3<f32>,
    // Inner: index of the first of the two children; leaf: first triangle.
    link: u32,
    hi: vec3<f32>,
    // 0 for an inner node, else the leaf's triangle count.
    count: u32,
}

fn bvh2_node(i: u32) -> Bvh2Box {
    let a = bvh_nodes_get(2u * i);
    let b = bvh_nodes_get(2u * i + 1u);
    return Bvh2Box(bitcast<vec3<f32>>(a.xyz), a.w, bitcast<vec3<f32>>(b.xyz), b.w);
}

struct TravWalk {
    node: u32,
    sp: u32,
    // (node, bitcast tnear) of the far children still to visit (WALK_STACK entries; the
    // generated walk_stack module sizes it to the tree's depth, which bounds it).
    stack: WalkStack,
}

const WALK_SIZE: u32 = 1u + WALK_STACK;

fn walk_start(w: ptr<function, TravWalk>, sr: SlabRay, tmax: f32) {
    (*w).sp = 0u;
    let root = bvh2_node(0u);
    let r = box_range(sr, root.lo, root.hi, tmax);
    (*w).node = select(WALK_POP, 0u, r.x <= r.y);
}

// The next stack entry that can still hold a hit at t <= tmax, into `node`; false when none.
fn bvh2_pop(w: ptr<function, TravWalk>, tmax: f32) -> bool {
    loop {
        if (*w).sp == 0u {
            return false;
        }
        (*w).sp -= 1u;
        let e = stack_get(w, (*w).sp);
        if bitcast<f32>(e.y) <= tmax {
            (*w).node = e.x;
            return true;
        }
    }
    return false;
}

fn walk_next_leaf(w: ptr<function, TravWalk>, sr: SlabRay, tmax: f32) -> vec2<u32> {
    if (*w).node == WALK_POP && !bvh2_pop(w, tmax) {
        return vec2<u32>(0u);
    }
    var n = bvh2_node((*w).node);
    loop {
        if n.count != 0u {
            // The pop waits for the next call, which sees the tmax this leaf leaves.
            (*w).node = WALK_POP;
            return vec2<u32>(n.link, n.count);
        }
        let c = n.link;
        let na = bvh2_node(c);
        let nb = bvh2_node(c + 1u);
        let ra = box_range(sr, na.lo, na.hi, tmax);
        let rb = box_range(sr, nb.lo, nb.hi, tmax);
        let hit_a = ra.x <= ra.y;
        let hit_b = rb.x <= rb.y;
        if hit_a && hit_b {
            let a_first = ra.x <= rb.x;
            let far = select(c, c + 1u, a_first);
            let tfar = select(ra.x, rb.x, a_first);
            if (*w).sp < WALK_STACK {
                stack_set(w, (*w).sp, vec2<u32>(far, bitcast<u32>(tfar)));
                (*w).sp += 1u;
            }
            if a_first {
                (*w).node = c;
                n = na;
            } else {
                (*w).node = c + 1u;
                n = nb;
            }
            continue;
        }
        if hit_a {
            (*w).node = c;
            n = na;
            continue;
        }
        if hit_b {
            (*w).node = c + 1u;
            n = nb;
            continue;
        }
        if !bvh2_pop(w, tmax) {
            (*w).node = WALK_POP;
            return vec2<u32>(0u);
        }
        n = bvh2_node((*w).node);
    }
    return vec2<u32>(0u);
}

fn walk_used(w: ptr<function, TravWalk>) -> u32 {
    return 1u + (*w).sp;
}

fn walk_get(w: ptr<function, TravWalk>, k: u32) -> vec2<u32> {
    if k == 0u {
        return vec2<u32>((*w).node, (*w).sp);
    }
    return stack_get(w, k - 1u);
}

fn walk_set(w: ptr<function, TravWalk>, k: u32, v: vec2<u32>) {
    if k == 0u {
        (*w).node = v.x;
        (*w).sp = v.y;
    } else {
        stack_set(w, k - 1u, v);
    }
}
