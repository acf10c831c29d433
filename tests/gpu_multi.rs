//! Renders over several devices (`--gpus N`), on lavapipe with logical devices (a second
//! `request_device` on the same adapter): the image must be the one a single device gives,
//! bit for bit, for uniform and adaptive renders, whatever the number of devices; for the
//! hybrid integrator (cache built once, uploaded to every device) too, with and without the
//! hand-off to path tracing's graph. Every render goes through the library's one driver
//! (`render::render_on` / `render_resources` on a `Target` of N devices).

mod common;
mod gpu_common;

use std::sync::Arc;

use gpu_common::render_on;
use rayflow::config::{Backend, Variant};
use rayflow::gi::cache::IrradianceCache;
use rayflow::pipeline::gpu::{GpuContext, GpuOptions};
use rayflow::render::{Budget, RenderOptions, RenderOutcome, RenderReport, Target};
use rayflow::render_adaptive::AdaptiveReport;
use rayflow::scenes::Scene;

/// Adaptive settings that converge some pixels within a few passes of 2 rays a pixel.
const QUICK_ADAPTIVE: [&str; 5] = [
    "adaptive.enabled=true",
    "adaptive.tmax=6",
    "adaptive.rays_per_pixel=2",
    "adaptive.min_passes=2",
    "adaptive.epsilon=0.05",
];

/// Gathers of 4x12 sectors: a quick irradiance cache.
const QUICK_CACHE: [&str; 2] = ["cache.sectors_theta=4", "cache.sectors_phi=12"];

/// The variant of these overrides on the GPU backend, as the multi-device drivers take it.
fn gpu_variant(sets: &[&str]) -> Variant {
    let mut v = common::variant(sets);
    v.backend = Backend::Gpu;
    v
}

/// One device's adaptive render against two devices': both devices traced tiles, and the
/// sample map, the number of passes and the film are the same.
fn assert_same_adaptive(
    what: &str,
    one: &AdaptiveReport,
    two: &AdaptiveReport,
    infos: &[rayflow::render_gpu::GpuInfo],
) {
    eprintln!(
        "{what}: {} passes, {} converged, {} capped; batches per device {:?}",
        one.passes,
        one.converged,
        one.capped,
        infos.iter().map(|i| i.batches).collect::<Vec<_>>()
    );
    assert!(
        infos.iter().all(|i| i.batches > 0),
        "{what}: both devices traced tiles"
    );
    assert_eq!(one.sample_map, two.sample_map, "{what}: sample maps");
    assert_eq!(one.passes, two.passes, "{what}: passes");
    assert_same_film(&format!("{what} 2 devices"), &one.report, &two.report);
}

fn devices(ctx: &Arc<GpuContext>, n: usize) -> Vec<Arc<GpuContext>> {
    let mut v = vec![ctx.clone()];
    for _ in 1..n {
        v.push(Arc::new(ctx.open_logical().unwrap()));
    }
    v
}

/// `v`'s render of `scene` over `n` devices (`ctx` and logical devices on its adapter)
/// through the library's one driver, over `cache` when one is given.
fn render_over(
    ctx: &Arc<GpuContext>,
    n: usize,
    scene: &Arc<Scene>,
    cache: Option<Arc<IrradianceCache>>,
    v: &Variant,
    o: &RenderOptions,
) -> RenderOutcome {
    let target = Target::Gpu {
        ctxs: devices(ctx, n),
        options: GpuOptions::default(),
    };
    match cache {
        None => rayflow::render::render_on(&target, scene.clone(), v, o).unwrap(),
        Some(c) => common::render_with_cache(&target, scene, c, v, o),
    }
}

fn assert_same_film(what: &str, a: &RenderReport, b: &RenderReport) {
    gpu_common::assert_same_film_bits(what, a, b);
    assert_eq!(a.rays_traced, b.rays_traced, "{what}: rays");
    assert_eq!(a.paths, b.paths, "{what}: paths");
}

