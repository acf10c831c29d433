//! The hybrid integrator on the GPU executor: shade and material with HYBRID
//! (kernels/src/shade.wgsl, material.wgsl, the glossy-lobe functions of bsdf.wgsl).
//!
//! - With a cache whose every lookup misses, the GPU hybrid film is the GPU path film bit
//!   for bit (the `Full` continuation keeps path's expressions exactly, as on the CPU).
//! - With the same CPU-built cache, the GPU hybrid render agrees with the CPU hybrid render
//!   (same seed, same samples) within tests/gpu_render.rs's statistical bound, on the
//!   teapot box (diffuse ends) and the glossy box (glossy-lobe continuations).
//! - The whole `--backend gpu` driver (cache built on the GPU) renders and agrees with the
//!   CPU hybrid within the cache's bias.
//! - Adaptive hybrid on the GPU (the adaptive GPU driver over a session of the hybrid graph
//!   with the cache uploaded) against adaptive hybrid on the CPU with the same cache and
//!   seed: the same sample map, images within the statistical bound; and the whole
//!   `--backend gpu` driver with `adaptive.enabled` renders, with its sample map.

mod common;
mod gpu_common;

use std::sync::Arc;

use rayflow::cpu_session::{scene_resources, CpuSession};
use rayflow::gi::cache::IrradianceCache;
use rayflow::integrators;
use rayflow::pipeline::gpu::GpuOptions;
use rayflow::render::{render_passes, RenderOptions, Resume, Target};
use rayflow::render_cache::{build_cache, CacheBuildOptions};

#[test]
fn gpu_hybrid_whose_lookups_all_miss_is_gpu_path_bit_for_bit() {
    let Some(ctx) = gpu_or_skip!() else { return };
    for spec in ["cornell-teapot", common::GLOSSY_BOX] {
        let scene = common::scene_arc(spec);
        let size = 24;
        let o = common::spp_options(size, size, 4);
        let pv = common::variant(&[]);
        let (path, _) =
            gpu_common::render_on(ctx.clone(), scene.clone(), &pv, &o, &GpuOptions::default())
                .expect("gpu path");
        let hv = common::variant(&["integrator=hybrid"]);
        let empty = Arc::new(IrradianceCache::empty(
            hv.cache.lookup,
            integrators::ward_params(&hv),
        ));
        let target = gpu_common::target(&ctx, &GpuOptions::default());
        let hybrid = common::render_with_cache(&target, &scene, empty, &hv, &o).report;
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
    for (spec, size) in [("cornell-teapot", 32), (common::GLOSSY_BOX, 32)] {
        let scene = common::scene_arc(spec);
        let features = scene.features();
        let v = common::variant(&["integrator=hybrid"]);
        let o = common::spp_options(size, size, 16);
        let (res, t) = scene_resources(scene.clone(), &v, size, size).expect("resources");
        let built = build_cache(&res, &features, &v, &CacheBuildOptions::default()).expect("cache");
        assert!(
            !built.cache.records.is_empty(),
            "{spec}: an empty cache tests nothing"
        );
        let target = gpu_common::target(&ctx, &GpuOptions::default());
        let gpu = common::render_with_cache(&target, &scene, built.cache.clone(), &v, &o).report;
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
    let scene = common::scene_arc("cornell-teapot");
    let size = 32;
    let o = common::spp_options(size, size, 16);
    let gv = common::variant(&["integrator=hybrid", "backend=gpu"]);
    let gpu = rayflow::render::render_outcome(scene.clone(), &gv, &o).expect("gpu hybrid");
    assert_eq!(gpu.report.backend, "gpu");
    assert!(!gpu.cache.as_ref().unwrap().built.cache.records.is_empty());
    assert_eq!(gpu.report.bad_samples, 0);
    let cv = common::variant(&["integrator=hybrid"]);
    let cpu = rayflow::render::render_outcome(scene, &cv, &o).expect("cpu hybrid");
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
        gpu.cache.as_ref().unwrap().built.cache.records.len(),
        cpu.cache.as_ref().unwrap().built.cache.records.len()
    );
    assert!(
        (mean_g - mean_c).abs() <= 0.03 * mean_c + 4.0 * sigma,
        "GPU-built hybrid mean {mean_g:.5} vs CPU {mean_c:.5}"
    );
}

/// Adaptive hybrid settings: tiles of 8 (16 of them at 32x32), TMAX 6, epsilon 0.02.
fn adaptive_hybrid_variant(backend: &str) -> rayflow::config::Variant {
    common::variant(&[
        "integrator=hybrid",
        "seed=17",
        &format!("backend={backend}"),
        "adaptive.enabled=true",
        "adaptive.tile=8",
        "adaptive.tmax=6",
        "adaptive.rays_per_pixel=2",
        "adaptive.min_passes=2",
        "adaptive.epsilon=0.02",
    ])
}

/// Adaptive hybrid (cornell 32x32, tiles of 8, TMAX 6 of 16, spp cap 64, epsilon 0.02) for
/// seed 17 with one CPU-built cache, on the CPU (render_adaptive::render_graph over the
/// hybrid graph) and on the GPU (render_adaptive_with_cache): the scheduler sees the
/// statistics of each tile's film, so the sample maps agree pixel for pixel unless a
/// tile's error lies within float rounding of epsilon on one backend only; the images
/// agree within compare_renders' bound.
#[test]
fn gpu_adaptive_hybrid_matches_cpu_adaptive_hybrid_with_the_same_cache() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = common::scene_arc("cornell");
    let features = scene.features();
    let size = 32;
    let o = RenderOptions {
        tile: 8,
        ..common::spp_options(size, size, 64)
    };
    let v = adaptive_hybrid_variant("cpu");
    let (res, t) = scene_resources(scene.clone(), &v, size, size).expect("resources");
    let built = build_cache(&res, &features, &v, &CacheBuildOptions::default()).expect("cache");
    assert!(
        !built.cache.records.is_empty(),
        "an empty cache tests nothing"
    );
    let target = gpu_common::target(&ctx, &GpuOptions::default());
    let mut out = common::render_with_cache(&target, &scene, built.cache.clone(), &v, &o);
    let (gpu, info) = (
        out.adaptive.expect("gpu adaptive hybrid"),
        out.gpu.remove(0),
    );
    assert_eq!(gpu.report.backend, "gpu");
    assert!(
        gpu.report.graph_text.contains("cache_lookup"),
        "{}",
        gpu.report.graph_text
    );
    let cpu = rayflow::render::render_resources(
        &Target::Cpu,
        (res, t),
        Some(built.cache.clone()),
        &v,
        &o,
        &Resume::default(),
    )
    .expect("cpu adaptive hybrid")
    .adaptive
    .expect("the adaptive report");
    let (min, max) = gpu_common::assert_same_sample_maps("adaptive hybrid", &cpu, &gpu);
    eprintln!(
        "adaptive hybrid: {} records; cpu {} passes, {} converged, {} capped, spp {min}..{max}; gpu {} passes, {} converged, {} capped, pool {}",
        built.cache.records.len(),
        cpu.passes,
        cpu.converged,
        cpu.capped,
        gpu.passes,
        gpu.converged,
        gpu.capped,
        info.pool
    );
    assert!(
        cpu.converged > 0 && cpu.capped > 0,
        "tiles converge and tiles cap"
    );
    assert_eq!(cpu.passes, gpu.passes);
    let counted: u64 = gpu.report.film.count.iter().map(|&c| c as u64).sum();
    let mapped: u64 = gpu.sample_map.iter().map(|&c| c as u64).sum();
    assert_eq!(counted, mapped, "the film counts the sample map's samples");
    gpu_common::compare_renders(
        &format!("adaptive hybrid {size}x{size}"),
        &cpu.report,
        &gpu.report,
    );
}

