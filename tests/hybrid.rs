//! The hybrid integrator: the cache for indirect diffuse light, path tracing for
//! glossy, specular and missed lobes, light sampling at every vertex.
//!
//! - With a cache whose every lookup misses it must be `path`, bit for bit (the MIS
//!   weights and continuations reduce to path's exactly).
//! - Against the independent references: Cornell box with the teapot, and the glossy
//!   Cornell box (a glossy block and sphere; reference path-traced by rayflow on the GPU).
//! - Depth of field works in it: with a thin lens it agrees with `path` with the same lens
//!   far better than with a pinhole.

mod common;

use std::sync::Arc;

use rayflow::cpu_session::{scene_resources, CpuSession};
use rayflow::gi::cache::IrradianceCache;
use rayflow::image_io::{read_exr, RgbImage};
use rayflow::integrators;
use rayflow::metrics::rel_mse;
use rayflow::render::{Budget, RenderOptions, RenderReport};
use rayflow::scenes::Scene;

fn render(scene: Arc<Scene>, sets: &[&str], size: u32, spp: u32) -> RenderReport {
    rayflow::render::render(
        scene,
        &common::variant(sets),
        &common::spp_options(size, size, spp),
    )
    .expect("render")
}

#[test]
fn hybrid_whose_lookups_all_miss_is_path_bit_for_bit() {
    for spec in ["cornell-teapot", common::GLOSSY_BOX] {
        let scene = common::scene_arc(spec);
        let features = scene.features();
        let size = 24;
        let work: Vec<(u32, u32)> = (0..4)
            .flat_map(|s| (0..size * size).map(move |p| (p, s)))
            .collect();
        let run = |graph| {
            let v = common::variant(&[]);
            let (res, t) = scene_resources(scene.clone(), &v, size, size).expect("resources");
            let mut session = CpuSession::new(res, (size, size), t, graph, &v);
            session.trace(&work).expect("trace");
            session.film().expect("film")
        };
        let path = run(integrators::build_graph(&features, &common::variant(&[])).unwrap());
        let hv = common::variant(&["integrator=hybrid"]);
        let empty = Arc::new(IrradianceCache::empty(
            hv.cache.lookup,
            integrators::ward_params(&hv),
        ));
        let graph = integrators::build_hybrid_graph(&features, &hv, empty, None).unwrap();
        assert!(
            graph.to_text().contains("cache_lookup"),
            "{}",
            graph.to_text()
        );
        let hybrid = run(graph);
        assert_eq!(path.count, hybrid.count);
        let same = path
            .sum
            .iter()
            .zip(&hybrid.sum)
            .filter(|(a, b)| a.to_array().map(f32::to_bits) == b.to_array().map(f32::to_bits))
            .count();
        assert_eq!(
            same,
            path.sum.len(),
            "{spec}: {} of {} pixels differ between path and an all-miss hybrid",
            path.sum.len() - same,
            path.sum.len()
        );
    }
}

/// The hybrid image against a reference: relMSE below `max_rel_mse` and the mean
/// luminance within the cache's stated bias (1.5 %) plus three standard errors.
fn check_against(name: &str, r: &RenderReport, reference: &RgbImage, max_rel_mse: f64) {
    let img = r.film.image();
    let e = rel_mse(&img, reference);
    let (l, lr) = (img.mean_luminance(), reference.mean_luminance());
    let tol = 0.015 * lr + 3.0 * common::mean_luminance_stderr(r);
    eprintln!(
        "{name}: relMSE {e:.3e}, mean luminance {l:.5} vs {lr:.5} (tolerance {tol:.5}), {:.0} spp",
        r.spp
    );
    assert!(
        e < max_rel_mse,
        "{name}: relMSE {e:.3e} ≥ {max_rel_mse:.1e}"
    );
    assert!(
        (l - lr).abs() < tol,
        "{name}: mean luminance {l:.5}, reference {lr:.5}"
    );
}

#[test]
fn hybrid_matches_the_cornell_teapot_reference() {
    let Some(p) = common::shared_file("reference/cornell_teapot_256_ref.exr") else {
        return;
    };
    let reference = common::downsample(&read_exr(&p).expect("reference"), 4);
    let r = render(
        common::scene_arc("cornell-teapot"),
        &["integrator=hybrid"],
        64,
        64,
    );
    check_against("cornell-teapot hybrid 64x64", &r, &reference, 2.5e-3);
}

