// accel: the one GPU accel contract the stages call, `bvh_closest` and `bvh_occluded`,
// built on the walk interface of whichever layout module the generated `bvh_layout`
// imports (bvh2, bvh2_stackless, cwbvh; see bvh2.wgsl): the while-while loop of Aila &
// Laine 2009, walk to the next leaf, test its triangles with the watertight test, lower
// tmax, repeat. Ties: the smallest original prim (slab.wgsl's hit_is_better).
// #import scene
// #import frame
// #import triangle
// #import slab
// #import bvh_layout

// The triangles of a leaf against the ray; updates `best` and returns the new tmax, or
// -1 when `any_hit` and one was hit.
fn test_leaf(pre: RayPre, leaf: vec2<u32>, tmin: f32, tmax_in: f32, any_hit: bool, best: ptr<function, Hit>) -> f32 {
    var tmax = tmax_in;
    let end = leaf.x + leaf.y;
    for (var k = leaf.x; k < end; k++) {
        let tri = bvh_tris_get(k);
        let h = intersect_triangle(pre, tri.v0.xyz, tri.v1.xyz, tri.v2.xyz, tmin, tmax);
        if h.hit {
            let prim = bitcast<u32>(tri.v0.w);
            if hit_is_better(h.t, prim, (*best).t, (*best).prim) {
                *best = Hit(h.t, prim, h.u, h.v);
                tmax = h.t;
            }
            if any_hit {
                return -1.0;
            }
        }
    }
    return tmax;
}

// Closest hit (any_hit = false) or the first hit found (any_hit = true: prim != MISS_PRIM
// means occluded) with t in [tmin, tmax].
fn accel_trace(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax_in: f32, any_hit: bool) -> Hit {
    var best = Hit(f32_inf(), MISS_PRIM, 0.0, 0.0);
    let pre = ray_precomp(o, d);
    if !pre.valid {
        return best;
    }
    let sr = slab_ray(o, d, tmin);
    var tmax = tmax_in;
    var w: TravWalk;
    walk_start(&w, sr, tmax);
    loop {
        let leaf = walk_next_leaf(&w, sr, tmax);
        if leaf.y == 0u {
            break;
        }
        tmax = test_leaf(pre, leaf, tmin, tmax, any_hit, &best);
        if tmax < 0.0 {
            break;
        }
    }
    return best;
}

fn bvh_closest(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax: f32) -> Hit {
    return accel_trace(o, tmin, d, tmax, false);
}

fn bvh_occluded(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax: f32) -> bool {
    return accel_trace(o, tmin, d, tmax, true).prim != MISS_PRIM;
}
