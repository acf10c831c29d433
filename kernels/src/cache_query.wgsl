// Batch cache queries outside the render graph (cache_lookup.wgsl at given points), for
// the tests and the lookup-cost measurement; the CPU twin is IrradianceCache::lookup.
@group(0) @binding(0) var<storage, read> cache_queries_in: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> cache_results: array<vec4<f32>>;
struct QueryCount { n: u32, repeats: u32, _p0: u32, _p1: u32 }
@group(0) @binding(2) var<uniform> query_count: QueryCount;
// #import cache_lookup
@compute @workgroup_size(64)
fn cache_query_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let stride = groups.x * 64u;
    for (var i = gid.x; i < query_count.n; i += stride) {
        let p = cache_queries_in[2u * i].xyz;
        let n = cache_queries_in[2u * i + 1u].xyz;
        let r = cache_lookup(p, n);
        cache_results[i] = vec4<f32>(r.irradiance, bitcast<f32>(r.records));
    }
}
