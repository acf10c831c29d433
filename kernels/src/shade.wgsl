// shade: emission at the hit (MIS-weighted against light sampling when MIS) and direct
// light from the unoccluded shadow rays when DIRECT; adds to path radiance (mirrors shade.rs).
// With HYBRID (the hybrid integrator) light samples are MIS-weighted against the
// continuation material takes after the cache lookup (kernels/src/hybrid.rs).
// #import scene
// #import frame
// #import bsdf
// #import lights
// #if TEXTURES
// #import texture
// #endif

fn power_heuristic(n_a: f32, pa: f32, n_b: f32, pb: f32) -> f32 {
    let a = n_a * pa;
    let b = n_b * pb;
    if a == 0.0 && b == 0.0 {
        return 0.0;
    }
    if !is_finite(a) && a == a {
        return 1.0;
    }
    return (a * a) / (a * a + b * b);
}

fn shade_kernel(i: u32) {
    let p = live_item(i);
    let m = surface_material(p);
    if m == NO_MATERIAL {
        // #if ENVIRONMENT
        // The ray left the scene: the environment, weighted as env_miss_weight (shade.rs).
        let dm = rays_dir_tmax(p).xyz;
        var wm = 1.0;
        let unsampled = paths_depth(p) == 0u || (paths_flags(p) & FLAG_SPECULAR) != 0u;
        if DIRECT && !unsampled {
            if MIS {
                wm = power_heuristic(1.0, paths_bsdf_pdf(p), f32(SHADOW_RAYS), scene.env_pmf * env_pdf(dm));
            } else {
                wm = 0.0;
            }
        }
        if wm != 0.0 {
            let r = paths_radiance(p);
            set_paths_radiance(p, r + vec4<f32>(paths_throughput(p).xyz * env_eval(dm) * wm, 0.0));
        }
        // #endif
        return;
    }
    // #if TEXTURES
    let lod = texture_hit_lod(hits_prim(p), hits_t(p), rays_dir_tmax(p).xyz, paths_depth(p));
    let mat = texture_hit_bsdf(materials_get(m), hits_prim(p), hits_bary(p), lod);
    // #else
    let mat = materials_get(m);
    // #endif
    let d = rays_dir_tmax(p).xyz;
    let wo = -d;
    let n_geo = surface_geo_normal(p).xyz;
    var l = vec3<f32>(0.0);
    // Emission, front face only.
    if mat.emissive != 0u {
        let cos_l = -dot3(d, n_geo);
        if cos_l > 0.0 {
            let specular = (paths_flags(p) & FLAG_SPECULAR) != 0u;
            var w = 1.0;
            if MIS && !(paths_depth(p) == 0u || specular) {
                // The selection pmf at the vertex the ray left (bvh: it depends on it and
                // on its normal, as the shadow kernel selected there).
                let origin = rays_origin_tmin(p).xyz;
                let n_from = unpack_normal(paths_prev_normal(p));
                let pl = light_pdf_triangle_hit(origin, n_from, hits_prim(p), hits_t(p), cos_l);
                w = power_heuristic(1.0, paths_bsdf_pdf(p), f32(SHADOW_RAYS), pl);
            }
            // #if TEXTURES
            l += texture_hit_emission(mat, hits_prim(p), hits_bary(p), lod) * w;
            // #else
            l += mat.ke * w;
            // #endif
        }
    }
    // #if DIRECT
    if !bsdf_is_delta(mat) {
        var n_sh = surface_shading_normal(p).xyz;
        if dot3(n_sh, wo) < 0.0 {
            n_sh = -n_sh;
        }
        let fr = frame_new(n_sh);
        let wo_l = to_local(fr, wo);
        var cont = CONT_FULL;
        // #if HYBRID
        cont = hybrid_continuation(mat, cache_queries_miss(p) == 0u);
        // #endif
        for (var s = 0u; s < SHADOW_RAYS; s++) {
            let k = p * SHADOW_RAYS + s;
            if shadow_rays_occluded(k) != 0u {
                continue;
            }
            let wi = shadow_rays_dir_tmax(k).xyz;
            let wi_l = to_local(fr, wi);
            let f = bsdf_eval(mat, wo_l, wi_l);
            if all(f == vec3<f32>(0.0)) {
                continue;
            }
            let sl = shadow_rays_light(k);
            let le = sl.xyz;
            let pl = sl.w;
            var c: vec3<f32>;
            if pl == 0.0 {
                // Delta light: radiance already holds I / (d^2 * selection pmf).
                c = f * le * wi_l.z;
            } else {
                var w = 1.0;
                // #if HYBRID
                // `Full` keeps path's expression (a hybrid render whose lookups all miss is
                // path's, bit for bit); `End`: no strategy competes; `GlossyLobe`: only
                // the glossy lobe's part is weighted, against glossy-only sampling.
                if MIS && cont == CONT_END {
                    c = f * le * (wi_l.z / pl);
                } else if MIS && cont == CONT_GLOSSY_LOBE {
                    let wg = power_heuristic(
                        f32(SHADOW_RAYS),
                        pl,
                        1.0,
                        bsdf_glossy_lobe_pdf(mat, wo_l, wi_l),
                    );
                    let fw = bsdf_eval_diffuse_lobe(mat, wo_l, wi_l)
                        + bsdf_eval_glossy_lobe(mat, wo_l, wi_l) * wg;
                    c = fw * le * (wi_l.z / pl);
                } else {
                    if MIS {
                        w = power_heuristic(f32(SHADOW_RAYS), pl, 1.0, bsdf_pdf(mat, wo_l, wi_l));
                    }
                    c = f * le * (wi_l.z * w / pl);
                }
                // #else
                if MIS {
                    w = power_heuristic(f32(SHADOW_RAYS), pl, 1.0, bsdf_pdf(mat, wo_l, wi_l));
                }
                c = f * le * (wi_l.z * w / pl);
                // #endif
            }
            l += c / f32(SHADOW_RAYS);
        }
    }
    // #endif
    if any(l != vec3<f32>(0.0)) {
        let r = paths_radiance(p);
        set_paths_radiance(p, r + vec4<f32>(paths_throughput(p).xyz * l, 0.0));
    }
}