/// 72x40 (tiles of 16: 5x3 tiles, edge tiles cut), 6 spp, a pool of 512 paths: each unit
/// takes several batches. One device through the ordinary driver, then 1, 2 and 3 devices
/// through the multi-device driver.
#[test]
fn two_logical_devices_give_the_single_device_image() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = common::scene_arc("cornell-teapot");
    let v = common::variant(&["seed=23", "pool.paths=512"]);
    let o = common::spp_options(72, 40, 6);
    let g = GpuOptions::default();
    let (single, _) = render_on(ctx.clone(), scene.clone(), &v, &o, &g).unwrap();
    for n in [1, 2, 3] {
        let out = render_over(&ctx, n, &scene, None, &v, &o);
        let (multi, infos) = (out.report, out.gpu);
        assert_eq!(infos.len(), n);
        let batches: Vec<u64> = infos.iter().map(|i| i.batches).collect();
        eprintln!("{n} devices: batches per device {batches:?}");
        if n > 1 {
            assert!(
                batches.iter().filter(|&&b| b > 0).count() > 1,
                "{n} devices: more than one device took work ({batches:?})"
            );
        }
        assert_same_film(&format!("{n} devices"), &single, &multi);
    }
}

/// Adaptive path over 1 and 2 devices: the same sample map and the same film.
#[test]
fn adaptive_over_two_logical_devices_equals_one() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = common::scene_arc("cornell");
    let v = gpu_variant(&[&["seed=29"][..], &QUICK_ADAPTIVE].concat());
    let o = common::spp_options(80, 48, 32);
    let one = render_over(&ctx, 1, &scene, None, &v, &o).adaptive.unwrap();
    let two = render_over(&ctx, 2, &scene, None, &v, &o);
    let (two, infos) = (two.adaptive.unwrap(), two.gpu);
    assert!(one.converged > 0 && one.sample_map.iter().min() < one.sample_map.iter().max());
    assert_same_adaptive("adaptive", &one, &two, &infos);
}

/// Plain hybrid, cornell 32x32 (tiles of 16: 4 units), 4 spp, a pool of 512 paths (two
/// batches a unit), gathers of 4x12 sectors (a quick cache): the whole driver over one device through the multi-device driver
/// (cache built on it), then with that cache over two logical devices (uploaded to both):
/// the same film bit for bit, with and without the hand-off to path tracing's graph; a
/// time budget over two devices renders whole passes.
#[test]
fn hybrid_over_two_logical_devices_equals_one() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = common::scene_arc("cornell");
    let v = gpu_variant(
        &[
            &["seed=31", "integrator=hybrid", "pool.paths=512"][..],
            &QUICK_CACHE,
        ]
        .concat(),
    );
    let o = common::spp_options(32, 32, 4);
    let whole = render_over(&ctx, 1, &scene, None, &v, &o);
    let built = &whole.cache.as_ref().unwrap().built;
    // The CLI's dispatch (backend gpu, a device of its own) builds the same cache and the
    // same film, bit for bit.
    let single = rayflow::render::render_outcome(scene.clone(), &v, &o).unwrap();
    assert_eq!(
        single.cache.as_ref().unwrap().built.cache.records.len(),
        built.cache.records.len()
    );
    assert_same_film("hybrid, the CLI's dispatch", &single.report, &whole.report);
    let cache = built.cache.clone();
    assert!(!cache.records.is_empty(), "an empty cache tests nothing");
    assert!(
        whole.report.graph_text.contains("cache_lookup"),
        "{}",
        whole.report.graph_text
    );
    assert_eq!(whole.report.bad_samples, 0);
    assert_eq!(whole.report.spp, 4.0);
    // Its elapsed time includes the cache's, its rays the cache's gather rays.
    let cache_seconds = whole.cache.as_ref().unwrap().seconds;
    assert!(cache_seconds > 0.0);
    assert!(whole.report.elapsed.as_secs_f64() >= cache_seconds);
    let mut one = whole.report.clone();
    one.rays_traced -= built.report.gather_rays;
    let two = render_over(&ctx, 2, &scene, Some(cache.clone()), &v, &o);
    let (two, infos) = (two.report, two.gpu);
    let batches: Vec<u64> = infos.iter().map(|i| i.batches).collect();
    eprintln!(
        "hybrid: {} records, {} rays; batches per device {batches:?}",
        cache.records.len(),
        one.rays_traced
    );
    assert!(
        batches.iter().all(|&b| b > 0),
        "both devices took work ({batches:?})"
    );
    assert_same_film("hybrid 2 devices", &one, &two);

    // The hand-off to path tracing's graph from sample 2 on: the same pixels on the same
    // devices in both phases, so still the same film bit for bit.
    let mut handed = v.clone();
    handed.cache.path_from = 2;
    let one_h = render_over(&ctx, 1, &scene, Some(cache.clone()), &handed, &o).report;
    let two_h = render_over(&ctx, 2, &scene, Some(cache.clone()), &handed, &o).report;
    assert_same_film("hybrid with a hand-off, 2 devices", &one_h, &two_h);
    assert!(
        one_h.graph_text.contains("cache_lookup"),
        "the report is the hybrid graph's"
    );

    // A time budget over several devices: whole passes on both, every pixel alike.
    let timed = RenderOptions {
        budget: Budget::Seconds(0.5),
        ..o.clone()
    };
    let out = render_over(&ctx, 2, &scene, None, &v, &timed);
    let counts = &out.report.film.count;
    assert!(counts[0] >= 1, "no sample in 0.5 s");
    assert!(
        counts.iter().all(|&c| c == counts[0]),
        "a time budget over two devices left uneven pixels"
    );
}

