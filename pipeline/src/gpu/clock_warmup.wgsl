// A fixed amount of arithmetic per thread, to keep every SM busy while the GPU's clocks
// come up (clock_warmup.rs). The store depends on the whole loop, so it cannot be dropped.
@group(0) @binding(0) var<storage, read> iterations: array<u32>;
@group(0) @binding(1) var<storage, read_write> sink: array<f32>;

@compute @workgroup_size(256)
fn spin(@builtin(global_invocation_id) gid: vec3<u32>) {
    var x = f32(gid.x & 1023u) * 1e-6;
    var y = 1.0;
    let n = iterations[0];
    for (var i = 0u; i < n; i = i + 1u) {
        x = fma(x, 0.999991, 1e-7);
        y = fma(y, 0.999983, x);
    }
    sink[gid.x & 1023u] = x + y;
}
