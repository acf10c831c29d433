// G-buffer usable bits: one bit per pixel, set where the pixel's material may hold an
// irradiance record (the CPU twin: usable_material, gbuffer.rs).
@group(0) @binding(0) var<storage, read> usable_materials_of_pixels: array<u32>;
@group(0) @binding(1) var<storage, read> usable_kinds: array<u32>;
@group(0) @binding(2) var<storage, read_write> usable_bits: array<u32>;
struct UsableParams { pixels: u32, material_base: u32, materials: u32, _p0: u32 }
@group(0) @binding(3) var<uniform> usable_params: UsableParams;
// One thread per word of 32 pixels: no atomics, and no clear before.
@compute @workgroup_size(64)
fn usable_bits_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let words = (usable_params.pixels + 31u) / 32u;
    let stride = groups.x * 64u;
    for (var w = gid.x; w < words; w += stride) {
        var bits = 0u;
        for (var k = 0u; k < 32u; k++) {
            let i = w * 32u + k;
            if (i >= usable_params.pixels) {
                break;
            }
            // NO_MATERIAL (a camera miss) is past every material.
            let m = usable_materials_of_pixels[usable_params.material_base + i];
            if (m < usable_params.materials && usable_kinds[m] != 0u) {
                bits |= 1u << k;
            }
        }
        usable_bits[w] = bits;
    }
}
