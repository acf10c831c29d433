//! The WGSL kd-tree walk (kernels/src/kdtree.wgsl under accel.wgsl) agrees with the CPU
//! kd-tree (accel/src/kdtree) on the Cornell box and the Cornell teapot, with and without
//! perfect splits: same closest prim and t (1e-6 relative), same any-hit answer. A second
//! probe saves the walk to a buffer after every leaf and resumes it in a fresh walk (the
//! split scheme with a leaf list of one), which must not change any answer. Rays: camera
//! rays, random rays, rays aimed at vertices and edge midpoints (the tie rule: ≤ 1% may
//! differ on a real GPU, none on lavapipe), finite ranges.

mod gpu_common;

use std::sync::Arc;

use rayflow::accel::{build_accel, AccelKind, Ray};
use rayflow::config::Accel;
use rayflow::config::Variant;
use rayflow::kernels::gpu::kdtree::kdtree_tables;
use rayflow::kernels::gpu::{walk_stack_wgsl, SceneTables, StackMemory};
use rayflow::kernels::{KernelSettings, SceneResources};
use rayflow::scenes::Vec3;

use gpu_common::{relative_diff, Rng};

const PROBE: &str = r#"
// #import accel
@group(0) @binding(0) var<storage, read> rays: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> output: array<vec4<u32>>;

// The walk of accel_trace, but the walk is saved after every leaf and restored into a fresh
// TravWalk before the next one (what the split scheme does between passes).
fn trace_resumed(o: vec3<f32>, tmin: f32, d: vec3<f32>, tmax_in: f32, any_hit: bool) -> Hit {
    var best = Hit(f32_inf(), MISS_PRIM, 0.0, 0.0);
    let pre = ray_precomp(o, d);
    if !pre.valid {
        return best;
    }
    let sr = slab_ray(o, d, tmin);
    var tmax = tmax_in;
    var saved: array<vec2<u32>, WALK_SIZE>;
    var used = 0u;
    {
        var w: TravWalk;
        walk_start(&w, sr, tmax);
        used = walk_used(&w);
        for (var k = 0u; k < used; k++) { saved[k] = walk_get(&w, k); }
    }
    loop {
        var w: TravWalk;
        walk_set(&w, 0u, saved[0]);
        for (var k = 1u; k < used; k++) { walk_set(&w, k, saved[k]); }
        let leaf = walk_next_leaf(&w, sr, tmax);
        if leaf.y == 0u {
            break;
        }
        used = walk_used(&w);
        for (var k = 0u; k < used; k++) { saved[k] = walk_get(&w, k); }
        tmax = test_leaf(pre, leaf, tmin, tmax, any_hit, &best);
        if tmax < 0.0 {
            break;
        }
    }
    return best;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&rays) / 2u { return; }
    let o = rays[2u * i];
    let d = rays[2u * i + 1u];
    let h = bvh_closest(o.xyz, o.w, d.xyz, d.w);
    output[3u * i] = vec4<u32>(bitcast<u32>(h.t), h.prim, bitcast<u32>(h.u), bitcast<u32>(h.v));
    let r = trace_resumed(o.xyz, o.w, d.xyz, d.w, false);
    let a = trace_resumed(o.xyz, o.w, d.xyz, d.w, true);
    output[3u * i + 1u] = vec4<u32>(bitcast<u32>(r.t), r.prim, select(0u, 1u, a.prim != MISS_PRIM), 0u);
    output[3u * i + 2u] = vec4<u32>(select(0u, 1u, bvh_occluded(o.xyz, o.w, d.xyz, d.w)), 0u, 0u, 0u);
}
"#;

/// Rays for a scene: (ray, aimed exactly at an edge or vertex).
fn rays_for(res: &SceneResources, n: usize) -> Vec<(Ray, bool)> {
    let scene = res.scene.as_ref();
    let ntri = scene.geometry.triangles.len() as u32;
    let (lo, hi) = gpu_common::vertex_bounds(&scene.geometry.positions);
    let mut rng = Rng(7);
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let prim = rng.next_u32() % ntri;
        let [a, b, c] = scene.triangle(prim as usize);
        let o = match i % 3 {
            0 => res.camera.eye,
            _ => lo + (hi - lo) * Vec3::new(rng.unit(), rng.unit(), rng.unit()),
        };
        let (target, edge) = match i % 5 {
            0 => ((a + b) * 0.5, true),
            1 => (a, true),
            _ => {
                let (u, v) = (rng.unit(), rng.unit());
                let (u, v) = if u + v > 1.0 {
                    (1.0 - u, 1.0 - v)
                } else {
                    (u, v)
                };
                (a * (1.0 - u - v) + b * u + c * v, false)
            }
        };
        let mut d = target - o;
        let mut edge = edge;
        if i % 11 == 0 {
            // A random direction, with a zero z component on every other one.
            let z = rng.unit() - 0.5;
            d = Vec3::new(
                rng.unit() - 0.5,
                rng.unit() - 0.5,
                if i % 2 == 0 { 0.0 } else { z },
            );
            edge = false;
        }
        let tmax = if i % 13 == 0 {
            0.3 + rng.unit()
        } else {
            f32::INFINITY
        };
        out.push((
            Ray {
                origin: o,
                tmin: 0.0,
                dir: d,
                tmax,
            },
            edge,
        ));
    }
    out
}

