//! The hybrid judged as a user judges it, on the CPU and on the GPU (lavapipe): against
//! the independent references of ../shared/reference (Mitsuba 3) and against the furnace's
//! analytic answer, looking at the worst pixel as well as the mean.
//!
//! - No speck: the largest single-pixel relative squared error of `hybrid` is no more than
//!   that of `path` at the same sample count, and its relMSE is below path's.
//! - The mean luminance agrees with the reference within three standard errors plus a
//!   small bound on the cache's bias.
//! - Cache furnace: every record's irradiance lies within its own estimated error of the
//!   analytic 2π (albedo 0.5, Le 1: L = 2 everywhere), and every pixel of the hybrid image
//!   within a statistical bound of L = 2.
//! - No record may extrapolate beyond [0, 2E] within its influence sphere, on a scene with
//!   creases and thin faceted parts (what left specks on the flat-shaded Conference room).

mod common;
mod gpu_common;

use std::sync::Arc;

use rayflow::image_io::{read_exr, RgbImage};
use rayflow::metrics::{rel_mse, worst_pixel};
use rayflow::render::RenderReport;
use rayflow::render_cache::BuiltCache;

/// The shared reference `file` at `size`² (box-downsampled from 256²).
fn reference(file: &str, size: u32) -> Option<RgbImage> {
    let p = common::shared_file(&format!("reference/{file}"))?;
    let r = read_exr(&p).expect("reference");
    Some(common::downsample(&r, r.width / size))
}

fn render(scene: &str, sets: &[&str], size: u32, spp: u32) -> RenderReport {
    rayflow::render::render(
        common::scene_arc(scene),
        &common::variant(sets),
        &common::spp_options(size, size, spp),
    )
    .expect("render")
}

/// `hybrid` against `path` at the same samples and against the reference: lower relMSE, a
/// worst pixel no worse than path's, the mean within the bias bound plus 3 sigma.
fn assert_hybrid_beats_path(what: &str, hybrid: &RenderReport, path: &RenderReport, r: &RgbImage) {
    let (h, p) = (hybrid.film.image(), path.film.image());
    let (eh, ep) = (rel_mse(&h, r), rel_mse(&p, r));
    let (wh, wp) = (worst_pixel(&h, r), worst_pixel(&p, r));
    let (lh, lr) = (h.mean_luminance(), r.mean_luminance());
    // The cache's interpolation may bias the mean a little (0.03 % on the Cornell box at
    // 256², see docs/hybrid.md); 0.5 % bounds it at these small films.
    let tol = 0.005 * lr + 3.0 * common::mean_luminance_stderr(hybrid);
    eprintln!(
        "{what}: hybrid relMSE {eh:.3e} worst pixel {:?} {:.3e}; path {ep:.3e} worst {:?} {:.3e}; mean {lh:.5} vs {lr:.5} (tolerance {tol:.5})",
        (wh.0, wh.1),
        wh.2,
        (wp.0, wp.1),
        wp.2
    );
    assert!(eh < ep, "{what}: hybrid relMSE {eh:.3e} ≥ path's {ep:.3e}");
    // Pixels on the light's edge err the same in both (the camera's jitter over a partly
    // covered emitter): 10 % slack; a speck is hundreds of times path's worst.
    assert!(
        wh.2 <= 1.1 * wp.2,
        "{what}: hybrid's worst pixel ({}, {}) has relative squared error {:.3e}, path's worst {:.3e}",
        wh.0,
        wh.1,
        wh.2,
        wp.2
    );
    assert!(
        (lh - lr).abs() < tol,
        "{what}: mean luminance {lh:.5}, reference {lr:.5}"
    );
}

const SIZE: u32 = 64;
const SPP: u32 = 32;

