// offset: spawned-ray origins moved off the surface along the geometric normal (mirrors
// accel/src/offset.rs bit for bit): each coordinate moves by 256 * n[i] ULPs of itself
// (Wächter & Binder), but at least by 256 * n[i] ULPs of the point's largest coordinate
// (1/65536 * n[i] near the origin), whichever moves farther along n; offset_ray_origin_tri
// raises that floor to 32 ULPs of the hit triangle's largest vertex coordinate.

fn offset_coord(p: f32, n: f32, floor: f32) -> f32 {
    let by_float = p + floor * n;
    let of_i = i32(256.0 * n);
    let bits = bitcast<i32>(p);
    let by_ulps = bitcast<f32>(select(bits + of_i, bits - of_i, p < 0.0));
    if n >= 0.0 {
        return max(by_ulps, by_float);
    }
    return min(by_ulps, by_float);
}

fn offset_ulp(m: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(m) + 1u) - m;
}

// accel's offset_ray_origin_tri: the floor also covers 32 ULPs of the hit triangle's largest
// absolute vertex coordinate (the intersection error against that triangle scales with it).
fn offset_ray_origin_tri(p: vec3<f32>, ng: vec3<f32>, vertex_abs_max: f32) -> vec3<f32> {
    let a = abs(p);
    let m = max(a.x, max(a.y, a.z));
    var floor = 1.0 / 65536.0;
    if m >= 1.0 / 32.0 && (bitcast<u32>(m) & 0x7f800000u) != 0x7f800000u {
        floor = 256.0 * offset_ulp(m);
    }
    if vertex_abs_max >= 1.0 / 32.0 && (bitcast<u32>(vertex_abs_max) & 0x7f800000u) != 0x7f800000u {
        floor = max(floor, 32.0 * offset_ulp(vertex_abs_max));
    }
    return vec3<f32>(offset_coord(p.x, ng.x, floor), offset_coord(p.y, ng.y, floor), offset_coord(p.z, ng.z, floor));
}

fn offset_ray_origin(p: vec3<f32>, ng: vec3<f32>) -> vec3<f32> {
    return offset_ray_origin_tri(p, ng, 0.0);
}
