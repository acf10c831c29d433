// cwbvh: the walk of obvhs' compressed wide BVH8 (Ylitie, Karras, Laine 2017), laid out by
// kernels/src/gpu/cwbvh.rs: a node is obvhs' 80-byte CwBvhNode as five vec4<u32> words of
// bvh_nodes; leaves are ranges of bvh_tris (in obvhs' primitive order, original prim in
// v0.w). Children are visited in the ray-octant order the builder sorted them for, from a
// stack of node groups (child base, hit bits << 24 | imask); triangle groups are handed to
// the caller as runs of consecutive triangles. A node's eight child boxes are tested at once,
// four per vector, in the quantised frame: slab.wgsl's dilated test with the box decode
// folded into its fma (conservative: the quantised box contains the child, and the dilation
// covers the roundings), so hits equal the CPU's.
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

const CW_BYTE_SHIFTS: vec4<u32> = vec4<u32>(0u, 8u, 16u, 24u);

// The four bytes of a word, as integers.
fn cw_bytes(word: u32) -> vec4<u32> {
    return (vec4<u32>(word) >> CW_BYTE_SHIFTS) & vec4<u32>(0xffu);
}

fn cw_bytes_f(word: u32) -> vec4<f32> {
    return vec4<f32>(cw_bytes(word));
}

// Hit bits of four children (half h of the node: children 4h..4h+3): internal children at
// 24 + rank, leaf children as their unary triangle count at their triangle offset (obvhs'
// CwBvhNode::intersect_ray layout); an empty slot (meta 0) gives none.
fn cw_half_bits(metas: u32, hit: vec4<bool>, oct: u32) -> u32 {
    let cm = cw_bytes(metas);
    let inner = (cm & (cm << vec4<u32>(1u)) & vec4<u32>(0x10u)) != vec4<u32>(0u);
    let bit_index = select(cm, cm ^ vec4<u32>(oct), inner) & vec4<u32>(31u);
    let child_bits = (cm >> vec4<u32>(5u)) & vec4<u32>(7u);
    let b = select(vec4<u32>(0u), child_bits << bit_index, hit);
    return (b.x | b.y) | (b.z | b.w);
}

// Hits of four children's quantised boxes: per axis the near plane's bytes `qn` and the far
// plane's `qf` (chosen by the sign of the ray's rinv), t = fma(q, s, offset) with s = ext *
// rinv and the offset = fma(p, rinv, nlo or nhi): slab.wgsl's box test with the box decoded
// inside the fma (p + ext * q is never rounded on its own; the dilation covers the two
// roundings, see slab_ray).
fn cw_half_hits(qn: vec3<u32>, qf: vec3<u32>, s: vec3<f32>, off_near: vec3<f32>, off_far: vec3<f32>, tmin: f32, tmax: f32) -> vec4<bool> {
    let nx = fma(cw_bytes_f(qn.x), vec4<f32>(s.x), vec4<f32>(off_near.x));
    let ny = fma(cw_bytes_f(qn.y), vec4<f32>(s.y), vec4<f32>(off_near.y));
    let nz = fma(cw_bytes_f(qn.z), vec4<f32>(s.z), vec4<f32>(off_near.z));
    let fx = fma(cw_bytes_f(qf.x), vec4<f32>(s.x), vec4<f32>(off_far.x));
    let fy = fma(cw_bytes_f(qf.y), vec4<f32>(s.y), vec4<f32>(off_far.y));
    let fz = fma(cw_bytes_f(qf.z), vec4<f32>(s.z), vec4<f32>(off_far.z));
    let near = max(max(nx, ny), max(nz, vec4<f32>(tmin)));
    let far = min(min(min(fx, fy), fz) * SLAB_TFAR_SCALE, vec4<f32>(tmax));
    return near <= far;
}

// Hit bits of node `idx`'s children (cw_half_bits), all eight tested at once.
// Returns (hit bits, child base, triangle base, imask).
fn cw_intersect(idx: u32, sr: SlabRay, tmax: f32, oct_inv4: u32) -> vec4<u32> {
    let n0 = bvh_nodes_get(5u * idx);
    let n1 = bvh_nodes_get(5u * idx + 1u);
    let qx = bvh_nodes_get(5u * idx + 2u);
    let qy = bvh_nodes_get(5u * idx + 3u);
    let qz = bvh_nodes_get(5u * idx + 4u);
    let p = bitcast<vec3<f32>>(n0.xyz);
    // The grid step 2^(e - 127) per axis from its exponent byte.
    let ext = bitcast<vec3<f32>>(((vec3<u32>(n0.w) >> vec3<u32>(0u, 8u, 16u)) & vec3<u32>(0xffu)) << vec3<u32>(23u));
    let imask = n0.w >> 24u;
    let oct = oct_inv4 & 0xffu;
    let s = ext * sr.rinv;
    let olo = fma(p, sr.rinv, sr.nlo);
    let ohi = fma(p, sr.rinv, sr.nhi);
    // A negative rinv meets the max plane first.
    let neg = sr.rinv < vec3<f32>(0.0);
    let o_near = select(olo, ohi, neg);
    let o_far = select(ohi, olo, neg);
    // Child bytes: q.xy the min planes (children 0..3, 4..7), q.zw the max planes.
    let lo_words = cw_plane_words(qx.xy, qy.xy, qz.xy);
    let hi_words = cw_plane_words(qx.zw, qy.zw, qz.zw);
    let n_a = select(lo_words[0], hi_words[0], neg);
    let f_a = select(hi_words[0], lo_words[0], neg);
    let n_b = select(lo_words[1], hi_words[1], neg);
    let f_b = select(hi_words[1], lo_words[1], neg);
    let hits = cw_half_bits(n1.z, cw_half_hits(n_a, f_a, s, o_near, o_far, sr.tmin, tmax), oct)
        | cw_half_bits(n1.w, cw_half_hits(n_b, f_b, s, o_near, o_far, sr.tmin, tmax), oct);
    return vec4<u32>(hits, n1.x, n1.y, imask);
}

// Per half of the children (0..3, 4..7), the x, y, z words of one plane kind.
fn cw_plane_words(x: vec2<u32>, y: vec2<u32>, z: vec2<u32>) -> array<vec3<u32>, 2> {
    return array<vec3<u32>, 2>(vec3<u32>(x.x, y.x, z.x), vec3<u32>(x.y, y.y, z.y));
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
