// cache_hashgrid: the lookup walk of the multi-level hash grid (gi/src/cache/hashgrid.rs):
// one probe sequence per occupied level. Imported through cache_walk by cache_lookup.wgsl.
//
// Words (kernels/src/lookups.rs): 0: the grid's origin (xyz, f32 bits) and its number of
// occupied levels L; 1: the table size − 1 (x); 2 .. 2 + L: (level, bits of its scale, 0,
// 0) per occupied level; then two words per HashSlot, (key) and (start, count, 0, 0).

// gi/src/cache/hashgrid.rs EMPTY.
const CACHE_EMPTY_SLOT: u32 = 0xffffffffu;

// hashgrid.rs hash_cell.
fn cache_hash_cell(c: vec3<i32>, level: u32) -> u32 {
    var h = (bitcast<u32>(c.x) * 0x8da6b343u) ^ (bitcast<u32>(c.y) * 0xd8163841u)
        ^ (bitcast<u32>(c.z) * 0xcb1ab31fu) ^ (level * 0x165667b1u);
    h ^= h >> 16u;
    h *= 0x7feb352du;
    h ^= h >> 15u;
    return h;
}

fn cache_candidates(acc: ptr<function, CacheSum>, p: vec3<f32>, n: vec3<f32>) {
    if !is_finite3(p) {
        return;
    }
    let head = cache_index(0u);
    let rel = p - bitcast<vec3<f32>>(head.xyz);
    let num_levels = head.w;
    let slot_mask = cache_index(1u).x;
    let slots = 2u + num_levels;
    for (var k = 0u; k < num_levels; k++) {
        let lv = cache_index(2u + k);
        let level = lv.x;
        let c = vec3<i32>(floor(rel * bitcast<f32>(lv.y)));
        let key = vec4<u32>(bitcast<vec3<u32>>(c), level);
        var h = cache_hash_cell(c, level) & slot_mask;
        loop {
            let w1 = cache_index(slots + 2u * h + 1u);
            if w1.y == CACHE_EMPTY_SLOT {
                break;
            }
            if all(cache_index(slots + 2u * h) == key) {
                for (var j = 0u; j < w1.y; j++) {
                    cache_visit(acc, cache_item(w1.x + j), p, n);
                }
                break;
            }
            h = (h + 1u) & slot_mask;
        }
    }
}
