//! The cost of the two-level accel's top level: a scene (the Conference room) split into
//! instances (one per object group, or one per cell of a spatial grid), every instance an
//! identity placement of its own triangles, traced against the flat accel of the same
//! triangles on identical rays in the same run. Also a moving case: a quarter of the
//! instances drift 5 cm and turn 0.002 rad (about the world origin) over the shutter, rays
//! at random times. Prints Mrays/s, the
//! two-level/flat ratio, node visits and triangle tests per ray, and checks that both give
//! the same hits.
//!
//! cargo run --release --example motion_instances -- [--scene conference] [--count 300000]
//!     [--split objects|grid:4] [--accel bvh2] [--reps 3] [--out FILE] [--scene-dir DIR]

use std::collections::HashMap;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use glam::{Quat, Vec3};
use rayflow::accel::{
    build_accel, Accel, AccelKind, Hit, InstanceMotion, InstancePose, MeshInput, Ray, RaySet,
    TraversalCounters, TwoLevel, TwoLevelInstance,
};
use rayflow::study::{rays, scenes::load_study_scene};
use rayon::prelude::*;

fn arg(opts: &HashMap<String, String>, k: &str, default: &str) -> String {
    opts.get(k).cloned().unwrap_or_else(|| default.to_string())
}

/// Group of each triangle: its object, or its centroid's cell of a k×k×k grid.
fn groups(scene: &rayflow::scenes::Scene, split: &str) -> Result<Vec<u32>> {
    let g = &scene.geometry;
    if split == "objects" {
        return Ok(g.tri_object.clone());
    }
    let Some(k) = split
        .strip_prefix("grid:")
        .and_then(|k| k.parse::<u32>().ok())
    else {
        bail!("--split must be objects or grid:K, not '{split}'");
    };
    let (lo, hi) = g.bounds().context("empty scene")?;
    let size = (hi - lo).max(Vec3::splat(1e-12));
    Ok((0..g.triangles.len())
        .map(|i| {
            let [a, b, c] = scene.triangle(i);
            let cell = (((a + b + c) / 3.0 - lo) / size * k as f32)
                .as_uvec3()
                .min(glam::UVec3::splat(k - 1));
            cell.x + k * (cell.y + k * cell.z)
        })
        .collect())
}

struct Timing {
    seconds: f64,
    hits: Vec<Hit>,
}

fn trace(
    set: &RaySet,
    times: &[f32],
    any: bool,
    f: &(dyn Fn(&Ray, f32, bool) -> Hit + Sync),
) -> Timing {
    let rays: Vec<Ray> = set
        .rays
        .iter()
        .map(|r| Ray {
            origin: Vec3::new(r[0], r[1], r[2]),
            tmin: r[3],
            dir: Vec3::new(r[4], r[5], r[6]),
            tmax: r[7],
        })
        .collect();
    let t = Instant::now();
    let hits: Vec<Hit> = rays
        .par_iter()
        .zip(times)
        .with_min_len(256)
        .map(|(r, &time)| f(r, time, any))
        .collect();
    Timing {
        seconds: t.elapsed().as_secs_f64(),
        hits,
    }
}

fn query(a: &dyn Accel, r: &Ray, time: f32, any: bool) -> Hit {
    if any {
        let mut h = Hit::miss();
        if a.occluded_at(r, time) {
            h.t = 0.0;
            h.prim = 0;
        }
        h
    } else {
        a.intersect_at(r, time)
    }
}

