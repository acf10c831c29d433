// shadow: SHADOW_RAYS light samples per live non-specular hit and their occlusion by
// any-hit rays (mirrors shadow.rs). Shadow ray k = p * SHADOW_RAYS + s.
// #import scene
// #import sampler
// #import lights
// #import offset
// #import accel
// #import accel_at
// #if ALPHA
// #import texture
// #endif

const SHADOW_TMAX_SCALE: f32 = 1.0 - 1e-4;

fn shadow_kernel(i: u32) {
    let p = live_item(i);
    let m = surface_material(p);
    var usable = m != NO_MATERIAL;
    if usable {
        usable = !bsdf_kind_is_delta(materials_get(m).kind);
    }
    let x = surface_position(p).xyz;
    let wo = -rays_dir_tmax(p).xyz;
    let n = surface_geo_normal(p).xyz;
    let n_front = select(n, -n, dot3(n, wo) < 0.0);
    // The receiver normal of light selection: the shading normal as material packs it into
    // prev_normal (shadow.rs), so the MIS pmf at the next bounce's emitter hit is this one.
    var n_sel = vec3<f32>(0.0);
    if usable {
        n_sel = selection_normal(surface_shading_normal(p).xyz);
    }
    let seed = pixel_seed(paths_pixel(p));
    let depth = paths_depth(p);
    let smp = paths_sample(p);
    var traced = 0u;
    for (var s = 0u; s < SHADOW_RAYS; s++) {
        let k = p * SHADOW_RAYS + s;
        let index = smp * SHADOW_RAYS + s;
        var occluded = 1u;
        var light = vec4<f32>(0.0);
        var origin = vec4<f32>(0.0);
        var dir = vec4<f32>(0.0);
        if usable {
            let u = sampler_get4(seed, index, light_set(depth));
            let ls = light_sample(x, n_sel, u.x, u.yz);
            // Reflection only: the light must be on wo's side of the surface.
            if ls.ok && dot3(ls.wi, n_front) > 0.0 {
                let o = offset_ray_origin_tri(x, n_front, surface_geo_normal(p).w);
                let d = ls.point - o;
                var dist = length3(d);
                var wi = d / dist;
                var tmax = dist * SHADOW_TMAX_SCALE;
                // #if ENVIRONMENT
                // The environment lies beyond everything: its ray is unbounded.
                if ls.env {
                    dist = 1.0;
                    wi = ls.wi;
                    tmax = f32_inf();
                }
                // #endif
                // #if DIRECTIONAL_LIGHTS
                // So do directional lights.
                if ls.distant {
                    dist = 1.0;
                    wi = ls.wi;
                    tmax = f32_inf();
                }
                // #endif
                if dist > 0.0 && is_finite(dist) {
                    var blocked = bvh_occluded_at(o, 0.0, wi, tmax, paths_time(p));
                    // #if ALPHA
                    // Something blocks: unless every hit cuts the ray out (cutout.rs
                    // occluded_opaque).
                    if blocked {
                        var h = bvh_closest_at(o, 0.0, wi, tmax, paths_time(p));
                        var passed = 0u;
                        while h.prim != MISS_PRIM && passed < MAX_CUTOUTS
                            && texture_passes_through(o, wi, h.prim, vec2<f32>(h.u, h.v)) {
                            h = bvh_closest_at(o, cutout_next_up(h.t), wi, tmax, paths_time(p));
                            passed += 1u;
                        }
                        blocked = h.prim != MISS_PRIM;
                    }
                    // #endif
                    occluded = select(0u, 1u, blocked);
                    traced += 1u;
                    origin = vec4<f32>(o, 0.0);
                    dir = vec4<f32>(wi, tmax);
                    light = vec4<f32>(ls.radiance, select(ls.pdf, 0.0, ls.delta));
                }
            }
        }
        set_shadow_rays_origin_tmin(k, origin);
        set_shadow_rays_dir_tmax(k, dir);
        set_shadow_rays_light(k, light);
        set_shadow_rays_occluded(k, occluded);
    }
    count_add(CNT_RAYS_TRACED, traced);
    count_add(CNT_SHADOW_RAYS_TRACED, traced);
}

fn bsdf_kind_is_delta(kind: u32) -> bool {
    return kind == MAT_MIRROR || kind == MAT_DIELECTRIC;
}
