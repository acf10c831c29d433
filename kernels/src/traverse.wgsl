// traverse (fused scheme): closest hit through the GPU accel layout (accel.wgsl) with the
// watertight triangle test, for every live ray (mirrors traverse.rs).
// #import accel

fn traverse_kernel(i: u32) {
    let p = live_item(i);
    let o = rays_origin_tmin(p);
    let d = rays_dir_tmax(p);
    let h = bvh_closest(o.xyz, o.w, d.xyz, d.w);
    set_hits_t(p, h.t);
    set_hits_prim(p, h.prim);
    set_hits_bary(p, vec2<f32>(h.u, h.v));
    count_add(CNT_RAYS_TRACED, 1u);
}