#[test]
fn backend_gpu_adaptive_hybrid_renders_with_a_sample_map() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    let scene = common::scene_arc("cornell");
    let size = 32;
    let o = RenderOptions {
        tile: 8,
        ..common::spp_options(size, size, 32)
    };
    let v = adaptive_hybrid_variant("gpu");
    let out = rayflow::render::render_outcome(scene, &v, &o)
        .expect("adaptive hybrid on the GPU no longer errors");
    assert_eq!(out.report.backend, "gpu");
    assert!(!out.cache.as_ref().unwrap().built.cache.records.is_empty());
    assert_eq!(out.report.bad_samples, 0);
    let cache = out.cache.as_ref().unwrap();
    let ad = out.adaptive.as_ref().expect("the adaptive report");
    assert_eq!(ad.sample_map.len(), (size * size) as usize);
    assert_eq!(ad.report.elapsed, out.report.elapsed);
    let counted: u64 = out.report.film.count.iter().map(|&c| c as u64).sum();
    let mapped: u64 = ad.sample_map.iter().map(|&c| c as u64).sum();
    assert_eq!(counted, mapped);
    assert!(ad.sample_map.iter().all(|&n| (2..=32).contains(&n)));
    assert!(
        out.report.elapsed.as_secs_f64() >= cache.seconds,
        "elapsed includes the cache"
    );
    eprintln!(
        "backend gpu adaptive hybrid: {} records, {} passes, {} converged, {} capped, spp {:.2}",
        cache.built.cache.records.len(),
        ad.passes,
        ad.converged,
        ad.capped,
        out.report.spp
    );
}
