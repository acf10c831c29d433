// material: sample the BSDF at each live hit, update throughput, Russian roulette, write the
// next bounce's ray, and append survivors to the next live queue (mirrors material.rs).
// With HYBRID the path continues as the cache lookup's miss flag says (hybrid_continuation).
// #import scene
// #import frame
// #import sampler
// #import bsdf
// #import offset
// #if TEXTURES
// #import texture
// #endif

fn end_path(p: u32) {
    set_paths_flags(p, paths_flags(p) | FLAG_DONE);
}

fn material_kernel(i: u32) {
    let p = live_item(i);
    let m = surface_material(p);
    let d = paths_depth(p);
    if m == NO_MATERIAL || d + 1u > MAX_DEPTH {
        end_path(p);
        return;
    }
    // #if TEXTURES
    let lod = texture_hit_lod(hits_prim(p), surface_position(p).w, rays_dir_tmax(p).xyz, d);
    let bsdf = texture_hit_bsdf(materials_get(m), hits_prim(p), hits_bary(p), lod);
    // #else
    let bsdf = materials_get(m);
    // #endif
    let wo = -rays_dir_tmax(p).xyz;
    let x = surface_position(p).xyz;
    let n_geo = surface_geo_normal(p).xyz;
    var n_sh = surface_shading_normal(p).xyz;
    // Two-sided reflection: shade on wo's side; dielectrics keep the outward normal.
    if bsdf.kind == MAT_DIELECTRIC {
        if dot3(n_sh, n_geo) < 0.0 {
            n_sh = -n_sh;
        }
    } else if dot3(n_sh, wo) < 0.0 {
        n_sh = -n_sh;
    }
    let fr = frame_new(n_sh);
    let seed = pixel_seed(paths_pixel(p));
    let s = paths_sample(p);
    let u = sampler_get4(seed, s, bsdf_set(d));
    // #if HYBRID
    // The hybrid continuation after the cache lookup (kernels/src/hybrid.rs).
    let cont = hybrid_continuation(bsdf, cache_queries_miss(p) == 0u);
    var bs: BsdfSample;
    if cont == CONT_FULL {
        bs = bsdf_sample(bsdf, to_local(fr, wo), u.x, u.yz);
    } else if cont == CONT_GLOSSY_LOBE {
        bs = bsdf_sample_glossy_lobe(bsdf, to_local(fr, wo), u.yz);
    } else {
        bs.ok = false;
    }
    // #else
    let bs = bsdf_sample(bsdf, to_local(fr, wo), u.x, u.yz);
    // #endif
    if !bs.ok {
        end_path(p);
        return;
    }
    let wi = normalize3(to_world(fr, bs.wi));
    var t = paths_throughput(p).xyz * bs.weight;
    // η² of this bounce's refraction (1 for a reflection) before the roulette; survival on
    // throughput × eta_scale, capped at 0.95 (material.rs survival_probability).
    let es = paths_eta_scale(p) * (bs.eta * bs.eta);
    if RR && d + 1u >= RR_START_DEPTH {
        let q = min(max_element3(t) * es, 0.95);
        if u.w >= q {
            end_path(p);
            return;
        }
        t = t / q;
    }
    if !is_finite3(t) || all(t == vec3<f32>(0.0)) {
        end_path(p);
        return;
    }
    // Leave the surface on the side the new direction goes.
    let n_off = select(n_geo, -n_geo, dot3(wi, n_geo) < 0.0);
    let o = offset_ray_origin_tri(x, n_off, surface_geo_normal(p).w);
    set_rays_origin_tmin(p, vec4<f32>(o, 0.0));
    set_rays_dir_tmax(p, vec4<f32>(wi, f32_inf()));
    set_paths_throughput(p, vec4<f32>(t, 0.0));
    set_paths_eta_scale(p, es);
    set_paths_depth(p, d + 1u);
    set_paths_flags(p, select(0u, FLAG_SPECULAR, bs.delta));
    set_paths_bsdf_pdf(p, bs.pdf);
    // The shading normal as the shadow kernel's light selection saw it (material.rs).
    set_paths_prev_normal(p, pack_normal(surface_shading_normal(p).xyz));
    live_push(p);
}
