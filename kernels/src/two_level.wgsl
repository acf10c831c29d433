// two_level: the GPU walk of accel's two-level structure (accel/src/two_level/; tables in
// gpu/two_level.rs), composed as module `accel_at` for a scene with instances. Everything
// lives in bvh_nodes words (no new binding: lavapipe crashes on one, see gpu/upload.rs):
//   [0, 2*TL_TOP_NODES): the top BVH over swept instance bounds (TopNode = lo, index, hi,
//     count: a leaf has count 1 and index its instance, an inner node index its left child);
//   TL_INSTANCES: GpuInstance records, 7 words each (open/close poses, shutter, the mesh
//     BVH2's root node, the instance's first flattened prim);
//   TL_MOVING_AT: TL_MOVING (first prim, end prim, instance) of the moving instances, by
//     first prim, for the hit attributes at a time (prim_motion);
//   then every mesh's BVH2 nodes with links rebased to these words, and its triangles
//   rebased in bvh_tris (v0.w = the mesh-local prim).
// The walk mirrors TwoLevel::trace: top level near child first, the ray into the instance's
// space at its time (pose.wgsl), a near-first BVH2 walk of the mesh, the flattened prim
// first_prim + local prim with the tie rule of slab.wgsl.
// #import scene
// #import frame
// #import triangle
// #import slab
// #import pose
// #import two_level_layout

struct GpuInstance {
    open_translate: vec3<f32>,
    root: u32,
    open_rotate: vec4<f32>,
    open_scale: vec3<f32>,
    first_prim: u32,
    close_translate: vec3<f32>,
    moving: u32,
    close_rotate: vec4<f32>,
    close_scale: vec3<f32>,
    _pad0: u32,
    shutter: vec2<f32>,
    _pad1: vec2<u32>,
}

const TL_INSTANCE_WORDS: u32 = 7u;

fn tl_instance(k: u32) -> GpuInstance {
    let b = TL_INSTANCES + TL_INSTANCE_WORDS * k;
    let w0 = bvh_nodes_get(b);
    let w1 = bvh_nodes_get(b + 1u);
    let w2 = bvh_nodes_get(b + 2u);
    let w3 = bvh_nodes_get(b + 3u);
    let w4 = bvh_nodes_get(b + 4u);
    let w5 = bvh_nodes_get(b + 5u);
    let w6 = bvh_nodes_get(b + 6u);
    return GpuInstance(
        bitcast<vec3<f32>>(w0.xyz), w0.w,
        bitcast<vec4<f32>>(w1),
        bitcast<vec3<f32>>(w2.xyz), w2.w,
        bitcast<vec3<f32>>(w3.xyz), w3.w,
        bitcast<vec4<f32>>(w4),
        bitcast<vec3<f32>>(w5.xyz), w5.w,
        bitcast<vec2<f32>>(w6.xy), w6.zw,
    );
}

// The instance's pose at `time`; exactly the open pose when it does not move.
fn tl_pose_at(inst: GpuInstance, time: f32) -> Pose {
    let open = Pose(inst.open_translate, inst.open_rotate, inst.open_scale);
    if inst.moving == 0u {
        return open;
    }
    let close = Pose(inst.close_translate, inst.close_rotate, inst.close_scale);
    return pose_lerp(open, close, shutter_fraction(inst.shutter, time));
}

struct TlBox {
    lo: vec3<f32>,
    link: u32,
    hi: vec3<f32>,
    count: u32,
}

fn tl_node(i: u32) -> TlBox {
    let a = bvh_nodes_get(2u * i);
    let b = bvh_nodes_get(2u * i + 1u);
    return TlBox(bitcast<vec3<f32>>(a.xyz), a.w, bitcast<vec3<f32>>(b.xyz), b.w);
}

