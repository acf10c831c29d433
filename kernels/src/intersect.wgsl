// intersect: hit attributes (position from barycentrics, geometric and shading normals,
// material) for every live ray (mirrors intersect.rs's surface_at).
// #import scene
// #import frame

struct Surface {
    p: vec3<f32>,
    ng: vec3<f32>,
    ns: vec3<f32>,
    material: u32,
}

fn surface_at(prim: u32, u: f32, v: f32) -> Surface {
    let tri = triangles[prim];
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

fn intersect_kernel(i: u32) {
    let p = live_item(i);
    let prim = hits_prim(p);
    if prim == MISS_PRIM {
        set_surface_material(p, NO_MATERIAL);
        return;
    }
    let b = hits_bary(p);
    let s = surface_at(prim, b.x, b.y);
    set_surface_position(p, vec4<f32>(s.p, hits_t(p)));
    set_surface_geo_normal(p, vec4<f32>(s.ng, 0.0));
    set_surface_shading_normal(p, vec4<f32>(s.ns, 0.0));
    set_surface_material(p, s.material);
}
