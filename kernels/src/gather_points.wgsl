// Gather points from the G-buffer: record r's position, shading and geometric normals copied
// from pixel fill_pixels[r] (the CPU twin: GBuffer::gather_point, gbuffer.rs).
@group(0) @binding(0) var<storage, read> fill_position: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> fill_shading: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> fill_geo: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> fill_pixels: array<u32>;
@group(0) @binding(4) var<storage, read_write> fill_out: array<vec4<f32>>;
struct FillParams { count: u32, position_base: u32, shading_base: u32, geo_base: u32 }
@group(0) @binding(5) var<uniform> fill_params: FillParams;
@compute @workgroup_size(64)
fn gather_points_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let n = fill_params.count;
    let stride = groups.x * 64u;
    for (var r = gid.x; r < n; r += stride) {
        let px = fill_pixels[r];
        fill_out[r] = fill_position[fill_params.position_base + px];
        fill_out[n + r] = fill_shading[fill_params.shading_base + px];
        fill_out[2u * n + r] = fill_geo[fill_params.geo_base + px];
    }
}
