//! The hybrid integrator on the GPU executor (issue 6): shade and material with HYBRID
//! (kernels/src/shade.wgsl, material.wgsl, the glossy-lobe functions of bsdf.wgsl).
//!
//! - With a cache whose every lookup misses, the GPU hybrid film is the GPU path film bit
//!   for bit (the `Full` continuation keeps path's expressions exactly, as on the CPU).
//! - With the same CPU-built cache, the GPU hybrid render agrees with the CPU hybrid render
//!   (same seed, same samples) within tests/gpu_render.rs's statistical bound, on the
//!   teapot box (diffuse ends) and the glossy box (glossy-lobe continuations).
//! - The whole `--backend gpu` driver (cache built on the GPU) renders and agrees with the
//!   CPU hybrid within the cache's bias.

mod common;
mod gpu_common;

use std::sync::Arc;

use rayflow::cpu_session::{scene_resources, CpuSession};
use rayflow::gi::cache::IrradianceCache;
use rayflow::integrators;
use rayflow::pipeline::gpu::GpuOptions;
use rayflow::render::{render_passes, Budget, RenderOptions, Resume};
use rayflow::render_cache::{build_cache, CacheBuildOptions};
use rayflow::render_hybrid::gpu::render_with_cache;
use rayflow::scenes::Scene;

const GLOSSY: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/scenes/data/cornell_glossy/scene.toml"
);

fn load(spec: &str) -> Arc<Scene> {
    Arc::new(rayflow::scenes::load_scene(spec).expect("scene"))
}

fn opts(size: u32, spp: u32) -> RenderOptions {
    RenderOptions {
        width: size,
        height: size,
        budget: Budget::Spp(spp),
        progress: false,
        tile: 16,
    }
}

#[test]
fn gpu_hybrid_whose_lookups_all_miss_is_gpu_path_bit_for_bit() {
    let Some(ctx) = gpu_or_skip!() else { return };
    for spec in ["cornell-teapot", GLOSSY] {
        let scene = load(spec);
        let size = 24;
        let o = opts(size, 4);
        let pv = common::variant(&[]);
        let (path, _) = rayflow::render_gpu::render_on(
            ctx.clone(),
            scene.clone(),
            &pv,
            &o,
            &GpuOptions::default(),
        )
        .expect("gpu path");
        let hv = common::variant(&["integrator=hybrid"]);
        let empty = Arc::new(IrradianceCache::empty(
            integrators::lookup_kind(&hv).unwrap(),
            integrators::ward_params(&hv),
        ));
        let (res, t) = scene_resources(scene.clone(), &hv, size, size).expect("resources");
        let hybrid =
            render_with_cache(ctx.clone(), &res, t, empty, &hv, &o, &GpuOptions::default())
                .expect("gpu hybrid");
        assert!(
            hybrid.graph_text.contains("cache_lookup"),
            "{}",
            hybrid.graph_text
        );
        assert_eq!(path.film.count, hybrid.film.count);
        let differ = path
            .film
            .sum
            .iter()
            .zip(&hybrid.film.sum)
            .filter(|(a, b)| a.to_array().map(f32::to_bits) != b.to_array().map(f32::to_bits))
            .count();
        assert_eq!(
            differ,
            0,
            "{spec}: {differ} of {} pixels differ between GPU path and an all-miss GPU hybrid",
            path.film.sum.len()
        );
        assert_eq!(path.rays_traced, hybrid.rays_traced, "{spec}: rays");
    }
}

#[test]
fn gpu_hybrid_matches_cpu_hybrid_with_the_same_cache() {
    let Some(ctx) = gpu_or_skip!() else { return };
    for (spec, size) in [("cornell-teapot", 32), (GLOSSY, 32)] {
        let scene = load(spec);
        let features = scene.features();
        let v = common::variant(&["integrator=hybrid"]);
        let o = opts(size, 16);
        let (res, t) = scene_resources(scene.clone(), &v, size, size).expect("resources");
        let built = build_cache(&res, &features, &v, &CacheBuildOptions::default()).expect("cache");
        assert!(
            !built.cache.records.is_empty(),
            "{spec}: an empty cache tests nothing"
        );
        let gpu = render_with_cache(
            ctx.clone(),
            &res,
            t,
            built.cache.clone(),
            &v,
            &o,
            &GpuOptions::default(),
        )
        .expect("gpu hybrid");
        let graph = integrators::build_hybrid_graph(&features, &v, built.cache.clone(), None)
            .expect("graph");
        let mut session = CpuSession::new(res, (size, size), t, graph, &v);
        let cpu = render_passes(&mut session, &o, &Resume::default()).expect("cpu hybrid");
        let lookups = session
            .exec
            .store
            .counter(rayflow::kernels::slots::COUNT_CACHE_LOOKUPS);
        let misses = session
            .exec
            .store
            .counter(rayflow::kernels::slots::COUNT_CACHE_MISSES);
        eprintln!(
            "{spec}: {} records, cpu lookups {lookups}, misses {misses}",
            built.cache.records.len()
        );
        // Most lookups hit, so the HYBRID continuations (not just Full) are compared.
        assert!(
            misses * 2 < lookups,
            "{spec}: {misses} of {lookups} lookups missed"
        );
        gpu_common::compare_renders(&format!("{spec} hybrid {size}x{size}"), &cpu, &gpu);
    }
}

#[test]
fn backend_gpu_hybrid_builds_its_cache_on_the_gpu_and_renders() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    let scene = load("cornell-teapot");
    let size = 32;
    let o = opts(size, 16);
    let gv = common::variant(&["integrator=hybrid", "backend=gpu"]);
    let gpu = rayflow::render_hybrid::render_hybrid(scene.clone(), &gv, &o).expect("gpu hybrid");
    assert_eq!(gpu.report.backend, "gpu");
    assert!(!gpu.built.cache.records.is_empty());
    assert_eq!(gpu.report.bad_samples, 0);
    let cv = common::variant(&["integrator=hybrid"]);
    let cpu = rayflow::render_hybrid::render_hybrid(scene, &cv, &o).expect("cpu hybrid");
    // Different caches (GPU gather and no miss passes on the GPU), same estimator: the
    // image means agree within the cache's bias (1.5 % each) plus 4 sigma.
    let (c, g) = (
        gpu_common::stats(&cpu.report),
        gpu_common::stats(&gpu.report),
    );
    let p = c.len() as f64;
    let mean_c = c.iter().map(|x| x.0).sum::<f64>() / p;
    let mean_g = g.iter().map(|x| x.0).sum::<f64>() / p;
    let sigma = (c.iter().chain(&g).map(|x| x.1).sum::<f64>() / (p * p)).sqrt();
    eprintln!(
        "backend gpu hybrid: {} records (cpu {}), mean luminance {mean_g:.5} vs cpu {mean_c:.5}, sigma {sigma:.2e}",
        gpu.built.cache.records.len(),
        cpu.built.cache.records.len()
    );
    assert!(
        (mean_g - mean_c).abs() <= 0.03 * mean_c + 4.0 * sigma,
        "GPU-built hybrid mean {mean_g:.5} vs CPU {mean_c:.5}"
    );
}
