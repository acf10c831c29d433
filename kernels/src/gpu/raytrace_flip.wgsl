// The ray-set tracer's flip kernels (kernels/src/gpu/raytrace.rs), one thread each, run
// between the split scheme's traverse and intersect dispatches: after traverse, the
// intersect list's dispatch; after intersect, the next traverse queue (out side becomes in
// side) and its dispatch. Both zero the persistent-atomic work counter. Counter words as
// raytrace.wgsl's C_*; `shape`: the tracing kernels' workgroup size and the most workgroups
// a dispatch takes.

@group(0) @binding(0) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(1) var<storage, read_write> indirect: array<u32>;
@group(0) @binding(2) var<uniform> shape: vec4<u32>;

fn groups(n: u32) -> u32 {
    return min((n + shape.x - 1u) / shape.x, shape.y);
}

@compute @workgroup_size(1)
fn to_isect() {
    indirect[3] = groups(atomicLoad(&counters[2]));
    indirect[4] = 1u;
    indirect[5] = 1u;
    atomicStore(&counters[4], 0u);
}

@compute @workgroup_size(1)
fn to_trav() {
    let n = atomicLoad(&counters[1]);
    atomicStore(&counters[0], n);
    atomicStore(&counters[1], 0u);
    atomicStore(&counters[2], 0u);
    atomicStore(&counters[3], 1u - atomicLoad(&counters[3]));
    atomicStore(&counters[4], 0u);
    indirect[0] = groups(n);
    indirect[1] = 1u;
    indirect[2] = 1u;
}
