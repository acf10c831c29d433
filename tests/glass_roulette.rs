//! Russian roulette inside glass, on the CPU and the GPU: the camera looks through three parallel glass
//! panes (η = 1.5) at an emitter of radiance 1 that ends the paths it is hit by. With the
//! roulette from bounce 3 (the test's setting; the default is 5) a camera path is inside the second pane at its third
//! bounce and inside the third at its fifth, each time with a throughput of 1/η² = 0.44: the
//! radiance compressed into the glass, not energy lost. The roulette judges throughput ×
//! eta_scale (kernels/src/material.rs survival_probability), so those paths survive like
//! paths outside.
//!
//! Checked against the same scene, seed and samples without roulette: the mean luminance
//! agrees within 4 standard errors (the roulette is unbiased), and the per-pixel variance of
//! the mean (from the odd/even sample halves; every pixel sees the emitter through the
//! glass) is at most `MAX_VARIANCE_RATIO` times the roulette-off one. What is left of it is
//! the 0.95 survival cap at each of the bounces 3 to 6 and the Fresnel reflections.
//!
//! The GPU backend (lavapipe in CI) is held to the same bounds with its own renders, and its
//! roulette-on render to the CPU's at the same seed (tests/gpu_render.rs's bound, equal
//! paths and rays within 2 %: the GPU's roulette ends the same paths).

mod common;
mod gpu_common;

use gpu_common::render_on;
use rayflow::pipeline::gpu::GpuOptions;
use rayflow::render::{render, RenderReport};

const SIZE: u32 = 24;
const SPP: u32 = 64;
/// Roulette-on over roulette-off per-pixel variance. Measured at this size and sample
/// count: 2.2 at this seed (2.0 to 2.3 at seeds 1 to 4 and 9) with throughput × eta_scale;
/// 12.0 judged by throughput alone (the paths inside the second pane survived with 0.44,
/// and the survivors' 2.25-fold weight made every later end cost more).
const MAX_VARIANCE_RATIO: f64 = 3.5;

/// The scene: tests/data/glass_panes.toml.
const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/glass_panes.toml");

fn variant(sets: &[&str]) -> rayflow::config::Variant {
    // Roulette from bounce 3, so that it judges paths inside the second and third panes.
    let mut all = vec!["seed=5", "path.rr_start_depth=3"];
    all.extend_from_slice(sets);
    common::variant(&all)
}

fn cpu_render(sets: &[&str]) -> RenderReport {
    let o = common::spp_options(SIZE, SIZE, SPP);
    let r = render(common::scene_arc(SCENE), &variant(sets), &o).expect("render");
    assert_eq!(r.bad_samples, 0);
    r
}

fn gpu_render(
    ctx: &std::sync::Arc<rayflow::pipeline::gpu::GpuContext>,
    sets: &[&str],
) -> RenderReport {
    let o = common::spp_options(SIZE, SIZE, SPP);
    let (r, _) = render_on(
        ctx.clone(),
        common::scene_arc(SCENE),
        &variant(sets),
        &o,
        &GpuOptions::default(),
    )
    .expect("gpu render");
    assert_eq!(r.backend, "gpu");
    assert_eq!(r.bad_samples, 0);
    r
}

fn lum(p: [f32; 3]) -> f64 {
    0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64
}

/// Mean over the pixels of the variance of a pixel's mean luminance, (L_odd − L_even)² / 4.
fn mean_pixel_variance(r: &RenderReport) -> f64 {
    let (odd, even) = r.film.odd_even_images();
    odd.data
        .iter()
        .zip(&even.data)
        .map(|(&o, &e)| (lum(o) - lum(e)).powi(2) / 4.0)
        .sum::<f64>()
        / odd.data.len() as f64
}

fn mean_luminance(r: &RenderReport) -> f64 {
    let img = r.film.image();
    img.data.iter().map(|&p| lum(p)).sum::<f64>() / img.data.len() as f64
}

/// The mean luminance of `on` (default roulette) and `off` (none) within 4 standard errors,
/// and the per-pixel variance ratio within `MAX_VARIANCE_RATIO`.
fn check(what: &str, on: &RenderReport, off: &RenderReport) {
    let (m_on, m_off) = (mean_luminance(on), mean_luminance(off));
    let se = (common::mean_luminance_stderr(on).powi(2)
        + common::mean_luminance_stderr(off).powi(2))
    .sqrt();
    let (v_on, v_off) = (mean_pixel_variance(on), mean_pixel_variance(off));
    let ratio = v_on / v_off;
    eprintln!(
        "{what}: mean luminance: roulette {m_on:.5}, none {m_off:.5} (se {se:.2e}); per-pixel \
         variance {v_on:.3e} vs {v_off:.3e}: ratio {ratio:.3}; rays traced {} vs {}",
        on.rays_traced, off.rays_traced
    );
    // Six interfaces at 4 % Fresnel reflection each: most light comes through.
    assert!(m_off > 0.6 && m_off < 0.9, "{what}: mean luminance {m_off}");
    assert!(
        (m_on - m_off).abs() <= 4.0 * se,
        "{what}: roulette on {m_on} vs off {m_off}: more than 4 standard errors ({se:.3e}) apart"
    );
    assert!(
        ratio <= MAX_VARIANCE_RATIO,
        "{what}: the roulette's per-pixel variance is {ratio:.3}x the roulette-off one (bound \
         {MAX_VARIANCE_RATIO}): paths inside glass are ended too eagerly"
    );
    // The roulette still ends paths.
    assert!(on.rays_traced < off.rays_traced, "{what}: rays traced");
}

#[test]
fn roulette_inside_glass_is_unbiased_and_adds_little_variance() {
    check("cpu", &cpu_render(&[]), &cpu_render(&["path.rr=false"]));
}

#[test]
fn gpu_roulette_inside_glass_matches_the_cpu() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let on = gpu_render(&ctx, &[]);
    check("gpu", &on, &gpu_render(&ctx, &["path.rr=false"]));
    gpu_common::compare_renders("glass panes, roulette", &cpu_render(&[]), &on);
}
