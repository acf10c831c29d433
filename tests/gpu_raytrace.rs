//! The GPU ray-set tracer (kernels::gpu::raytrace) gives the CPU accel's answers for every
//! GPU walk (one accel each: bvh2, bvh2-stackless, cwbvh, kdtree) x scheme x distribution:
//! closest hits with the same prim and t within 1e-6
//! relative, the same any-hit answers, on the study's primary, diffuse and shadow rays in
//! the Cornell box and the bunny. Ties need bit-identical arithmetic (see gpu_traverse.rs):
//! none may differ on lavapipe, at most 0.1% of the rays on a hardware GPU. The split
//! scheme runs with a short leaf list and small chunks so that rays take many rounds; the
//! persistent-static runs keep the walk's stack in workgroup memory.

mod gpu_common;

use std::sync::Arc;

use rayflow::accel::{build_accel, AccelKind, RaySet};
use rayflow::config::{Accel, TraversalScheme, Variant};
use rayflow::kernels::gpu::raytrace::{GpuTracer, RayQuery, TraceConfig};
use rayflow::kernels::{KernelSettings, SceneResources};
use rayflow::pipeline::WorkDistribution;
use rayflow::scenes::Scene;

fn rel(a: f32, b: f32) -> f32 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

fn resources(scene: Arc<Scene>, kind: AccelKind) -> SceneResources {
    let accel =
        build_accel(kind, &scene.geometry.positions, &scene.geometry.triangles).expect("accel");
    let (w, h) = (scene.width, scene.height);
    SceneResources::new(
        scene,
        accel,
        w,
        h,
        KernelSettings::from_variant(&Variant::default()),
    )
}

fn ray_sets(res: &SceneResources, count: usize) -> Vec<RaySet> {
    let kinds: Vec<String> = ["primary", "shadow", "diffuse"].map(String::from).to_vec();
    rayflow::study::rays::generate(&res.scene, res.accel.as_ref(), &kinds, count, 7)
        .expect("ray sets")
        .0
}

fn configs() -> Vec<TraceConfig> {
    let mut v = Vec::new();
    for accel in Accel::one_per_walk() {
        for scheme in [TraversalScheme::Fused, TraversalScheme::Split] {
            for distribution in [
                WorkDistribution::Plain,
                WorkDistribution::PersistentStatic,
                WorkDistribution::PersistentAtomic,
            ] {
                v.push(TraceConfig {
                    accel,
                    scheme,
                    distribution,
                    leaf_list: 3,
                    workgroup_size: 64,
                    persistent_groups: 7,
                    atomic_batch: 128,
                    rounds_per_sync: 3,
                    max_chunk: 1500,
                    // Both stack memories, on different distributions.
                    workgroup_stack: distribution == WorkDistribution::PersistentStatic,
                    ..TraceConfig::default()
                });
            }
        }
    }
    v
}

