//! The render matrix through the one dispatch (`render::render_outcome`): every integrator
//! (`path`, `direct`, `direct+cache`, `hybrid`), plain and adaptive, on the CPU and on the
//! GPU (lavapipe here) over one and two logical devices, renders the Cornell box at 32x32, 32 samples per pixel (adaptive: at most).
//!
//! - One and two devices give the same film, bit for bit.
//! - The GPU's image is the CPU's at the same seed within float rounding, pixel by pixel
//!   (relative 1e-4): a path whose roulette or lobe choice a last-bit difference flips may
//!   leave a pixel apart, at most 2 % of them. `direct+cache` and `hybrid` build their
//!   caches on each backend (the GPU's on the GPU), so this also holds their records to the
//!   CPU's within rounding wherever a lookup lands.
//! - `path` and `direct` trace the same number of paths on both.
//! - `direct+cache` adaptive is refused (tests/combinations.rs).

mod common;
mod gpu_common;

use rayflow::pipeline::gpu::ContextOptions;
use rayflow::render::{render_outcome, RenderOutcome, RenderReport};
use rayflow::setup::Setup;

/// Film width and height.
const SIZE: u32 = 32;
const PIXELS: usize = (SIZE * SIZE) as usize;

const QUICK: [&str; 7] = [
    "adaptive.epsilon=0.1",
    "cache.sectors_theta=4",
    "cache.sectors_phi=12",
    "adaptive.tmax=6",
    "adaptive.rays_per_pixel=2",
    "adaptive.min_passes=2",
    "adaptive.tile=8",
];

fn outcome(integrator: &str, adaptive: bool, backend: &str, gpus: u32) -> RenderOutcome {
    let mut sets: Vec<String> = QUICK.iter().map(|s| s.to_string()).collect();
    sets.push(format!("integrator=\"{integrator}\""));
    sets.push(format!("backend=\"{backend}\""));
    sets.push(format!("gpus=\"{gpus}\""));
    sets.push("seed=41".into());
    sets.push(format!("adaptive.enabled={adaptive}"));
    let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
    let v = common::variant(&sets);
    render_outcome(
        common::scene_arc("cornell"),
        &v,
        &common::spp_options(SIZE, SIZE, 32),
    )
    .unwrap_or_else(|e| panic!("{integrator}, adaptive {adaptive}, {backend} x{gpus}: {e:#}"))
}

/// Pixels whose means differ by more than float rounding (relative 1e-4 of the larger,
/// plus 1e-6 absolute).
fn pixels_beyond_rounding(a: &RenderReport, b: &RenderReport) -> usize {
    let (ia, ib) = (a.film.image(), b.film.image());
    ia.data
        .iter()
        .zip(&ib.data)
        .filter(|(p, q)| {
            p.iter()
                .zip(q.iter())
                .any(|(x, y)| (x - y).abs() > 1e-4 * x.abs().max(y.abs()) + 1e-6)
        })
        .count()
}

#[test]
fn every_integrator_plain_and_adaptive_on_cpu_and_one_or_two_gpus() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    // Two devices on one adapter: the second is a logical device.
    let mut setup = Setup::default();
    setup.context = ContextOptions {
        logical_devices: true,
        ..setup.context
    };
    rayflow::setup::install(setup);
    for integrator in ["path", "direct", "direct+cache", "hybrid"] {
        for adaptive in [false, true] {
            if integrator == "direct+cache" && adaptive {
                continue;
            }
            let what = format!("{integrator}, adaptive {adaptive}");
            let cpu = outcome(integrator, adaptive, "cpu", 1);
            let one = outcome(integrator, adaptive, "gpu", 1);
            let two = outcome(integrator, adaptive, "gpu", 2);
            gpu_common::assert_same_film_bits(
                &format!("{what}: 1 and 2 GPUs"),
                &one.report,
                &two.report,
            );
            if let (Some(a), Some(b)) = (&one.adaptive, &two.adaptive) {
                assert_eq!(a.sample_map, b.sample_map, "{what}: sample maps");
            }
            assert_eq!(one.report.bad_samples, 0, "{what}: non-finite GPU samples");
            if let Some(a) = &cpu.adaptive {
                let (lo, hi) = (a.sample_map.iter().min(), a.sample_map.iter().max());
                assert!(
                    lo < hi,
                    "{what}: some tiles stopped early ({lo:?}..{hi:?} spp)"
                );
            }
            assert_eq!(
                cpu.report.film.count, one.report.film.count,
                "{what}: samples"
            );
            if matches!(integrator, "path" | "direct") {
                assert_eq!(cpu.report.paths, one.report.paths, "{what}: paths");
            }
            let apart = pixels_beyond_rounding(&cpu.report, &one.report);
            eprintln!("{what}: {apart} of {PIXELS} pixels beyond float rounding");
            assert!(
                apart <= PIXELS / 50,
                "{what}: {apart} pixels beyond float rounding of the CPU's"
            );
        }
    }
}

/// The GPU hybrid hands its samples from `cache.path_from` on to path tracing's own graph
/// (`session::HandOff`); the CPU keeps one graph, whose lookup schedule stops looking the
/// cache up there. Both take the same samples, so the images agree within float rounding.
#[test]
fn the_gpu_hybrids_hand_off_to_path_tracing_matches_the_cpus_one_graph() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    let render = |backend: &str| {
        let mut sets: Vec<String> = QUICK.iter().map(|s| s.to_string()).collect();
        sets.extend([
            "integrator=\"hybrid\"".to_string(),
            format!("backend=\"{backend}\""),
            "seed=43".into(),
            "cache.path_from=6".into(),
        ]);
        let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
        render_outcome(
            common::scene_arc("cornell"),
            &common::variant(&sets),
            &common::spp_options(SIZE, SIZE, 16),
        )
        .unwrap_or_else(|e| panic!("hybrid with a hand-off at sample 6, {backend}: {e:#}"))
        .report
    };
    let (cpu, gpu) = (render("cpu"), render("gpu"));
    assert_eq!(cpu.film.count, gpu.film.count, "samples per pixel");
    assert_eq!(cpu.paths, gpu.paths, "paths");
    assert_eq!(gpu.bad_samples, 0, "non-finite GPU samples");
    let apart = pixels_beyond_rounding(&cpu, &gpu);
    assert!(
        apart <= PIXELS / 50,
        "hybrid with a hand-off: {apart} of {PIXELS} pixels beyond float rounding of the CPU's"
    );
}
