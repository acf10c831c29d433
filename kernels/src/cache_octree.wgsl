// cache_octree: the lookup walk of the multiple-reference octree (gi/src/cache/octree.rs):
// stackless, root to the leaf holding p, every node on the way lists its records.
// Imported through cache_walk by cache_lookup.wgsl.
//
// Words (kernels/src/lookups.rs): 0: the cube's origin (xyz) and side, f32 bits; 1: the
// quantisation scale (x, f32 bits); from 2, one word per OctreeNode (child_base,
// child_mask, ref_start, ref_count).

// gi/src/cache/octree.rs DEPTH.
const CACHE_OCTREE_DEPTH: u32 = 20u;
const CACHE_OCTREE_NODES: u32 = 2u;

fn cache_candidates(acc: ptr<function, CacheSum>, p: vec3<f32>, n: vec3<f32>) {
    let cube = cache_index(0u);
    let rel = p - bitcast<vec3<f32>>(cube.xyz);
    let side = bitcast<f32>(cube.w);
    if !is_finite3(rel) || min(rel.x, min(rel.y, rel.z)) < 0.0 || max_element3(rel) > side {
        return;
    }
    let scale = bitcast<f32>(cache_index(1u).x);
    let qmax = f32((1u << CACHE_OCTREE_DEPTH) - 1u);
    let q = vec3<u32>(clamp(floor(rel * scale), vec3<f32>(0.0), vec3<f32>(qmax)));
    var node = 0u;
    var level = 0u;
    loop {
        let w = cache_index(CACHE_OCTREE_NODES + node);
        let mask = w.y;
        for (var k = 0u; k < w.w; k++) {
            cache_visit(acc, cache_item(w.z + k), p, n);
        }
        if mask == 0u || level == CACHE_OCTREE_DEPTH {
            return;
        }
        level += 1u;
        let sh = CACHE_OCTREE_DEPTH - level;
        let oct = ((q.x >> sh) & 1u) | (((q.y >> sh) & 1u) << 1u) | (((q.z >> sh) & 1u) << 2u);
        if (mask & (1u << oct)) == 0u {
            return;
        }
        node = w.x + countOneBits(mask & ((1u << oct) - 1u));
    }
}
