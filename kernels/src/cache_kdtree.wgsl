// cache_kdtree: the lookup walk of the kd-tree over records (gi/src/cache/kdtree.rs):
// every child whose sphere bounds hold p. Imported through cache_walk by cache_lookup.wgsl.
//
// Words (kernels/src/lookups.rs): two per KdNode, (lo bits, a) and (hi bits, b); a leaf
// has CACHE_KD_LEAF set in b, its count in the other bits and its first item in a; an
// inner node's children are nodes a and b.

// gi/src/cache/kdtree.rs MAX_DEPTH and LEAF.
const CACHE_KD_STACK: u32 = 49u;
const CACHE_KD_LEAF: u32 = 0x80000000u;

fn cache_candidates(acc: ptr<function, CacheSum>, p: vec3<f32>, n: vec3<f32>) {
    var stack: array<u32, CACHE_KD_STACK>;
    var sp = 1u;
    stack[0] = 0u;
    while sp > 0u {
        sp -= 1u;
        let k = stack[sp];
        let w0 = cache_index(2u * k);
        let w1 = cache_index(2u * k + 1u);
        let lo = bitcast<vec3<f32>>(w0.xyz);
        let hi = bitcast<vec3<f32>>(w1.xyz);
        if !(all(p >= lo) && all(p <= hi)) {
            continue;
        }
        if (w1.w & CACHE_KD_LEAF) != 0u {
            let count = w1.w & ~CACHE_KD_LEAF;
            for (var j = 0u; j < count; j++) {
                cache_visit(acc, cache_item(w0.w + j), p, n);
            }
        } else if sp + 2u <= CACHE_KD_STACK {
            stack[sp] = w0.w;
            stack[sp + 1u] = w1.w;
            sp += 2u;
        }
    }
}
