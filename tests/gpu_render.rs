//! Whole images: the GPU path tracer against the CPU one with the same seed and variant.
//!
//! Bound (per image): with m the per-pixel mean luminance and v = (m_odd - m_even)^2 / 4
//! its variance estimated from the odd/even sums, the difference of the image means must lie
//! within 4 sigma, sigma^2 = (sum over pixels of v_gpu + v_cpu) / P^2; and per pixel
//! |m_gpu - m_cpu| <= 5 sqrt(v_gpu + v_cpu) + 1e-3 (1 + m_cpu) must hold for at least 98% of
//! the pixels. (With the same seed both backends draw the same samples, so the images agree
//! far more closely than this; the bound also holds for independent renders.)

mod common;
mod gpu_common;

use std::sync::Arc;

use gpu_common::render_on;
use rayflow::config::Variant;
use rayflow::pipeline::gpu::GpuOptions;
use rayflow::render::{render, Budget, RenderOptions};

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

fn run(what: &str, scene: &str, variant: Variant, o: RenderOptions) {
    run_with(what, scene, variant, o, GpuOptions::default())
}

fn run_with(what: &str, scene: &str, variant: Variant, o: RenderOptions, gpu_opts: GpuOptions) {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(rayflow::scenes::builtin(scene).unwrap().unwrap());
    let cpu = render(scene.clone(), &variant, &o).unwrap();
    let (gpu, info) = render_on(ctx, scene, &variant, &o, &gpu_opts).unwrap();
    eprintln!("{what}: {}", rayflow::render_gpu::describe(&info, &gpu));
    assert_eq!(gpu.backend, "gpu");
    gpu_common::compare_renders(what, &cpu, &gpu);
}

#[test]
fn cornell_path_32x32_16spp_matches_cpu() {
    run(
        "cornell path",
        "cornell",
        Variant {
            seed: 7,
            ..Variant::default()
        },
        opts(32, 16),
    );
}

#[test]
fn small_pool_many_batches_direct_4_shadow_rays_independent_sampler() {
    // pool 256 < 1024 pixels: four batches per pass, so the store period is the batch size.
    let v = Variant::default()
        .with_overrides(&[
            "pool.paths=256".into(),
            "shadow.rays=4".into(),
            "sampler.kind=\"independent\"".into(),
            "integrator=\"direct\"".into(),
            "seed=3".into(),
        ])
        .unwrap();
    run("cornell direct", "cornell", v, opts(32, 4));
}

#[test]
fn no_roulette_max_depth_3_teapot() {
    let v = Variant::default()
        .with_overrides(&[
            "path.rr=false".into(),
            "path.max_depth=3".into(),
            "seed=11".into(),
        ])
        .unwrap();
    run("cornell-teapot depth 3", "cornell-teapot", v, opts(24, 4));
}

#[test]
fn persistent_distributions_match_cpu() {
    for (d, name) in [
        ("persistent-static", "persistent static"),
        ("persistent-atomic", "persistent atomic"),
    ] {
        let v = Variant::default()
            .with_overrides(&[format!("traversal.distribution=\"{d}\""), "seed=5".into()])
            .unwrap();
        // Few persistent workgroups, so that each loops over many items.
        let g = GpuOptions {
            persistent_groups: 3,
            atomic_batch: 128,
            ..GpuOptions::default()
        };
        run_with(name, "cornell", v, opts(24, 4), g);
    }
}

#[test]
fn stackless_bvh_walk_matches_cpu() {
    let v = Variant {
        seed: 13,
        accel: rayflow::config::Accel::Bvh2Stackless,
        ..Variant::default()
    };
    run_with(
        "stackless",
        "cornell-teapot",
        v,
        opts(24, 4),
        GpuOptions::default(),
    );
}