/// `hybrid` against `path` on `backend` at equal samples, on both Cornell references.
fn hybrid_beats_path_on_the_cornell_references(backend: &str) {
    let backend_key = format!("backend={backend}");
    for (scene, file) in [
        ("cornell-teapot", "cornell_teapot_256_ref.exr"),
        ("cornell", "cornell_256_ref.exr"),
    ] {
        let Some(r) = reference(file, SIZE) else {
            return;
        };
        let h = render(scene, &["integrator=hybrid", &backend_key], SIZE, SPP);
        let p = render(scene, &["integrator=path", &backend_key], SIZE, SPP);
        assert_eq!(h.backend, backend);
        let what = format!("{backend} {scene} {SIZE}² {SPP} spp");
        assert_hybrid_beats_path(&what, &h, &p, &r);
    }
}

#[test]
fn cpu_hybrid_beats_path_on_the_cornell_references_worst_pixel_included() {
    hybrid_beats_path_on_the_cornell_references("cpu");
}

#[test]
fn gpu_hybrid_beats_path_on_the_cornell_references_worst_pixel_included() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    hybrid_beats_path_on_the_cornell_references("gpu");
}

/// The hand-off to path makes the hybrid converge: with `cache.path_from` at 4 samples a
/// 64-sample render is nearly all path samples, and its mean agrees with the reference as
/// closely as path's does; without it the cache's answer stays in every sample.
#[test]
fn the_hand_off_to_path_converges_to_the_reference() {
    let Some(r) = reference("cornell_teapot_256_ref.exr", 32) else {
        return;
    };
    let sets = ["integrator=hybrid", "backend=cpu", "cache.path_from=4"];
    let h = render("cornell-teapot", &sets, 32, 64);
    let p = render(
        "cornell-teapot",
        &["integrator=path", "backend=cpu"],
        32,
        64,
    );
    let (eh, ep) = (rel_mse(&h.film.image(), &r), rel_mse(&p.film.image(), &r));
    eprintln!("hand-off at 4 of 64 samples: relMSE {eh:.3e}, path {ep:.3e}");
    // 60 of the 64 samples are path's: the error is path's (its samples are independent of
    // the path render's only through the cache's four), within a factor that covers noise.
    assert!(
        eh < 1.3 * ep,
        "hybrid with hand-off {eh:.3e}, path {ep:.3e}"
    );
    let tol = 0.003 * r.mean_luminance() + 3.0 * common::mean_luminance_stderr(&h);
    let (lh, lr) = (h.film.image().mean_luminance(), r.mean_luminance());
    assert!((lh - lr).abs() < tol, "mean {lh:.5} vs {lr:.5}");
}

/// After a hand-off the image weighs the cache's samples and path tracing's by their
/// estimated errors (rayflow::film): on the reference it is at least as close as the plain
/// mean of all samples, and as close as the better of the two estimates alone (within the
/// weights' own estimation noise), on the CPU's one graph and the GPU's two sessions.
fn the_hand_off_weighs_the_two_estimates(backend: &str) {
    let Some(r) = reference("cornell_teapot_256_ref.exr", SIZE) else {
        return;
    };
    let backend_key = format!("backend={backend}");
    let sets = ["integrator=hybrid", &backend_key, "cache.path_from=16"];
    let h = render("cornell-teapot", &sets, SIZE, 48);
    let tail = h
        .film
        .handed_off
        .as_ref()
        .expect("the samples after the hand-off");
    assert_eq!(tail.from, 16);
    assert!(
        tail.film.count.iter().all(|&c| c == 32),
        "{backend}: 32 samples after"
    );
    let weighted = rel_mse(&h.film.image(), &r);
    let plain = rel_mse(&h.film.plain_image(), &r);
    let cache_only = rel_mse(&h.film.before(tail).image(), &r);
    let path_only = rel_mse(&tail.film.image(), &r);
    eprintln!(
        "{backend}: weighted {weighted:.3e}, plain mean {plain:.3e}, cache samples alone {cache_only:.3e}, path samples alone {path_only:.3e}"
    );
    assert!(
        weighted <= plain,
        "{backend}: weighted {weighted:.3e} > plain mean {plain:.3e}"
    );
    assert!(
        weighted <= 1.1 * cache_only.min(path_only),
        "{backend}: weighted {weighted:.3e}, the better estimate alone {:.3e}",
        cache_only.min(path_only)
    );

    // A cache with Ward's accuracy at 3 (default 0.4), without the reliability
    // test: an interpolation error that all 128 samples before the hand-off repeat. With
    // 512 samples after it the error stands out of both halves' noise, and the weights let
    // it fade where the plain mean keeps a fifth of it.
    let coarse = [
        "integrator=hybrid",
        &backend_key,
        "cache.path_from=128",
        "cache.accuracy=3",
        "cache.max_rel_error=0",
    ];
    let Some(r) = reference("cornell_teapot_256_ref.exr", 32) else {
        return;
    };
    let h = render("cornell-teapot", &coarse, 32, 128 + 512);
    let tail = h
        .film
        .handed_off
        .as_ref()
        .expect("the samples after the hand-off");
    let weighted = rel_mse(&h.film.image(), &r);
    let plain = rel_mse(&h.film.plain_image(), &r);
    let cache_only = rel_mse(&h.film.before(tail).image(), &r);
    let path_only = rel_mse(&tail.film.image(), &r);
    eprintln!(
        "{backend}, coarse cache: weighted {weighted:.5e}, plain mean {plain:.5e}, cache samples alone {cache_only:.5e}, path samples alone {path_only:.5e}"
    );
    assert!(
        weighted < plain.min(path_only),
        "{backend}, coarse cache: weighted {weighted:.3e}, plain mean {plain:.3e}, path samples alone {path_only:.3e}"
    );
}