fn check(scene_name: &str, kind: AccelKind, n: usize) {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(rayflow::scenes::builtin(scene_name).unwrap().unwrap());
    let g = &scene.geometry;
    let accel = build_accel(kind, &g.positions, &g.triangles).unwrap();
    let kd_tables = kdtree_tables(accel.as_kdtree().expect("a kd-tree"));
    let res = SceneResources::new(
        scene.clone(),
        build_accel(AccelKind::Bvh2Fast, &g.positions, &g.triangles).unwrap(),
        16,
        16,
        KernelSettings::from_variant(&Variant::default()),
    );
    // The scene tables of the stack layout with the kd-tree's words, triangles and
    // dilation, and the library's layout module switched to kdtree.wgsl.
    let mut tables = SceneTables::build_with(&res, Accel::Bvh2).unwrap();
    tables.nodes = kd_tables.node_words.clone().into();
    tables.tris = kd_tables.tris.clone().into();
    tables.scene.scene_abs_max = kd_tables.scene_abs_max;
    tables.walk_stack = kd_tables.walk_stack;
    let mut set = tables.upload(&ctx).unwrap();
    set.library.add(
        "walk_stack",
        walk_stack_wgsl(kd_tables.walk_stack, StackMemory::Private),
    );
    set.library.add(
        "bvh_layout",
        "// bvh_layout: kdtree (test)\n// #import kdtree\n",
    );

    let rays = rays_for(&res, n);
    let out = gpu_common::run_ray_probe(&ctx, &set, PROBE, rays.iter().map(|(r, _)| r), &[], 3);
    let (mut bad, mut bad_edge, mut hits) = (Vec::new(), Vec::new(), 0);
    for (i, (r, edge)) in rays.iter().enumerate() {
        let bad = if *edge { &mut bad_edge } else { &mut bad };
        let h = accel.intersect(r);
        let occ = accel.occluded(r);
        hits += h.is_hit() as usize;
        let [g0, g1, g2] = [out[3 * i], out[3 * i + 1], out[3 * i + 2]];
        let (gt, gp) = (f32::from_bits(g0[0]), g0[1]);
        if h.prim != gp || (h.is_hit() && relative_diff(h.t, gt) > 1e-6) {
            bad.push(format!(
                "ray {i} closest: cpu (t {}, prim {}) gpu (t {gt}, prim {gp}) {r:?}",
                h.t, h.prim
            ));
        }
        if (g1[0], g1[1]) != (g0[0], g0[1]) {
            bad.push(format!(
                "ray {i}: resumed walk (t {}, prim {}) differs from the walk (t {gt}, prim {gp})",
                f32::from_bits(g1[0]),
                g1[1]
            ));
        }
        if occ != (g2[0] != 0) || occ != (g1[2] != 0) {
            bad.push(format!(
                "ray {i} any hit: cpu {occ}, gpu {} (resumed {})",
                g2[0], g1[2]
            ));
        }
    }
    let edge_rays = rays.iter().filter(|r| r.1).count();
    eprintln!(
        "{scene_name} {kind}: {} rays, {hits} hits; {} mismatches on interior rays, {} on {edge_rays} edge/vertex rays",
        rays.len(),
        bad.len(),
        bad_edge.len()
    );
    assert!(hits * 3 > rays.len(), "the rays must exercise hits");
    gpu_common::assert_ray_mismatches(&ctx, &bad, &bad_edge, edge_rays);
}

#[test]
fn kdtree_walk_matches_cpu_on_cornell() {
    check("cornell", AccelKind::KdTree, 4000);
    check("cornell", AccelKind::KdTreeClip, 4000);
}

#[test]
fn kdtree_walk_matches_cpu_on_cornell_teapot() {
    check("cornell-teapot", AccelKind::KdTree, 6000);
    check("cornell-teapot", AccelKind::KdTreeClip, 3000);
}