// The mesh of `inst` against the world ray (o, d) at pose `pose`: lowers `best` (and
// returns true at the first hit when `any_hit`).
fn tl_mesh_trace(inst: GpuInstance, pose: Pose, o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax_in: f32, any_hit: bool, best: ptr<function, Hit>) -> bool {
    let lo = pose_point_to_local(pose, o);
    let ld = pose_dir_to_local(pose, d);
    let pre = ray_precomp(lo, ld);
    if !pre.valid {
        return false;
    }
    let sr = slab_ray(lo, ld, tmin);
    var tmax = tmax_in;
    var stack: array<vec2<u32>, TL_MESH_STACK>;
    var sp = 0u;
    var node = inst.root;
    let root = tl_node(node);
    let r = box_range(sr, root.lo, root.hi, tmax);
    if r.x > r.y {
        return false;
    }
    loop {
        let n = tl_node(node);
        var pop = false;
        if n.count != 0u {
            let end = n.link + n.count;
            for (var k = n.link; k < end; k++) {
                let tri = bvh_tris_get(k);
                let h = intersect_triangle(pre, tri.v0.xyz, tri.v1.xyz, tri.v2.xyz, tmin, tmax);
                if h.hit {
                    let prim = inst.first_prim + bitcast<u32>(tri.v0.w);
                    if hit_is_better(h.t, prim, (*best).t, (*best).prim) {
                        *best = Hit(h.t, prim, h.u, h.v);
                        tmax = h.t;
                    }
                    if any_hit {
                        return true;
                    }
                }
            }
            pop = true;
        } else {
            let c = n.link;
            let na = tl_node(c);
            let nb = tl_node(c + 1u);
            let ra = box_range(sr, na.lo, na.hi, tmax);
            let rb = box_range(sr, nb.lo, nb.hi, tmax);
            let hit_a = ra.x <= ra.y;
            let hit_b = rb.x <= rb.y;
            if hit_a && hit_b {
                let a_first = ra.x <= rb.x;
                if sp < TL_MESH_STACK {
                    stack[sp] = vec2<u32>(select(c, c + 1u, a_first), bitcast<u32>(select(ra.x, rb.x, a_first)));
                    sp += 1u;
                }
                node = select(c + 1u, c, a_first);
            } else if hit_a {
                node = c;
            } else if hit_b {
                node = c + 1u;
            } else {
                pop = true;
            }
        }
        if pop {
            var found = false;
            loop {
                if sp == 0u {
                    break;
                }
                sp -= 1u;
                if bitcast<f32>(stack[sp].y) <= tmax {
                    node = stack[sp].x;
                    found = true;
                    break;
                }
            }
            if !found {
                return false;
            }
        }
    }
    return false;
}

// Closest (or any) hit at `time` over the top level.
fn tl_trace(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax_in: f32, any_hit: bool, time: f32) -> Hit {
    var best = Hit(f32_inf(), MISS_PRIM, 0.0, 0.0);
    if TL_TOP_NODES == 0u || !ray_precomp(o, d).valid {
        return best;
    }
    let sr = slab_ray(o, d, tmin);
    var stack: array<vec2<u32>, TL_TOP_STACK>;
    var sp = 0u;
    let root = tl_node(0u);
    let r = box_range(sr, root.lo, root.hi, tmax_in);
    if r.x > r.y {
        return best;
    }
    var node = 0u;
    loop {
        let tmax = min(best.t, tmax_in);
        let n = tl_node(node);
        var pop = false;
        if n.count != 0u {
            let inst = tl_instance(n.link);
            if tl_mesh_trace(inst, tl_pose_at(inst, time), o, tmin, d, tmax, any_hit, &best) {
                return best;
            }
            pop = true;
        } else {
            let c = n.link;
            let na = tl_node(c);
            let nb = tl_node(c + 1u);
            let ra = box_range(sr, na.lo, na.hi, tmax);
            let rb = box_range(sr, nb.lo, nb.hi, tmax);
            let hit_a = ra.x <= ra.y;
            let hit_b = rb.x <= rb.y;
            if hit_a && hit_b {
                let a_first = ra.x <= rb.x;
                if sp < TL_TOP_STACK {
                    stack[sp] = vec2<u32>(select(c, c + 1u, a_first), bitcast<u32>(select(ra.x, rb.x, a_first)));
                    sp += 1u;
                }
                node = select(c + 1u, c, a_first);
            } else if hit_a {
                node = c;
            } else if hit_b {
                node = c + 1u;
            } else {
                pop = true;
            }
        }
        if pop {
            let tnow = min(best.t, tmax_in);
            var found = false;
            loop {
                if sp == 0u {
                    break;
                }
                sp -= 1u;
                if bitcast<f32>(stack[sp].y) <= tnow {
                    node = stack[sp].x;
                    found = true;
                    break;
                }
            }
            if !found {
                break;
            }
        }
    }
    return best;
}

fn bvh_closest_at(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax: f32, time: f32) -> Hit {
    return tl_trace(o, tmin, d, tmax, false, time);
}

fn bvh_occluded_at(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax: f32, time: f32) -> bool {
    return tl_trace(o, tmin, d, tmax, true, time).prim != MISS_PRIM;
}

// The pose change of flattened triangle `prim` at `time` (binary search of the moving
// instances by first prim; a prim of no moving instance has not moved).
fn prim_motion(prim: u32, time: f32) -> PrimMotion {
    let id = Pose(vec3<f32>(0.0), vec4<f32>(0.0, 0.0, 0.0, 1.0), vec3<f32>(1.0));
    var lo = 0u;
    var hi = TL_MOVING;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        let e = bvh_nodes_get(TL_MOVING_AT + mid);
        if prim < e.x {
            hi = mid;
        } else if prim >= e.y {
            lo = mid + 1u;
        } else {
            let inst = tl_instance(e.z);
            let open = Pose(inst.open_translate, inst.open_rotate, inst.open_scale);
            return PrimMotion(true, open, tl_pose_at(inst, time));
        }
    }
    return PrimMotion(false, id, id);
}
