// gbuffer: each pixel's first hit for the irradiance cache (mirrors gbuffer.rs): position and
// the pixel's world footprint (w = t · 2 tan(fov_y / 2) / height), geometric and shading
// normals turned to face the camera, material; NO_MATERIAL where the camera ray missed.
// #import scene
// #import frame

fn gbuffer_kernel(i: u32) {
    let px = paths_pixel(i);
    let m = surface_material(i);
    if hits_prim(i) == MISS_PRIM || m == NO_MATERIAL {
        set_gbuffer_material(px, NO_MATERIAL);
        set_gbuffer_position(px, vec4<f32>(0.0));
        return;
    }
    let c = scene.camera;
    // World size of a pixel per unit distance along the ray; div_rn: the CPU's rounding.
    let angular = div_rn(2.0 * c.tan_half_y, f32(c.height));
    let wo = -rays_dir_tmax(i).xyz;
    var g = surface_geo_normal(i).xyz;
    var s = surface_shading_normal(i).xyz;
    if dot3(g, wo) < 0.0 {
        g = -g;
    }
    if dot3(s, wo) < 0.0 {
        s = -s;
    }
    set_gbuffer_position(px, vec4<f32>(surface_position(i).xyz, hits_t(i) * angular));
    set_gbuffer_shading_normal(px, vec4<f32>(s, 0.0));
    set_gbuffer_geo_normal(px, vec4<f32>(g, surface_geo_normal(i).w));
    set_gbuffer_material(px, m);
}
