// offset: spawned-ray origins moved off the surface along the geometric normal in integer
// ULPs (Wächter & Binder; mirrors accel/src/offset.rs bit for bit).

fn offset_coord(p: f32, n: f32) -> f32 {
    if abs(p) < 1.0 / 32.0 {
        return p + (1.0 / 65536.0) * n;
    }
    let of_i = i32(256.0 * n);
    let bits = bitcast<i32>(p);
    let moved = select(bits + of_i, bits - of_i, p < 0.0);
    return bitcast<f32>(moved);
}

fn offset_ray_origin(p: vec3<f32>, ng: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(offset_coord(p.x, ng.x), offset_coord(p.y, ng.y), offset_coord(p.z, ng.z));
}