fn check_scene(what: &str, scene: Scene, count: usize) {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(scene);
    let res = &resources(scene.clone(), AccelKind::Bvh2Fast);
    // The kdtree walk walks a kd-tree accel; the answers to match are the BVH2's.
    let kd_res = &resources(scene, AccelKind::KdTree);
    let sets = ray_sets(res, count);
    // The CPU answers, once.
    let cpu: Vec<(Vec<rayflow::accel::Hit>, Vec<bool>)> = sets
        .iter()
        .map(|s| {
            let rays: Vec<_> = (0..s.len()).map(|i| s.ray(i)).collect();
            (
                rays.iter().map(|r| res.accel.intersect(r)).collect(),
                rays.iter().map(|r| res.accel.occluded(r)).collect(),
            )
        })
        .collect();
    let mut failures = Vec::new();
    for cfg in configs() {
        let layout_res = if cfg.accel.cpu() == AccelKind::KdTree {
            kd_res
        } else {
            res
        };
        let mut tracer = GpuTracer::new(ctx.clone(), layout_res, cfg.clone())
            .unwrap_or_else(|e| panic!("{what} {}: {e}", cfg.label()));
        for (set, (hits, occ)) in sets.iter().zip(&cpu) {
            // Closest hits for every kind, any hit for every kind.
            let c = tracer.trace(set, RayQuery::Closest).unwrap();
            let a = tracer.trace(set, RayQuery::Any).unwrap();
            let mut bad = Vec::new();
            for i in 0..set.len() {
                let (h, g) = (hits[i], c.hits[i]);
                if h.prim != g.prim || (h.is_hit() && rel(h.t, g.t) > 1e-6) {
                    bad.push(format!(
                        "ray {i} closest: cpu (t {}, prim {}) gpu (t {}, prim {})",
                        h.t, h.prim, g.t, g.prim
                    ));
                }
                if occ[i] != a.occluded[i] {
                    bad.push(format!(
                        "ray {i} any hit: cpu {} gpu {}",
                        occ[i], a.occluded[i]
                    ));
                }
            }
            let allowed = if ctx.is_software() {
                0
            } else {
                set.len() / 1000
            };
            let hit_count = hits.iter().filter(|h| h.is_hit()).count();
            eprintln!(
                "{what} {} {}: {} rays, {hit_count} hits, {} mismatches, split rounds {}",
                cfg.label(),
                set.kind,
                set.len(),
                bad.len(),
                c.rounds
            );
            assert!(hit_count * 20 > set.len(), "the rays must exercise hits");
            if cfg.scheme == TraversalScheme::Split {
                assert!(c.rounds >= 3, "a leaf list of 3 needs several rounds");
            }
            if bad.len() > allowed {
                failures.push(format!(
                    "{what} {} {}: {} mismatches, e.g.\n  {}",
                    cfg.label(),
                    set.kind,
                    bad.len(),
                    bad[..bad.len().min(6)].join("\n  ")
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn cornell_rays_match_cpu_for_every_configuration() {
    let scene = rayflow::scenes::builtin("cornell").unwrap().unwrap();
    check_scene("cornell", scene, 4000);
}

#[test]
fn bunny_rays_match_cpu_for_every_configuration() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/scenes/bunny/bunny.obj.gz"
    );
    let scene = rayflow::scenes::load_scene(path).expect("bunny (../shared/scenes/bunny)");
    check_scene("bunny", scene, 3000);
}

#[test]
fn the_walk_comes_from_the_accel_and_the_old_layout_key_says_the_new_name() {
    let v = Variant::default()
        .with_overrides(&["accel=cwbvh".into(), "traversal.scheme=split".into()])
        .unwrap();
    let cfg = TraceConfig::from_variant(&v).unwrap();
    assert_eq!(
        (cfg.accel, cfg.scheme),
        (Accel::Cwbvh, TraversalScheme::Split)
    );
    assert_eq!(Variant::default().accel, Accel::Bvh2);
    let e = Variant::default()
        .with_overrides(&["accel=octree".into()])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("accel") && e.contains("octree") && e.contains("bvh2-stackless"),
        "{e}"
    );
    let e = Variant::default()
        .with_overrides(&["accel=bvh2-hq".into(), "traversal.layout=stackless".into()])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("traversal.layout") && e.contains("accel = \"bvh2-hq-stackless\""),
        "{e}"
    );
    let e = Variant::from_toml("[traversal]\nlayout = \"kdtree\"\n", "v.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("v.toml") && e.contains("accel = \"kdtree\""),
        "{e}"
    );
    let brute = Variant::default()
        .with_overrides(&["accel=brute".into()])
        .unwrap();
    assert!(TraceConfig::from_variant(&brute)
        .unwrap_err()
        .contains("CPU only"));
}

#[test]
fn bad_trace_configs_are_errors() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    let res = resources(scene, AccelKind::Bvh2Fast);
    for cfg in [
        TraceConfig {
            leaf_list: 0,
            ..TraceConfig::default()
        },
        TraceConfig {
            workgroup_size: 48,
            ..TraceConfig::default()
        },
    ] {
        let e = GpuTracer::new(ctx.clone(), &res, cfg)
            .err()
            .expect("an error");
        assert!(e.to_string().contains("trace config"), "{e}");
    }
}
