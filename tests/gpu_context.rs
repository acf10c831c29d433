//! The GPU context: adapter policies, the adapter's limits on the device, and failures as
//! clear errors (naming the limit and the size), never panics.

mod gpu_common;

use std::sync::Arc;

use rayflow::config::Variant;
use rayflow::integrators::build_graph;
use rayflow::kernels::gpu::upload;
use rayflow::kernels::slots;
use rayflow::pipeline::gpu::{
    wgpu, AdapterPolicy, ArenaLayout, GpuContext, GpuError, GpuExecutor, GpuOptions,
};
use rayflow::pipeline::Sizes;
use rayflow::render_gpu::STATS;

#[test]
fn device_has_the_adapter_limits() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let a = ctx.adapter.limits();
    assert_eq!(
        ctx.limits.max_storage_buffers_per_shader_stage,
        a.max_storage_buffers_per_shader_stage
    );
    assert_eq!(
        ctx.limits.max_storage_buffer_binding_size,
        a.max_storage_buffer_binding_size
    );
    assert_eq!(ctx.limits.max_buffer_size, a.max_buffer_size);
    assert!(ctx.limits.max_storage_buffers_per_shader_stage >= 8);
    eprintln!(
        "{}: {} storage buffers per stage, {} MiB per binding, timestamps {}",
        ctx.describe(),
        ctx.limits.max_storage_buffers_per_shader_stage,
        ctx.limits.max_storage_buffer_binding_size >> 20,
        ctx.has_timestamps()
    );
    if ctx
        .adapter
        .features()
        .contains(wgpu::Features::TIMESTAMP_QUERY)
    {
        assert!(ctx.has_timestamps());
    }
}

#[test]
fn auto_takes_only_a_real_gpu() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let real = GpuContext::new(AdapterPolicy::RealGpu).expect("no error");
    match real {
        Some(r) => assert!(!r.is_software(), "auto picked {}", r.describe()),
        None => assert!(
            ctx.is_software(),
            "auto found no GPU but 'gpu' found {}",
            ctx.describe()
        ),
    }
}

#[test]
fn oversized_buffers_are_errors_naming_the_limit() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let too_big = ctx.limits.max_storage_buffer_binding_size + 16;
    let e = ctx
        .buffer("huge", too_big, wgpu::BufferUsages::STORAGE)
        .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, GpuError::TooLarge { .. }), "{msg}");
    assert!(
        msg.contains("max_storage_buffer_binding_size")
            && msg.contains("huge")
            && msg.contains(&ctx.limits.max_storage_buffer_binding_size.to_string()),
        "{msg}"
    );
    let e = ctx
        .buffer(
            "staging",
            ctx.limits.max_buffer_size + 16,
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        )
        .unwrap_err();
    assert!(e.to_string().contains("max_buffer_size"), "{e}");
}

#[test]
fn a_film_too_large_for_a_binding_is_an_error() {
    // No device needed: the layout is checked before anything is allocated.
    let v = Variant::default();
    let scene = rayflow::scenes::builtin("cornell").unwrap().unwrap();
    let g = build_graph(&scene.features(), &v).unwrap();
    let sizes = Sizes {
        path_pool: 1024,
        pixels: 1 << 24,
        per_path: vec![(slots::SHADOW_PER_PATH, 1)],
    };
    let e = ArenaLayout::new(&g.slots, &sizes, STATS, 128 << 20).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("film.")
            && msg.contains("max_storage_buffer_binding_size")
            && msg.contains("268435456"),
        "{msg}"
    );
}

#[test]
fn executor_reports_a_too_large_pool() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let v = Variant::default();
    let res = gpu_common::resources("cornell", 8, 8, &v);
    let g = build_graph(&res.scene.features(), &v).unwrap();
    let pool = (ctx.limits.max_storage_buffer_binding_size / 16) as usize + 1;
    let sizes = Sizes {
        path_pool: pool,
        pixels: 64,
        per_path: vec![(slots::SHADOW_PER_PATH, 1)],
    };
    let set = upload(&ctx, &res).unwrap();
    let e = GpuExecutor::new(ctx.clone(), g, &sizes, STATS, set, GpuOptions::default())
        .err()
        .expect("an error");
    assert!(
        e.to_string().contains("max_storage_buffer_binding_size"),
        "{e}"
    );
}

#[test]
fn a_lost_device_is_an_error_not_a_panic() {
    let Some(_) = gpu_or_skip!() else { return };
    // A context of its own: this one gets destroyed.
    let ctx = Arc::new(GpuContext::new(AdapterPolicy::Any).unwrap().unwrap());
    let v = Variant::default();
    let res = gpu_common::resources("cornell", 8, 8, &v);
    let g = build_graph(&res.scene.features(), &v).unwrap();
    let sizes = Sizes {
        path_pool: 64,
        pixels: 64,
        per_path: vec![(slots::SHADOW_PER_PATH, 1)],
    };
    let set = upload(&ctx, &res).unwrap();
    let mut exec =
        GpuExecutor::new(ctx.clone(), g, &sizes, STATS, set, GpuOptions::default()).unwrap();
    let items: Vec<u32> = (0..64).collect();
    exec.write_column(slots::WORK, "items", &items).unwrap();
    exec.write_column(slots::WORK, "sample", &vec![0u32; 64])
        .unwrap();
    exec.set_queue_len(slots::WORK, 64).unwrap();
    exec.run_batch().unwrap();
    ctx.device.destroy();
    let r = exec
        .run_batch()
        .and_then(|_| exec.read_column::<u32>(slots::FILM, "count").map(|_| ()));
    let e = r.expect_err("running on a destroyed device must fail");
    eprintln!("after destroy: {e}");
}

/// The clock warm-up's kernel compiles and runs, it stops at its time cap, and a software
/// adapter skips it unless asked (lavapipe has no clocks to raise).
#[test]
fn the_clock_warmup_runs_until_settled_or_capped() {
    use rayflow::pipeline::gpu::WarmClocks;
    let Some(ctx) = gpu_or_skip!() else { return };
    if ctx.is_software() {
        let r = ctx.warm_clocks(WarmClocks::default()).expect("warm-up");
        assert!(r.skipped && r.times.is_empty(), "{r:?}");
    }
    let w = WarmClocks {
        min_s: 0.0,
        max_s: 0.05,
        settled: 3,
        tolerance: 0.5,
        on_software: true,
    };
    let r = ctx.warm_clocks(w).expect("warm-up");
    assert!(!r.skipped);
    assert!(
        !r.times.is_empty() && r.first_s() > 0.0 && r.last_s() > 0.0,
        "{r:?}"
    );
    // It stops once the cap is passed: at most the cap plus the calibration's submissions.
    let longest = r.times.iter().cloned().fold(0.0, f64::max);
    assert!(r.seconds <= w.max_s + 8.0 * longest + 0.05, "{r:?}");
    ctx.check().expect("no wgpu errors");
}