/// The foundation's Cornell reference test (tests/reference.rs) on the GPU backend, small
/// enough for lavapipe: the Cornell box at 64×64 (the 256×256 reference box-filtered by 4)
/// and 32 spp. Bounds: mean luminance within 1 % + 4 sigma of the reference's, every 8×8
/// block (32×32 of the reference) within 4 % + 4 sigma, and relMSE no more than 1.5× what
/// the image's own variance (odd/even passes) predicts for an unbiased render plus the
/// reference's own error (its relMSE at 16,384 spp, about 1.9e-4 × 1024 / 16384).
#[test]
fn cornell_reference_on_the_gpu_backend() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let Some(path) = common::shared_file("reference/cornell_256_ref.exr") else {
        return;
    };
    let reference = common::downsample(&rayflow::image_io::read_exr(&path).unwrap(), 4);
    let scene = Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    let v = Variant {
        seed: 1,
        ..Variant::default()
    };
    let o = RenderOptions {
        width: reference.width,
        height: reference.height,
        ..opts(64, 32)
    };
    let (r, info) = render_on(ctx, scene, &v, &o, &GpuOptions::default()).unwrap();
    eprintln!(
        "cornell reference: {}",
        rayflow::render_gpu::describe(&info, &r)
    );
    assert_eq!(r.bad_samples, 0);
    let img = r.film.image();
    let (odd, even) = r.film.odd_even_images();
    // Per pixel and channel: variance of the mean from the odd/even pass means.
    let var: Vec<[f64; 3]> = odd
        .data
        .iter()
        .zip(&even.data)
        .map(|(o, e)| std::array::from_fn(|c| ((o[c] - e[c]) as f64).powi(2) / 4.0))
        .collect();
    let p = img.data.len() as f64;
    let predicted = img
        .data
        .iter()
        .zip(&reference.data)
        .zip(&var)
        .map(|((_, y), v)| {
            (0..3)
                .map(|c| v[c] / ((y[c] as f64).powi(2) + 0.01))
                .sum::<f64>()
        })
        .sum::<f64>()
        / (3.0 * p);
    let reference_error = 1.87e-4 * 1024.0 / 16384.0;
    let e = rayflow::metrics::rel_mse(&img, &reference);
    let lum_var: Vec<f64> = var
        .iter()
        .map(|v| gpu_common::lum([v[0] as f32, v[1] as f32, v[2] as f32]))
        .collect();
    let sigma = |idx: &mut dyn Iterator<Item = usize>| -> f64 {
        // Luminance is linear: var(lum) <= (sum of weights) * sum w var, a safe upper bound.
        idx.map(|i| lum_var[i]).sum::<f64>().sqrt()
    };
    let (lt, lr) = (img.mean_luminance(), reference.mean_luminance());
    let sig = sigma(&mut (0..img.data.len())) / p;
    eprintln!(
        "cornell on the GPU {}x{} at 32 spp: relMSE {e:.3e} (unbiased prediction {predicted:.3e}), mean luminance {lt:.6} vs {lr:.6} ({:+.3} %, sigma {:.3} %)",
        img.width,
        img.height,
        100.0 * (lt - lr) / lr,
        100.0 * sig / lr
    );
    assert!(
        (lt - lr).abs() <= 0.01 * lr + 4.0 * sig,
        "mean luminance {lt} vs reference {lr}"
    );
    let b = 8;
    for by in 0..img.height / b {
        for bx in 0..img.width / b {
            let idx: Vec<usize> = (by * b..(by + 1) * b)
                .flat_map(|y| (bx * b..(bx + 1) * b).map(move |x| (y * img.width + x) as usize))
                .collect();
            let st: f64 = idx.iter().map(|&i| gpu_common::lum(img.data[i])).sum();
            let sr: f64 = idx
                .iter()
                .map(|&i| gpu_common::lum(reference.data[i]))
                .sum();
            if sr <= 0.02 * idx.len() as f64 {
                continue;
            }
            let s = sigma(&mut idx.iter().copied());
            assert!(
                (st - sr).abs() <= 0.04 * sr + 4.0 * s,
                "block ({bx}, {by}): luminance {st:.4} vs reference {sr:.4} (sigma {s:.4})"
            );
        }
    }
    assert!(
        e <= 1.5 * predicted + reference_error,
        "relMSE {e:.3e} > 1.5 × the unbiased prediction {predicted:.3e} + the reference's own {reference_error:.1e}"
    );
}

/// A time budget shorter than one batch still finishes the first pass on the GPU: with a
/// pool of 256 paths and 2304 pixels, nine batches, every pixel with a sample.
#[test]
fn time_budget_finishes_the_first_pass() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    let v = Variant::default()
        .with_overrides(&["pool.paths=256".to_string()])
        .unwrap();
    let o = RenderOptions {
        budget: rayflow::render::Budget::Seconds(1e-6),
        ..opts(48, 1)
    };
    let (r, _) = render_on(ctx, scene, &v, &o, &GpuOptions::default()).unwrap();
    let empty = r.film.count.iter().filter(|&&c| c == 0).count();
    assert_eq!(empty, 0, "{empty} of 2304 pixels without a sample");
}

/// Under a time budget a pool of whole passes runs in batches sized to the time left
/// (`TimedBatches`: one pass, then as many as the time left holds at the fitted batch
/// cost): the batches still cover
/// whole passes in order, so the film is exactly the film of a sample budget of as many
/// samples per pixel.
#[test]
fn a_timed_render_in_sized_batches_equals_the_sample_render() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    // 24×24 = 576 pixels, a pool of 64 passes.
    let v = Variant::default()
        .with_overrides(&["pool.paths=36864".to_string()])
        .unwrap();
    let timed = RenderOptions {
        budget: Budget::Seconds(0.4),
        ..opts(24, 1)
    };
    let (t, _) = render_on(
        ctx.clone(),
        scene.clone(),
        &v,
        &timed,
        &GpuOptions::default(),
    )
    .unwrap();
    assert!(
        t.spp >= 1.0 && t.spp.fract() == 0.0,
        "whole passes, at least one: {} spp",
        t.spp
    );
    let (s, _) = render_on(
        ctx,
        scene,
        &v,
        &opts(24, t.spp as u32),
        &GpuOptions::default(),
    )
    .unwrap();
    assert_eq!(s.spp, t.spp);
    assert_eq!(t.film.count, s.film.count, "sample counts per pixel");
    assert_eq!(t.film.sum, s.film.sum, "the film sums of {} spp", t.spp);
    eprintln!(
        "timed render: {} spp in {:.3} s",
        t.spp,
        t.elapsed.as_secs_f64()
    );
}
