//! Renders over several devices (issue 10), on lavapipe with logical devices (a second
//! `request_device` on the same adapter): the image must be the one a single device gives,
//! bit for bit, for uniform and adaptive renders, whatever the number of devices.

mod gpu_common;

use std::sync::Arc;

use rayflow::pipeline::gpu::{GpuContext, GpuOptions};
use rayflow::pipeline::{Backend, Variant};
use rayflow::render::{Budget, RenderOptions, RenderReport};
use rayflow::render_adaptive::gpu::render_adaptive_devices;
use rayflow::render_gpu::multi::render_devices;
use rayflow::render_gpu::render_on;

fn opts(w: u32, h: u32, spp: u32) -> RenderOptions {
    RenderOptions {
        width: w,
        height: h,
        budget: Budget::Spp(spp),
        progress: false,
        tile: 16,
    }
}

fn devices(ctx: &Arc<GpuContext>, n: usize) -> Vec<Arc<GpuContext>> {
    let mut v = vec![ctx.clone()];
    for _ in 1..n {
        v.push(Arc::new(ctx.open_logical().unwrap()));
    }
    v
}

fn assert_same_film(what: &str, a: &RenderReport, b: &RenderReport) {
    assert_eq!(a.film.count, b.film.count, "{what}: sample counts");
    for (name, x, y) in [
        ("sum", &a.film.sum, &b.film.sum),
        ("sum_odd", &a.film.sum_odd, &b.film.sum_odd),
        ("sum_even", &a.film.sum_even, &b.film.sum_even),
    ] {
        let differ = x
            .iter()
            .zip(y.iter())
            .filter(|(p, q)| p.to_array().map(f32::to_bits) != q.to_array().map(f32::to_bits))
            .count();
        assert_eq!(differ, 0, "{what}: film.{name} differs in {differ} pixels");
    }
    assert_eq!(a.rays_traced, b.rays_traced, "{what}: rays");
    assert_eq!(a.paths, b.paths, "{what}: paths");
}

/// 72x40 (tiles of 16: 5x3 tiles, edge tiles cut), 6 spp, a pool of 512 paths: each unit
/// takes several batches. One device through the ordinary driver, then 1, 2 and 3 devices
/// through the multi-device driver.
#[test]
fn two_logical_devices_give_the_single_device_image() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(rayflow::scenes::builtin("cornell-teapot").unwrap().unwrap());
    let v = Variant::default()
        .with_overrides(&["seed=23".into(), "pool.paths=512".into()])
        .unwrap();
    let o = opts(72, 40, 6);
    let g = GpuOptions::default();
    let (single, _) = render_on(ctx.clone(), scene.clone(), &v, &o, &g).unwrap();
    for n in [1, 2, 3] {
        let (multi, infos) = render_devices(&devices(&ctx, n), scene.clone(), &v, &o, &g).unwrap();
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
    let scene = Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    let mut v = Variant::default()
        .with_overrides(&[
            "seed=29".into(),
            "adaptive.enabled=true".into(),
            "adaptive.tmax=6".into(),
            "adaptive.rays_per_pixel=2".into(),
            "adaptive.min_passes=2".into(),
            "adaptive.epsilon=0.05".into(),
        ])
        .unwrap();
    v.backend = Backend::Gpu;
    let o = opts(80, 48, 32);
    let (one, _) = render_adaptive_devices(&devices(&ctx, 1), scene.clone(), &v, &o).unwrap();
    let (two, infos) = render_adaptive_devices(&devices(&ctx, 2), scene, &v, &o).unwrap();
    eprintln!(
        "adaptive: {} passes, {} converged, {} capped; batches per device {:?}",
        one.passes,
        one.converged,
        one.capped,
        infos.iter().map(|i| i.batches).collect::<Vec<_>>()
    );
    assert!(
        infos.iter().all(|i| i.batches > 0),
        "both devices traced tiles"
    );
    assert!(one.converged > 0 && one.sample_map.iter().min() < one.sample_map.iter().max());
    assert_eq!(one.sample_map, two.sample_map, "sample maps");
    assert_eq!(one.passes, two.passes);
    assert_same_film("adaptive 2 devices", &one.report, &two.report);
}

#[test]
fn gpus_key_is_checked() {
    let bad = Variant::default().with_overrides(&["gpus=\"several\"".into()]);
    let e = format!("{:#}", bad.unwrap_err());
    assert!(e.contains("gpus"), "{e}");
    let ok = Variant::default()
        .with_overrides(&["gpus=\"all\"".into()])
        .unwrap();
    assert_eq!(ok.gpu_count(), rayflow::pipeline::variant::GpuCount::All);
}