#[test]
fn hybrid_matches_the_glossy_cornell_reference() {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/cornell_glossy_128_ref.exr"
    );
    let reference = common::downsample(&read_exr(std::path::Path::new(p)).expect("reference"), 2);
    let r = render(
        common::scene_arc(common::GLOSSY_BOX),
        &["integrator=hybrid"],
        64,
        64,
    );
    check_against("cornell-glossy hybrid 64x64", &r, &reference, 4e-3);
}

/// The render's miss passes are opt-in (`cache.render_miss_passes`): by default none runs
/// and the misses continue as paths; asked for, they log the glossy box's misses (points
/// seen in its glossy block and sphere), gather them as records, and the image still
/// agrees with the reference.
#[test]
fn render_miss_passes_run_only_when_asked_and_keep_the_image() {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/cornell_glossy_128_ref.exr"
    );
    let reference = common::downsample(&read_exr(std::path::Path::new(p)).expect("reference"), 2);
    let run = |sets: &[&str]| {
        rayflow::render::render_outcome(
            common::scene_arc(common::GLOSSY_BOX),
            &common::variant(sets),
            &common::spp_options(64, 64, 64),
        )
        .expect("hybrid render")
    };
    let plain = run(&["integrator=hybrid"]);
    assert!(
        plain.cache.as_ref().unwrap().miss_passes.is_empty(),
        "default: no miss passes, got {}",
        plain.cache.as_ref().unwrap().miss_passes.len()
    );
    let built = plain.cache.as_ref().unwrap().built.report.records;
    assert_eq!(
        plain.cache.as_ref().unwrap().built.cache.records.len(),
        built
    );

    let with = run(&["integrator=hybrid", "cache.render_miss_passes=2"]);
    let passes = &with.cache.as_ref().unwrap().miss_passes;
    assert!(
        !passes.is_empty() && passes.len() <= 2,
        "asked for 2 miss passes, ran {}",
        passes.len()
    );
    assert!(passes[0].misses > 0, "the glossy box has misses to log");
    let added: usize = passes.iter().map(|m| m.new_records).sum();
    assert!(added > 0, "the miss passes added no records");
    assert_eq!(
        with.cache.as_ref().unwrap().built.cache.records.len(),
        with.cache.as_ref().unwrap().built.report.records + added
    );
    check_against(
        "cornell-glossy hybrid with miss passes 64x64",
        &with.report,
        &reference,
        4e-3,
    );
}

#[test]
fn depth_of_field_works_in_hybrid() {
    let lens = |aperture: f32| {
        let mut s = rayflow::scenes::load_scene("cornell-teapot").expect("scene");
        // Focused on the back wall: the teapot in front is blurred.
        s.camera.aperture = aperture;
        s.camera.focus_distance = 1350.0;
        Arc::new(s)
    };
    let size = 32;
    let path_lens = render(lens(40.0), &[], size, 512).film.image();
    let path_pinhole = render(lens(0.0), &[], size, 512).film.image();
    let hybrid_lens = render(lens(40.0), &["integrator=hybrid"], size, 128)
        .film
        .image();
    let near = rel_mse(&hybrid_lens, &path_lens);
    let far = rel_mse(&hybrid_lens, &path_pinhole);
    eprintln!("hybrid thin lens vs path thin lens {near:.3e}, vs path pinhole {far:.3e}");
    assert!(
        near * 3.0 < far,
        "hybrid with a thin lens: relMSE {near:.3e} against path with the lens, {far:.3e} against a pinhole"
    );
}

/// A time budget shorter than the cache build (what the bench's smallest budgets are on big
/// scenes) still renders one whole pass: every pixel has a sample, none is left black.
#[test]
fn time_budget_shorter_than_the_cache_still_renders_every_pixel() {
    let o = RenderOptions {
        budget: Budget::Seconds(1e-4),
        ..common::spp_options(48, 48, 1)
    };
    // 2304 pixels: more than the first batch of a time budget (1024 paths).
    for sets in [&["integrator=hybrid"][..], &["integrator=path"][..]] {
        let r = rayflow::render::render(
            common::scene_arc("cornell-teapot"),
            &common::variant(sets),
            &o,
        )
        .expect("render");
        let empty = r.film.count.iter().filter(|&&c| c == 0).count();
        assert_eq!(
            empty, 0,
            "{sets:?}: {empty} of 2304 pixels without a sample"
        );
    }
}
