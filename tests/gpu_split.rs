//! The split traversal scheme in the render graph (`traversal.scheme = split`): traverse
//! hands up to K leaves per ray to intersect through the leaf list, unresolved rays go
//! round the bounce loop again. A split render must give the fused render's film bit for
//! bit for the same seed: both test the same triangles with the same watertight test, the
//! walk visits leaves in the same order (split only culls with a tmax up to K leaves
//! stale), ties go to the smallest prim, and each path's samples are the same.

mod gpu_common;

use std::sync::Arc;

use gpu_common::render_on;
use rayflow::config::Variant;
use rayflow::pipeline::gpu::GpuOptions;
use rayflow::render::{Budget, RenderOptions, RenderReport};
use rayflow::render_gpu::GpuInfo;

fn opts(size: u32, spp: u32) -> RenderOptions {
    RenderOptions {
        width: size,
        height: size,
        budget: Budget::Spp(spp),
        progress: false,
        tile: 16,
        part: None,
    }
}

fn gpu_render(scene: &str, v: &Variant, o: &RenderOptions) -> Option<(RenderReport, GpuInfo)> {
    let ctx = gpu_or_skip!()?;
    let scene = Arc::new(rayflow::scenes::builtin(scene).unwrap().unwrap());
    Some(render_on(ctx, scene, v, o, &GpuOptions::default()).unwrap())
}

fn variant(extra: &[&str]) -> Variant {
    let o: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    Variant::default().with_overrides(&o).unwrap()
}

/// Fused and split (K = `k`) renders of `scene` under `base`: the films bit-exact, the same
/// counts, and the split loop took more iterations (rays did come back to traverse).
fn split_equals_fused(scene: &str, base: &[&str], k: u32) {
    let o = opts(24, 4);
    let mut fused = base.to_vec();
    fused.push("traversal.scheme=\"fused\"");
    let kk = format!("traversal.leaf_list={k}");
    let mut split = base.to_vec();
    split.push("traversal.scheme=\"split\"");
    split.push(&kk);
    let Some((f, fi)) = gpu_render(scene, &variant(&fused), &o) else {
        return;
    };
    let (s, si) = gpu_render(scene, &variant(&split), &o).unwrap();
    eprintln!(
        "{scene} {base:?} K={k}: fused {} loop iterations with paths, split {}",
        fi.loop_iterations_needed, si.loop_iterations_needed
    );
    assert!(
        s.graph_text.contains("requeue") && s.graph_text.contains("split"),
        "the split render ran the split graph:\n{}",
        s.graph_text
    );
    assert!(
        si.loop_iterations_needed > fi.loop_iterations_needed,
        "split K={k}: rays should need several traverse rounds ({} vs fused {})",
        si.loop_iterations_needed,
        fi.loop_iterations_needed
    );
    gpu_common::assert_same_film_bits("fused and split", &f, &s);
    assert_eq!(f.rays_traced, s.rays_traced, "rays traced");
    assert_eq!(f.shadow_rays, s.shadow_rays, "shadow rays");
    assert_eq!(f.paths, s.paths, "paths");
    assert_eq!(s.bad_samples, 0);
}

#[test]
fn split_equals_fused_stack_bvh() {
    split_equals_fused("cornell-teapot", &["seed=3"], 1);
    // Paths of at most four bounces: with K = 8 only some rays come back to traverse, and
    // a long roulette tail (one path's later bounces, one round each) would hide their
    // extra rounds in the loop's count.
    split_equals_fused("cornell-teapot", &["seed=4", "path.max_depth=4"], 8);
}

#[test]
fn split_equals_fused_kdtree() {
    split_equals_fused("cornell-teapot", &["seed=5", "accel=\"kdtree\""], 2);
}

#[test]
fn split_with_a_small_pool_and_many_batches() {
    // 256 paths for 576 pixels: batches split passes, requeued rays share the live queue
    // with the next bounce's.
    split_equals_fused("cornell", &["seed=9", "pool.paths=256", "shadow.rays=2"], 1);
}

#[test]
fn split_under_persistent_distributions() {
    // Traverse, intersect and requeue fetch their items from atomic work counters that the
    // live queue's two flips per round (after intersect, after requeue) must both reset.
    split_equals_fused(
        "cornell",
        &["seed=6", "traversal.distribution=\"persistent-atomic\""],
        2,
    );
    split_equals_fused(
        "cornell",
        &["seed=8", "traversal.distribution=\"persistent-static\""],
        3,
    );
}

#[test]
fn split_graph_shows_leaf_list_and_requeue() {
    let scene = rayflow::scenes::builtin("cornell").unwrap().unwrap();
    let v = variant(&["traversal.scheme=\"split\"", "traversal.leaf_list=4"]);
    let g = rayflow::integrators::build_graph(&scene.features(), &v).unwrap();
    let names = g.stage_names();
    let t = names.iter().position(|n| *n == "traverse").unwrap();
    let m = names.iter().position(|n| *n == "material").unwrap();
    assert_eq!(names[m + 1], "requeue", "{names:?}");
    let (first, last, _) = g.bounce.unwrap();
    assert_eq!((first, last), (t, m + 1), "requeue closes the bounce loop");
    let text = g.to_text();
    assert!(text.contains("K=4"), "{text}");
    let fused = rayflow::integrators::build_graph(&scene.features(), &Variant::default()).unwrap();
    assert!(!fused.stage_names().contains(&"requeue"));
}

/// The CPU executor runs the split graph too (one round per ray, as its accel walk cannot
/// be saved): the same image as the fused CPU render.
#[test]
fn split_graph_on_the_cpu_equals_fused() {
    let scene = Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    let o = opts(16, 2);
    let f = rayflow::render::render(scene.clone(), &variant(&["seed=2"]), &o).unwrap();
    let s = rayflow::render::render(
        scene,
        &variant(&["seed=2", "traversal.scheme=\"split\""]),
        &o,
    )
    .unwrap();
    assert!(s.graph_text.contains("requeue"));
    assert_eq!(f.film.sum, s.film.sum);
    assert_eq!(f.rays_traced, s.rays_traced);
}