#[test]
fn cpu_the_hand_off_weighs_the_two_estimates() {
    the_hand_off_weighs_the_two_estimates("cpu");
}

#[test]
fn gpu_the_hand_off_weighs_the_two_estimates() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    the_hand_off_weighs_the_two_estimates("gpu");
}

/// The furnace (albedo 0.5, Le 1, L = 2 everywhere): a record holds the indirect part of
/// its irradiance (the emitter it sees directly is light-sampled at the shading point), so
/// π·(2 − 1) = π; each within 4 of its own estimated standard errors (plus float slack).
/// Every pixel of a hybrid render (Le + sampled direct 0.5 + Kd/π·E 0.5 = 2) within
/// 6 sigma of 2 (sigma from the pixel's odd/even halves, floored at 0.01).
fn assert_furnace(what: &str, built: &BuiltCache, report: &RenderReport) {
    let want = std::f32::consts::PI;
    assert!(built.cache.records.len() > 20, "{what}: records");
    let mut worst = 0.0f32;
    for r in &built.cache.records {
        let e = r.irradiance().x;
        let bound = 4.0 * r.rel_error() * e + 2e-3 * want;
        worst = worst.max((e - want).abs() / bound);
        assert!(
            (e - want).abs() <= bound,
            "{what}: record at {:?}: E {e} vs π, rel error {}",
            r.position(),
            r.rel_error()
        );
    }
    // Pixels are independent estimates of 2 (each has its own scramble): the image mean
    // within 4 standard errors, and no pixel beyond 6 robust sigmas (1.4826 × the median
    // absolute deviation, which one speck cannot inflate as it would the variance).
    let v: Vec<f64> = report
        .film
        .image()
        .data
        .iter()
        .map(|p| p[1] as f64)
        .collect();
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let mut dev: Vec<f64> = v.iter().map(|x| (x - 2.0).abs()).collect();
    dev.sort_by(f64::total_cmp);
    let sigma = 1.4826 * dev[dev.len() / 2];
    let worst_pixel = dev[dev.len() - 1];
    eprintln!(
        "{what}: {} records, worst |E − π| / bound {worst:.2}; image mean {mean:.5} ± {:.1e}, worst pixel off by {worst_pixel:.4} (robust sigma {sigma:.4})",
        built.cache.records.len(),
        (var / n).sqrt()
    );
    assert!(
        (mean - 2.0).abs() <= 4.0 * (var / n).sqrt() + 1e-4,
        "{what}: image mean {mean} vs 2"
    );
    assert!(
        sigma < 0.1,
        "{what}: robust sigma {sigma} too loose to mean anything"
    );
    assert!(
        worst_pixel <= 6.0 * sigma,
        "{what}: a pixel is off by {worst_pixel}, {:.1} robust sigmas",
        worst_pixel / sigma
    );
}