/// Adaptive hybrid, cornell 32x32 (tiles of 8), one GPU-built cache (gathers of 4x12
/// sectors) uploaded to each
/// device: one and two devices give the same sample map and the same film.
#[test]
fn adaptive_hybrid_over_two_logical_devices_equals_one() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = common::scene_arc("cornell");
    let v = gpu_variant(
        &[
            &["seed=37", "integrator=hybrid", "adaptive.tile=8"][..],
            &QUICK_CACHE,
            &QUICK_ADAPTIVE,
        ]
        .concat(),
    );
    let o = common::spp_options(32, 32, 32);
    let g = GpuOptions::default();
    let (res, _) = rayflow::cpu_session::scene_resources(scene.clone(), &v, 32, 32).unwrap();
    let built = rayflow::render_cache::gpu::build_cache_gpu(
        ctx.clone(),
        &res,
        &v,
        &rayflow::render_cache::CacheBuildOptions::default(),
        &g,
        1,
    )
    .unwrap();
    let cache = built.cache.clone();
    assert!(!cache.records.is_empty(), "an empty cache tests nothing");
    let one = render_over(&ctx, 1, &scene, Some(cache.clone()), &v, &o)
        .adaptive
        .unwrap();
    let two = render_over(&ctx, 2, &scene, Some(cache), &v, &o);
    let (two, infos) = (two.adaptive.unwrap(), two.gpu);
    eprintln!("adaptive hybrid: {} records", built.cache.records.len());
    assert!(one.report.graph_text.contains("cache_lookup"));
    assert_same_adaptive("adaptive hybrid", &one, &two, &infos);
}

#[test]
fn gpus_key_is_checked() {
    let bad = Variant::default().with_overrides(&["gpus=\"several\"".into()]);
    let e = format!("{:#}", bad.unwrap_err());
    assert!(e.contains("gpus"), "{e}");
    let ok = Variant::default()
        .with_overrides(&["gpus=\"all\"".into()])
        .unwrap();
    assert_eq!(ok.gpu_count(), rayflow::config::GpuCount::All);
}
