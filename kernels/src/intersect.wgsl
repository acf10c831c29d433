// intersect: hit attributes (position from barycentrics, geometric and shading normals,
// material) for every resolved ray (mirrors intersect.rs's surface_at). `split` (flag
// SPLIT): first the watertight tests over the ray's leaf list (accel.wgsl's test_leaf);
// rays whose walk has ended are resolved and pushed to the live queue, the others go to
// trav_pending for another traverse round.
// #import scene
// #import frame
// #import accel_at
// #if TEXTURES
// #import texture
// #endif

struct Surface {
    p: vec3<f32>,
    ng: vec3<f32>,
    ns: vec3<f32>,
    material: u32,
}

fn surface_at(prim: u32, u: f32, v: f32) -> Surface {
    let tri = triangles_get(prim);
    let w = 1.0 - u - v;
    let p = tri.p0 * w + tri.p1 * u + tri.p2 * v;
    let ng = normalize_or_zero3(cross3(tri.p1 - tri.p0, tri.p2 - tri.p0));
    var ns = ng;
    if scene.has_normals != 0u {
        let n = normalize_or_zero3(tri.n0 * w + tri.n1 * u + tri.n2 * v);
        if any(n != vec3<f32>(0.0)) {
            ns = n;
        }
    }
    return Surface(p, ng, ns, tri.material);
}

// intersect.rs's tri_scale: the largest absolute vertex coordinate of the triangle (the
// flattened table's, shutter open), kept in geo_normal.w for the spawned rays' offset.
fn tri_scale(prim: u32) -> f32 {
    let tri = triangles_get(prim);
    let m = max(max(abs(tri.p0), abs(tri.p1)), abs(tri.p2));
    return max(max(m.x, m.y), m.z);
}

// The surface record of ray p's hit.
fn resolve_surface(p: u32) {
    let prim = hits_prim(p);
    if prim == MISS_PRIM {
        set_surface_material(p, NO_MATERIAL);
        return;
    }
    let b = hits_bary(p);
    var s = surface_at(prim, b.x, b.y);
    // A moving instance's triangle at the path's time (accel_at's prim_motion; the
    // flattened tables hold it at shutter open).
    let m = prim_motion(prim, paths_time(p));
    if m.moved {
        s.p = motion_point(m, s.p);
        s.ng = motion_normal(m, s.ng);
        s.ns = motion_normal(m, s.ns);
    }
    // #if TEXTURES
    s.ns = texture_normal_mapped(materials_get(s.material), prim, b, s.ns);
    // #endif
    set_surface_position(p, vec4<f32>(s.p, hits_t(p)));
    set_surface_geo_normal(p, vec4<f32>(s.ng, tri_scale(prim)));
    set_surface_shading_normal(p, vec4<f32>(s.ns, 0.0));
    set_surface_material(p, s.material);
}

// #if !SPLIT
fn intersect_kernel(i: u32) {
    resolve_surface(live_item(i));
}
// #else
// #import accel
// slots::split::WALK_DONE.
const WALK_DONE: u32 = 0x80000000u;

fn intersect_split_kernel(i: u32) {
    let p = leaf_queue_item(i);
    let lc = trav_leaf_count(p);
    let n = lc & 0xffffu;
    if n > 0u {
        let o = rays_origin_tmin(p);
        let d = rays_dir_tmax(p);
        let pre = ray_precomp(o.xyz, d.xyz);
        let b = hits_bary(p);
        var best = Hit(hits_t(p), hits_prim(p), b.x, b.y);
        var tmax = select(d.w, best.t, best.prim != MISS_PRIM);
        let lbase = p * 2u * LEAF_K;
        for (var j = 0u; j < n; j++) {
            let leaf = vec2<u32>(leaves_words(lbase + 2u * j), leaves_words(lbase + 2u * j + 1u));
            tmax = test_leaf(pre, leaf, o.w, tmax, false, &best);
        }
        set_hits_t(p, best.t);
        set_hits_prim(p, best.prim);
        set_hits_bary(p, vec2<f32>(best.u, best.v));
    }
    if (lc & WALK_DONE) == 0u {
        trav_pending_push(p);
        return;
    }
    resolve_surface(p);
    live_push(p);
}
// #endif
