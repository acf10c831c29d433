// cache_brute: the lookup walk of LookupKind::Brute (gi/src/cache/index.rs): every record
// is a candidate. No words of its own. Imported through cache_walk by cache_lookup.wgsl.

fn cache_candidates(acc: ptr<function, CacheSum>, p: vec3<f32>, n: vec3<f32>) {
    for (var i = 0u; i < cache.num_records; i++) {
        cache_visit(acc, i, p, n);
    }
}