#[test]
fn cache_furnace_on_the_cpu() {
    let scene = common::scene_arc("furnace");
    let v = common::variant(&["integrator=hybrid", "backend=cpu", "cache.gather_rr=false"]);
    let o = common::spp_options(16, 16, 16);
    let out = rayflow::render::render_outcome(scene, &v, &o).expect("hybrid");
    assert_furnace(
        "cpu furnace",
        &out.cache.as_ref().unwrap().built,
        &out.report,
    );
}

#[test]
fn cache_furnace_on_the_gpu() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    let scene = common::scene_arc("furnace");
    let v = common::variant(&["integrator=hybrid", "backend=gpu", "cache.gather_rr=false"]);
    let o = common::spp_options(16, 16, 16);
    let out = rayflow::render::render_outcome(scene, &v, &o).expect("hybrid");
    assert_eq!(out.report.backend, "gpu");
    assert_furnace(
        "gpu furnace",
        &out.cache.as_ref().unwrap().built,
        &out.report,
    );
}

/// A box standing on a floor and a flat-shaded pillar: gather rays from the floor beside
/// them graze the walls at nearly zero distance, the gradient estimate's worst case.
const CREASES: &str = r#"
[camera]
eye = [0.0, 0.6, 1.6]
target = [0.0, 0.15, 0.0]
vfov = 40
[film]
width = 48
height = 48
[[mesh]]
shape = "box"
min = [-2.0, -0.1, -2.0]
max = [2.0, 0.0, 2.0]
material = "floor"
[[mesh]]
shape = "box"
min = [-0.3, 0.0, -0.3]
max = [0.0, 0.3, 0.0]
material = "floor"
[[mesh]]
shape = "sphere"
center = [0.3, 0.15, 0.1]
radius = 0.08
segments = 8
rings = 4
smooth = false
material = "floor"
[material.floor]
kd = [0.7, 0.7, 0.7]
[[light]]
type = "quad"
corner = [-0.5, 1.5, -0.5]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, 0.0, 1.0]
radiance = [5.0, 5.0, 5.0]
"#;

fn assert_bounded_extrapolation(what: &str, built: &BuiltCache, accuracy: f32) {
    let mut steep = 0;
    for r in &built.cache.records {
        for c in 0..3 {
            let reach = r.trans_grad(c).length() * accuracy * r.radius();
            assert!(
                reach <= r.irradiance()[c].max(0.0) * (1.0 + 1e-4) + 1e-9,
                "{what}: record at {:?} (harmonic distance {}, radius {}) extrapolates by {reach} from E {}",
                r.position(),
                r.harmonic_distance(),
                r.radius(),
                r.irradiance()[c]
            );
            if reach > 0.5 * r.irradiance()[c] {
                steep += 1;
            }
        }
    }
    eprintln!(
        "{what}: {} records, {steep} channels at more than half the bound",
        built.cache.records.len()
    );
}

#[test]
fn no_record_extrapolates_past_twice_its_irradiance_cpu_and_gpu() {
    use rayflow::pipeline::gpu::GpuOptions;
    use rayflow::render_cache::{build_cache, CacheBuildOptions};
    let scene = Arc::new(common::load_scene_text("creases", CREASES));
    let v = common::variant(&["backend=cpu"]);
    let (res, _) =
        rayflow::render_cache::scene_resources(scene.clone(), &v, 48, 48).expect("resources");
    let o = CacheBuildOptions::default();
    let cpu = build_cache(&res, &scene.features(), &v, &o).expect("cpu cache");
    assert_bounded_extrapolation("cpu", &cpu, v.cache.accuracy);
    let Some(ctx) = gpu_or_skip!() else { return };
    let gpu =
        rayflow::render_cache::gpu::build_cache_gpu(ctx, &res, &v, &o, &GpuOptions::default(), 1)
            .expect("gpu cache");
    assert_bounded_extrapolation("gpu", &gpu, v.cache.accuracy);
}
