// accel_at: the accel contract with a ray time, for a scene without instances: the time
// changes nothing (the flat accel of accel.wgsl; kernels/src/motion.rs on the CPU). A scene
// with instances composes two_level.wgsl under this module's name instead (gpu/mod.rs
// library_for_scene), which defines the same three functions over the two-level structure.
// #import accel
// #import pose

fn bvh_closest_at(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax: f32, time: f32) -> Hit {
    return bvh_closest(o, tmin, d, tmax);
}

fn bvh_occluded_at(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax: f32, time: f32) -> bool {
    return bvh_occluded(o, tmin, d, tmax);
}

fn prim_motion(prim: u32, time: f32) -> PrimMotion {
    let id = Pose(vec3<f32>(0.0), vec4<f32>(0.0, 0.0, 0.0, 1.0), vec3<f32>(1.0));
    return PrimMotion(false, id, id);
}
