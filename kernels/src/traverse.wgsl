// traverse: closest hit through the GPU accel layout (accel.wgsl) with the watertight
// triangle test, for every live ray (mirrors traverse.rs). `fused`: the whole walk and its
// triangle tests in one go. `split` (flag SPLIT): the walk hands out up to LEAF_K leaves
// into the ray's leaf list and is saved (walks.words) for the next round; requeue_kernel
// sends the rays intersect left unresolved back into the live queue, marked CONTINUE.
// #import accel
// #import accel_at
// #if ALPHA
// #import texture
// #endif

// slots::split::CONTINUE (live items) and WALK_DONE (trav.leaf_count).
const CONTINUE: u32 = 0x80000000u;
const WALK_DONE: u32 = 0x80000000u;

// #if REQUEUE
fn requeue_kernel(i: u32) {
    live_push(trav_pending_item(i) | CONTINUE);
}
// #else
// #if !SPLIT
fn traverse_kernel(i: u32) {
    let p = live_item(i);
    let o = rays_origin_tmin(p);
    let d = rays_dir_tmax(p);
    // At the path's shutter time (accel_at: a flat accel ignores it).
    // #if ALPHA
    // Trace on past hits that cut the ray out (cutout.rs closest_opaque).
    var h = bvh_closest_at(o.xyz, o.w, d.xyz, d.w, paths_time(p));
    var passed = 0u;
    while h.prim != MISS_PRIM && passed < MAX_CUTOUTS
        && texture_passes_through(o.xyz, d.xyz, h.prim, vec2<f32>(h.u, h.v)) {
        h = bvh_closest_at(o.xyz, cutout_next_up(h.t), d.xyz, d.w, paths_time(p));
        passed += 1u;
    }
    // #else
    let h = bvh_closest_at(o.xyz, o.w, d.xyz, d.w, paths_time(p));
    // #endif
    set_hits_t(p, h.t);
    set_hits_prim(p, h.prim);
    set_hits_bary(p, vec2<f32>(h.u, h.v));
    count_add(CNT_RAYS_TRACED, 1u);
}
// #else
// #import two_level_layout
// The split scheme saves and resumes a flat accel's walk; a scene with instances (its
// two-level walk, two_level.wgsl, runs whole) takes traversal.scheme = "fused".
const_assert TL_TOP_NODES == 0u;

fn traverse_split_kernel(i: u32) {
    let item = live_item(i);
    let p = item & ~CONTINUE;
    let o = rays_origin_tmin(p);
    let d = rays_dir_tmax(p);
    let sr = slab_ray(o.xyz, d.xyz, o.w);
    var w: TravWalk;
    var tmax = d.w;
    let base = p * 2u * WALK_SIZE;
    if (item & CONTINUE) == 0u {
        // A new ray: no hit yet (as accel_trace starts), and a walk from the root.
        set_hits_t(p, f32_inf());
        set_hits_prim(p, MISS_PRIM);
        set_hits_bary(p, vec2<f32>(0.0));
        count_add(CNT_RAYS_TRACED, 1u);
        if !ray_precomp(o.xyz, d.xyz).valid {
            set_trav_leaf_count(p, WALK_DONE);
            leaf_queue_push(p);
            return;
        }
        walk_start(&w, sr, tmax);
    } else {
        if hits_prim(p) != MISS_PRIM {
            tmax = hits_t(p);
        }
        walk_set(&w, 0u, vec2<u32>(walks_words(base), walks_words(base + 1u)));
        let used = walk_used(&w);
        for (var k = 1u; k < used; k++) {
            walk_set(&w, k, vec2<u32>(walks_words(base + 2u * k), walks_words(base + 2u * k + 1u)));
        }
    }
    let lbase = p * 2u * LEAF_K;
    var n = 0u;
    var done = false;
    loop {
        if n >= LEAF_K {
            break;
        }
        let leaf = walk_next_leaf(&w, sr, tmax);
        if leaf.y == 0u {
            done = true;
            break;
        }
        set_leaves_words(lbase + 2u * n, leaf.x);
        set_leaves_words(lbase + 2u * n + 1u, leaf.y);
        n += 1u;
    }
    if !done {
        let used = walk_used(&w);
        for (var k = 0u; k < used; k++) {
            let v = walk_get(&w, k);
            set_walks_words(base + 2u * k, v.x);
            set_walks_words(base + 2u * k + 1u, v.y);
        }
    }
    set_trav_leaf_count(p, n | select(0u, WALK_DONE, done));
    leaf_queue_push(p);
}
// #endif
// #endif