fn main() -> Result<()> {
    let mut opts = HashMap::new();
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let name = k
            .strip_prefix("--")
            .with_context(|| format!("unexpected '{k}'"))?;
        opts.insert(
            name.to_string(),
            it.next()
                .with_context(|| format!("--{name} needs a value"))?,
        );
    }
    let scene_dir = opts.get("scene-dir").map(std::path::Path::new);
    let scene = load_study_scene(&arg(&opts, "scene", "conference"), scene_dir)?;
    let count: usize = arg(&opts, "count", "300000").parse()?;
    let reps: usize = arg(&opts, "reps", "3").parse()?;
    let split = arg(&opts, "split", "objects");
    let kind = AccelKind::parse(&arg(&opts, "accel", "bvh2")).context("unknown --accel")?;

    // Triangles sorted by group (stable), so each group is one contiguous instance and the
    // flat accel over the same order reports the same prim indices.
    let group = groups(&scene, &split)?;
    let g = &scene.geometry;
    let mut order: Vec<usize> = (0..g.triangles.len()).collect();
    order.sort_by_key(|&i| group[i]);
    let triangles: Vec<[u32; 3]> = order.iter().map(|&i| g.triangles[i]).collect();
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for (k, &i) in order.iter().enumerate() {
        match runs.last_mut() {
            Some((_, end)) if group[order[*end - 1]] == group[i] => *end = k + 1,
            _ => runs.push((k, k + 1)),
        }
    }
    let t = Instant::now();
    let flat = build_accel(kind, &g.positions, &triangles)?;
    let flat_ms = t.elapsed().as_secs_f64() * 1e3;
    let meshes: Vec<MeshInput> = runs
        .iter()
        .map(|&(a, b)| MeshInput {
            positions: &g.positions,
            triangles: &triangles[a..b],
        })
        .collect();
    let shutter = [0.0, 1.0];
    let placed = |moving: bool| -> Vec<TwoLevelInstance> {
        runs.iter()
            .enumerate()
            .map(|(k, &(a, _))| {
                let mut motion = InstanceMotion {
                    shutter,
                    ..InstanceMotion::fixed(InstancePose::IDENTITY)
                };
                if moving && k % 4 == 0 {
                    // A small drift and turn: the swept bounds and per-ray interpolation.
                    motion.close.translate = Vec3::new(0.05, 0.0, 0.02);
                    motion.close.rotate = Quat::from_rotation_y(0.002);
                }
                TwoLevelInstance {
                    mesh: k as u32,
                    first_prim: a as u32,
                    motion,
                }
            })
            .collect()
    };
    let two = TwoLevel::build(kind, &meshes, placed(false))?;
    let moving = TwoLevel::build(kind, &meshes, placed(true))?;
    let mut out = String::new();
    out += &format!(
        "scene {} ({} triangles), split {split}: {} instances, accel {kind}\n",
        scene.name,
        triangles.len(),
        runs.len()
    );
    out += &format!(
        "build: flat {flat_ms:.1} ms, two-level {:.1} ms (top level {} nodes, depth {})\n",
        two.stats().build_ms,
        two.top().nodes.len(),
        two.top().depth
    );

    // Rays from the flat accel over the scene's own triangle order (study ray sets).
    let scene_accel = build_accel(kind, &g.positions, &g.triangles)?;
    let kinds: Vec<String> = rays::KINDS.iter().map(|s| s.to_string()).collect();
    let (sets, _) = rays::generate(&scene, scene_accel.as_ref(), &kinds, count, 1)?;
    out += "rays       flat Mrays/s  two-level Mrays/s  ratio  moving Mrays/s  ratio  nodes/ray flat->two  tris/ray flat->two  mismatches\n";
    for set in &sets {
        let any = rays::is_any_hit(&set.kind);
        let n = set.rays.len();
        let zero = vec![0.0f32; n];
        let random: Vec<f32> = (0..n)
            .map(|i| {
                rayflow::kernels::sampler::u32_to_unit(rayflow::kernels::sampler::hash_u32(
                    i as u32,
                ))
            })
            .collect();
        let (mut best_f, mut best_t, mut best_m) = (f64::MAX, f64::MAX, f64::MAX);
        let mut mismatches = 0;
        for _ in 0..reps {
            // Interleaved in one run: the machine's load hits all three alike.
            let a = trace(set, &zero, any, &|r, t, any| {
                query(flat.as_ref(), r, t, any)
            });
            let b = trace(set, &zero, any, &|r, t, any| query(&two, r, t, any));
            let c = trace(set, &random, any, &|r, t, any| query(&moving, r, t, any));
            best_f = best_f.min(a.seconds);
            best_t = best_t.min(b.seconds);
            best_m = best_m.min(c.seconds);
            mismatches = a
                .hits
                .iter()
                .zip(&b.hits)
                .filter(|(x, y)| x.prim != y.prim || x.is_hit() != y.is_hit())
                .count();
        }
        let mut cf = TraversalCounters::default();
        let mut ct = TraversalCounters::default();
        for r in set.rays.iter().step_by(16) {
            let ray = Ray {
                origin: Vec3::new(r[0], r[1], r[2]),
                tmin: r[3],
                dir: Vec3::new(r[4], r[5], r[6]),
                tmax: r[7],
            };
            flat.intersect_counted(&ray, &mut cf);
            two.intersect_at_counted(&ray, 0.0, &mut ct);
        }
        let sampled = n.div_ceil(16) as f64;
        let mr = |s: f64| n as f64 / s / 1e6;
        out += &format!(
            "{:<9} {:>12.2} {:>18.2} {:>6.3} {:>15.2} {:>6.3} {:>10.1} -> {:<8.1} {:>8.1} -> {:<8.1} {}\n",
            set.kind,
            mr(best_f),
            mr(best_t),
            best_f / best_t,
            mr(best_m),
            best_f / best_m,
            cf.node_visits as f64 / sampled,
            ct.node_visits as f64 / sampled,
            cf.triangle_tests as f64 / sampled,
            ct.triangle_tests as f64 / sampled,
            mismatches
        );
    }
    out += &format!(
        "threads {}; best of {reps}; ratio = flat time / two-level time (1 = free top level)\n",
        rayon::current_num_threads()
    );
    print!("{out}");
    if let Some(p) = opts.get("out") {
        std::fs::write(p, &out)?;
    }
    Ok(())
}
