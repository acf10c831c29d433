// The placement quadtree of placement.rs `place`, one thread per initial quad.
@group(0) @binding(0) var<storage, read> place_position: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> place_normal: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> place_usable: array<u32>;
@group(0) @binding(3) var<storage, read_write> place_chosen: array<atomic<u32>>;
struct PlaceParams {
    width: u32, height: u32, quad_size: u32, min_size: u32,
    position_threshold: f32, normal_threshold: f32, position_base: u32, normal_base: u32,
}
@group(0) @binding(4) var<uniform> place_params: PlaceParams;
fn place_usable_at(i: u32) -> bool {
    return ((place_usable[i >> 5u] >> (i & 31u)) & 1u) != 0u;
}
// Does the geometry vary enough between the quad's corners to subdivide? (placement.rs)
fn place_varies(idx: array<u32, 4>) -> bool {
    for (var k = 0u; k < 4u; k++) {
        if (!place_usable_at(idx[k])) {
            return true;
        }
    }
    for (var a = 0u; a < 4u; a++) {
        for (var b = a + 1u; b < 4u; b++) {
            let pa = place_position[place_params.position_base + idx[a]];
            let pb = place_position[place_params.position_base + idx[b]];
            let na = place_normal[place_params.normal_base + idx[a]].xyz;
            let nb = place_normal[place_params.normal_base + idx[b]].xyz;
            let fp = 0.5 * (pa.w + pb.w);
            let d = pb.xyz - pa.xyz;
            let off_plane = max(abs(dot(d, na)), abs(dot(d, nb)));
            if (off_plane > place_params.position_threshold * fp) {
                return true;
            }
            if (1.0 - dot(na, nb) > place_params.normal_threshold) {
                return true;
            }
        }
    }
    return false;
}
@compute @workgroup_size(64)
fn place_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let w = place_params.width;
    let h = place_params.height;
    let size = place_params.quad_size;
    let qw = (w + size - 1u) / size;
    let quads = qw * ((h + size - 1u) / size);
    var stack: array<vec3<u32>, 64>;
    for (var q = gid.x; q < quads; q += groups.x * 64u) {
        stack[0] = vec3<u32>((q % qw) * size, (q / qw) * size, size);
        var top = 1u;
        while (top > 0u) {
            top -= 1u;
            let e = stack[top];
            let x = e.x;
            let y = e.y;
            let s = e.z;
            let x1 = min(x + s, w - 1u);
            let y1 = min(y + s, h - 1u);
            let idx = array<u32, 4>(y * w + x, y * w + x1, y1 * w + x, y1 * w + x1);
            if (s > place_params.min_size && place_varies(idx)) {
                let half = s / 2u;
                let d = array<vec2<u32>, 4>(vec2<u32>(0u, 0u), vec2<u32>(half, 0u), vec2<u32>(0u, half), vec2<u32>(half, half));
                for (var k = 0u; k < 4u; k++) {
                    if (x + d[k].x < w && y + d[k].y < h && top < 64u) {
                        stack[top] = vec3<u32>(x + d[k].x, y + d[k].y, s - half);
                        top += 1u;
                    }
                }
                continue;
            }
            for (var k = 0u; k < 4u; k++) {
                let i = idx[k];
                if (place_usable_at(i)) {
                    atomicOr(&place_chosen[i >> 5u], 1u << (i & 31u));
                }
            }
        }
    }
}
