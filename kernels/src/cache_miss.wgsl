// The cache build's miss lookups over the G-buffer in place: a usable pixel no record
// covers sets its bit (the CPU twin: cache_build::cpu::cpu_misses).
@group(0) @binding(0) var<storage, read> miss_positions: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> miss_normals: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> miss_usable: array<u32>;
@group(0) @binding(3) var<storage, read_write> miss_bits: array<atomic<u32>>;
struct MissParams { pixels: u32, position_base: u32, normal_base: u32, _p0: u32 }
@group(0) @binding(4) var<uniform> miss_params: MissParams;
// #import cache_lookup
@compute @workgroup_size(64)
fn cache_miss_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let stride = groups.x * 64u;
    for (var i = gid.x; i < miss_params.pixels; i += stride) {
        let bit = 1u << (i & 31u);
        if ((miss_usable[i >> 5u] & bit) == 0u) {
            continue;
        }
        let p = miss_positions[miss_params.position_base + i].xyz;
        let n = miss_normals[miss_params.normal_base + i].xyz;
        if (cache_lookup(p, n).records == 0u) {
            atomicOr(&miss_bits[i >> 5u], bit);
        }
    }
}
