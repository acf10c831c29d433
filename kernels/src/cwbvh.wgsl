// cwbvh: the walk of obvhs' compressed wide BVH8 (Ylitie, Karras, Laine 2017), laid out by
// kernels/src/gpu/cwbvh.rs: a node is obvhs' 80-byte CwBvhNode as five vec4<u32> words of
// bvh_nodes; leaves are ranges of bvh_tris (in obvhs' primitive order, original prim in
// v0.w). Children are visited in the ray-octant order the builder sorted them for, from a
// stack of node groups (child base, hit bits << 24 | imask); triangle groups are handed to
// the caller as runs of consecutive triangles. Child boxes are decoded to world space and
// tested with slab.wgsl's dilated slab test (conservative: the quantised box contains the
// child, and the dilation covers the decode's rounding), so hits equal the CPU's.
// The walk interface is bvh2.wgsl's (see there).
// #import scene
// #import frame
// #import slab
// #import walk_stack

struct TravWalk {
    // (first child node, hit bits in 24..32 | imask in 0..8) of the node group in hand.
    nodes: vec2<u32>,
    // (first triangle, hit bits of the triangles still to hand out).
    tris: vec2<u32>,
    oct_inv4: u32,
    sp: u32,
    // Node groups still to visit (WALK_STACK entries: at most one per level of the tree).
    stack: WalkStack,
}

const WALK_SIZE: u32 = 3u + WALK_STACK;

fn walk_start(w: ptr<function, TravWalk>, sr: SlabRay, tmax: f32) {
    // The root is node 0, as the only member of a group at child base 0.
    (*w).nodes = vec2<u32>(0u, 0x80000000u);
    (*w).tris = vec2<u32>(0u);
    (*w).sp = 0u;
    // Byte-replicated inverse octant: the xor that turns a child's slot into its rank.
    let d = sr.inv;
    (*w).oct_inv4 = select(0x04040404u, 0u, d.x < 0.0) | select(0x02020202u, 0u, d.y < 0.0) | select(0x01010101u, 0u, d.z < 0.0);
}

fn cw_byte(word: u32, i: u32) -> u32 {
    return (word >> (8u * (i & 3u))) & 0xffu;
}

fn cw_byte8(words: vec2<u32>, i: u32) -> u32 {
    return cw_byte(select(words.x, words.y, i >= 4u), i);
}

// Hit bits of node `idx`'s children: internal children at 24 + rank, leaf children as their
// unary triangle count at their triangle offset (obvhs' CwBvhNode::intersect_ray layout).
// Returns (hit bits, child base, triangle base, imask).
fn cw_intersect(idx: u32, sr: SlabRay, tmax: f32, oct_inv4: u32) -> vec4<u32> {
    let n0 = bvh_nodes_get(5u * idx);
    let n1 = bvh_nodes_get(5u * idx + 1u);
    let qx = bvh_nodes_get(5u * idx + 2u);
    let qy = bvh_nodes_get(5u * idx + 3u);
    let qz = bvh_nodes_get(5u * idx + 4u);
    let p = bitcast<vec3<f32>>(n0.xyz);
    let ext = vec3<f32>(
        bitcast<f32>((n0.w & 0xffu) << 23u),
        bitcast<f32>(((n0.w >> 8u) & 0xffu) << 23u),
        bitcast<f32>(((n0.w >> 16u) & 0xffu) << 23u),
    );
    let imask = n0.w >> 24u;
    let oct = oct_inv4 & 0xffu;
    var hits = 0u;
    for (var i = 0u; i < 8u; i++) {
        let cm = cw_byte8(n1.zw, i);
        if cm == 0u {
            continue;
        }
        let qlo = vec3<f32>(f32(cw_byte8(qx.xy, i)), f32(cw_byte8(qy.xy, i)), f32(cw_byte8(qz.xy, i)));
        let qhi = vec3<f32>(f32(cw_byte8(qx.zw, i)), f32(cw_byte8(qy.zw, i)), f32(cw_byte8(qz.zw, i)));
        let r = box_range(sr, p + ext * qlo, p + ext * qhi, tmax);
        if r.x <= r.y {
            let inner = (cm & (cm << 1u) & 0x10u) != 0u;
            let bit_index = select(cm, cm ^ oct, inner) & 31u;
            let child_bits = (cm >> 5u) & 7u;
            hits |= child_bits << bit_index;
        }
    }
    return vec4<u32>(hits, n1.x, n1.y, imask);
}

fn walk_next_leaf(w: ptr<function, TravWalk>, sr: SlabRay, tmax: f32) -> vec2<u32> {
    loop {
        if (*w).tris.y != 0u {
            // The lowest run of consecutive triangle bits.
            let m = (*w).tris.y;
            let b = firstTrailingBit(m);
            let run = firstTrailingBit(~(m >> b));
            (*w).tris.y = m & ~(((1u << run) - 1u) << b);
            return vec2<u32>((*w).tris.x + b, run);
        }
        if ((*w).nodes.y & 0xff000000u) != 0u {
            let group = (*w).nodes;
            let child_bit = firstLeadingBit(group.y);
            (*w).nodes.y = group.y & ~(1u << child_bit);
            if ((*w).nodes.y & 0xff000000u) != 0u {
                if (*w).sp < WALK_STACK {
                    stack_set(w, (*w).sp, (*w).nodes);
                    (*w).sp += 1u;
                }
            }
            let slot = (child_bit - 24u) ^ ((*w).oct_inv4 & 0xffu);
            let rel = countOneBits(group.y & ~(0xffffffffu << slot));
            let h = cw_intersect(group.x + rel, sr, tmax, (*w).oct_inv4);
            (*w).nodes = vec2<u32>(h.y, (h.x & 0xff000000u) | h.w);
            (*w).tris = vec2<u32>(h.z, h.x & 0x00ffffffu);
            continue;
        }
        if (*w).sp == 0u {
            (*w).nodes = vec2<u32>(0u);
            return vec2<u32>(0u);
        }
        (*w).sp -= 1u;
        (*w).nodes = stack_get(w, (*w).sp);
    }
    return vec2<u32>(0u);
}

fn walk_used(w: ptr<function, TravWalk>) -> u32 {
    return 3u + (*w).sp;
}

fn walk_get(w: ptr<function, TravWalk>, k: u32) -> vec2<u32> {
    switch k {
        case 0u: {
            return vec2<u32>((*w).oct_inv4, (*w).sp);
        }
        case 1u: {
            return (*w).nodes;
        }
        case 2u: {
            return (*w).tris;
        }
        default: {
            return stack_get(w, k - 3u);
        }
    }
}

fn walk_set(w: ptr<function, TravWalk>, k: u32, v: vec2<u32>) {
    switch k {
        case 0u: {
            (*w).oct_inv4 = v.x;
            (*w).sp = v.y;
        }
        case 1u: {
            (*w).nodes = v;
        }
        case 2u: {
            (*w).tris = v;
        }
        default: {
            stack_set(w, k - 3u, v);
        }
    }
}
