//! The GPU render driver: the same work order, batches and report as `render::render`, run
//! by the GPU executor. The scene is uploaded once (BVH2, triangles, materials, lights,
//! camera, Sobol table), every stage compiled once; per batch the driver writes the work
//! items (pixel, sample) and the store period, and the bounce loop runs on the GPU.
//!
//! Environment switches: `RAYFLOW_GPU_ADAPTER=<substring>` picks an adapter by name,
//! `RAYFLOW_GPU_TRUSTED=1` creates shader modules without runtime bounds checks,
//! `RAYFLOW_GPU_SYNC=K` reads the loop queue's length back every K bounces (default 4),
//! `RAYFLOW_GPU_BVH=stackless` traverses the escape-index layout instead of the stack one,
//! `RAYFLOW_GPU_TIMESTAMPS=0` turns the per-stage timestamp queries off,
//! `RAYFLOW_GPU_PERSISTENT_GROUPS=G` sets the workgroups of a persistent dispatch (the
//! variant's `traversal.distribution` picks plain / persistent-static / persistent-atomic).

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use glam::Vec4;
use rayflow_accel::{build_accel, AccelKind};
use rayflow_kernels::{gpu as kgpu, slots, KernelSettings, SceneResources};
use rayflow_pipeline::gpu::{AdapterPolicy, GpuContext, GpuExecutor, GpuOptions};
use rayflow_pipeline::{Sizes, TraversalScheme, Variant};
use rayflow_scenes::Scene;

use crate::render::{Budget, Film, RenderOptions, RenderReport};

/// Statistics the GPU kernels count.
pub const STATS: &[&str] = &[
    slots::COUNT_RAYS,
    slots::COUNT_SHADOW_RAYS,
    slots::COUNT_BAD_SAMPLES,
    slots::COUNT_PATHS,
];

/// What a GPU render reports beyond [`RenderReport`].
#[derive(Clone, Debug)]
pub struct GpuInfo {
    pub adapter: String,
    /// Sum of the sizes of every buffer the render allocated on the GPU (its peak: all are
    /// allocated up front and live until the end).
    pub gpu_bytes: u64,
    pub slot_bytes: u64,
    pub timestamps: bool,
    pub loop_iterations: u64,
    pub syncs: u64,
}

/// A context for `backend = "gpu"`: any Vulkan adapter (lavapipe included), else an error.
pub fn gpu_context() -> Result<Arc<GpuContext>> {
    match GpuContext::new(AdapterPolicy::Any)? {
        Some(c) => Ok(Arc::new(c)),
        None => anyhow::bail!("backend 'gpu': no Vulkan adapter"),
    }
}

/// A context for `backend = "auto"`: a real GPU only; None (use the CPU) when there is none
/// or it cannot be opened (the reason goes to stderr).
pub fn auto_context() -> Option<Arc<GpuContext>> {
    match GpuContext::new(AdapterPolicy::RealGpu) {
        Ok(Some(c)) => Some(Arc::new(c)),
        Ok(None) => None,
        Err(e) => {
            eprintln!("backend auto: the GPU could not be opened ({e})");
            None
        }
    }
}

/// `RAYFLOW_GPU_BVH=stack|stackless`: the GPU layout of the BVH2 (default: stack).
pub fn gpu_layout() -> Result<kgpu::BvhLayout> {
    match std::env::var("RAYFLOW_GPU_BVH") {
        Ok(v) if !v.is_empty() => kgpu::BvhLayout::parse(&v)
            .with_context(|| format!("RAYFLOW_GPU_BVH='{v}': expected 'stack' or 'stackless'")),
        _ => Ok(kgpu::BvhLayout::Stack),
    }
}

fn env_flag(name: &str) -> bool {
    std::env::var(name)
        .map(|v| v == "1" || v.eq_ignore_ascii_case("true"))
        .unwrap_or(false)
}

pub fn options_from_env() -> GpuOptions {
    let mut o = GpuOptions {
        trusted_shaders: env_flag("RAYFLOW_GPU_TRUSTED"),
        timestamps: std::env::var("RAYFLOW_GPU_TIMESTAMPS")
            .map(|v| v != "0")
            .unwrap_or(true),
        ..GpuOptions::default()
    };
    if let Some(k) = std::env::var("RAYFLOW_GPU_SYNC")
        .ok()
        .and_then(|v| v.parse::<u32>().ok())
    {
        o.bounces_per_sync = k.clamp(1, 1024);
    }
    if let Some(g) = std::env::var("RAYFLOW_GPU_PERSISTENT_GROUPS")
        .ok()
        .and_then(|v| v.parse::<u32>().ok())
    {
        o.persistent_groups = g.max(1);
    }
    o
}

/// Render on any Vulkan adapter (`backend = "gpu"`).
pub fn render(scene: Arc<Scene>, variant: &Variant, opts: &RenderOptions) -> Result<RenderReport> {
    render_with(gpu_context()?, scene, variant, opts)
}

/// Render on `ctx` with the environment's options; the GPU summary goes to stderr.
pub fn render_with(
    ctx: Arc<GpuContext>,
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
) -> Result<RenderReport> {
    let (report, info) = render_on(ctx, scene, variant, opts, &options_from_env())?;
    eprintln!("{}", describe(&info, &report));
    Ok(report)
}

/// Render with the executor on `ctx` (BVH layout from `RAYFLOW_GPU_BVH`).
pub fn render_on(
    ctx: Arc<GpuContext>,
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
) -> Result<(RenderReport, GpuInfo)> {
    render_on_layout(ctx, scene, variant, opts, gpu_opts, gpu_layout()?)
}

/// Render with the executor on `ctx` and the BVH laid out as `layout`.
pub fn render_on_layout(
    ctx: Arc<GpuContext>,
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
    layout: kgpu::BvhLayout,
) -> Result<(RenderReport, GpuInfo)> {
    scene
        .validate()
        .with_context(|| format!("scene '{}'", scene.name))?;
    let features = scene.features();
    let graph = crate::integrators::build_graph(&features, variant)?;
    let graph_text = graph.to_text();
    let kind = AccelKind::parse(&variant.accel).with_context(|| {
        format!(
            "{}: key 'accel': unknown accel '{}' (known: {})",
            variant.source,
            variant.accel,
            AccelKind::all()
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(", ")
        )
    })?;
    let t_build = Instant::now();
    let accel = build_accel(kind, &scene.geometry.positions, &scene.geometry.triangles)
        .map_err(|e| anyhow::anyhow!("building {}: {e}", kind.name()))?;
    let build_time = t_build.elapsed();
    let accel_stats = accel.stats().clone();
    let (w, h) = (opts.width, opts.height);
    let res = SceneResources::new(
        scene.clone(),
        accel,
        w,
        h,
        KernelSettings::from_variant(variant),
    );
    let set = kgpu::upload_with(&ctx, &res, layout).context("uploading the scene to the GPU")?;

    let pixels = (w * h) as usize;
    let pool = variant.pool.paths.min(pixels.max(64) * 64).max(64);
    let sizes = Sizes {
        path_pool: pool,
        pixels,
        per_path: vec![(slots::SHADOW_PER_PATH, variant.shadow.rays as usize)],
    };
    if variant.traversal.scheme == TraversalScheme::Split {
        eprintln!("traversal.scheme = split: not on the GPU yet (nor on the CPU); running the fused traversal");
    }
    let gpu_opts = GpuOptions {
        distribution: variant.traversal.distribution,
        ..gpu_opts.clone()
    };
    let mut exec = GpuExecutor::new(ctx.clone(), graph, &sizes, STATS, set, gpu_opts)
        .context("building the GPU pipeline")?;
    let order = rayflow_gi::tiles::pixel_order(w, h, opts.tile);

    let total_items: Option<u64> = match opts.budget {
        Budget::Spp(s) => Some(s as u64 * pixels as u64),
        Budget::Seconds(_) => None,
    };
    let bar = progress_bar(opts, total_items);
    let t0 = Instant::now();
    let mut next: u64 = 0;
    // Work of the batch about to run, and of the next one, filled on another thread while
    // the GPU runs the current batch.
    let (mut items, mut samples) = (vec![0u32; pool], vec![0u32; pool]);
    let (mut next_items, mut next_samples) = (vec![0u32; pool], vec![0u32; pool]);
    let batch_len = |next: u64| -> usize {
        match total_items {
            Some(t) => (pool as u64).min(t.saturating_sub(next)) as usize,
            None => pool,
        }
    };
    fill_work(&order, next, batch_len(next), &mut items, &mut samples);
    loop {
        let n = batch_len(next);
        if n == 0 {
            break;
        }
        if let Budget::Seconds(s) = opts.budget {
            if t0.elapsed().as_secs_f64() >= s {
                break;
            }
        }
        exec.write_column(slots::WORK, "items", &items[..n])?;
        exec.write_column(slots::WORK, "sample", &samples[..n])?;
        exec.set_queue_len(slots::WORK, n)?;
        // Store period: items k and k + pixels of a batch share a pixel (the batch is a run
        // of consecutive global work indices), and the first min(n, pixels) are distinct.
        exec.set_batch_words(&[n.min(pixels) as u32])?;
        let after = next + n as u64;
        let m = batch_len(after);
        let ran = std::thread::scope(|sc| {
            sc.spawn(|| fill_work(&order, after, m, &mut next_items, &mut next_samples));
            exec.run_batch()
        });
        ran?;
        std::mem::swap(&mut items, &mut next_items);
        std::mem::swap(&mut samples, &mut next_samples);
        next = after;
        if let Some(b) = &bar {
            match opts.budget {
                Budget::Spp(_) => b.set_position(next),
                Budget::Seconds(s) => {
                    b.set_position(((t0.elapsed().as_secs_f64() / s) * 1000.0).min(1000.0) as u64)
                }
            }
        }
    }
    exec.finish()?;
    let elapsed = t0.elapsed();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let film = Film {
        width: w,
        height: h,
        sum: exec.read_column::<Vec4>(slots::FILM, "sum")?,
        sum_odd: exec.read_column::<Vec4>(slots::FILM, "sum_odd")?,
        sum_even: exec.read_column::<Vec4>(slots::FILM, "sum_even")?,
        count: exec.read_column::<u32>(slots::FILM, "count")?,
    };
    let film_bytes = (pixels * (3 * 16 + 4)) as u64;
    let info = GpuInfo {
        adapter: ctx.describe(),
        gpu_bytes: exec.gpu_bytes(),
        slot_bytes: exec.slot_bytes(),
        timestamps: exec.has_timestamps(),
        loop_iterations: exec.loop_iterations,
        syncs: exec.syncs,
    };
    let timings = exec.timings.clone();
    let report = RenderReport {
        spp: next as f64 / pixels as f64,
        film,
        elapsed,
        build_time,
        rays_traced: exec.counter(slots::COUNT_RAYS),
        shadow_rays: exec.counter(slots::COUNT_SHADOW_RAYS),
        paths: exec.counter(slots::COUNT_PATHS),
        bad_samples: exec.counter(slots::COUNT_BAD_SAMPLES),
        timings,
        accel: accel_stats,
        backend: "gpu",
        pool_bytes: exec.slot_bytes().saturating_sub(film_bytes) as usize,
        graph_text,
    };
    Ok((report, info))
}

/// Work items `next .. next + n` of the render's global order: pixel `order[g % P]`, sample
/// `g / P` (the CPU driver's layout), without a division per item.
fn fill_work(order: &[u32], next: u64, n: usize, items: &mut [u32], samples: &mut [u32]) {
    let p = order.len() as u64;
    let (mut j, mut s) = ((next % p) as usize, (next / p) as u32);
    for k in 0..n {
        items[k] = order[j];
        samples[k] = s;
        j += 1;
        if j == order.len() {
            j = 0;
            s += 1;
        }
    }
}

/// One line for stderr: adapter, GPU memory, per-stage GPU time.
pub fn describe(info: &GpuInfo, report: &RenderReport) -> String {
    let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
    let mut s = format!(
        "gpu: {}; {:.1} MiB on the GPU ({:.1} MiB slots); {} bounce iterations, {} syncs",
        info.adapter,
        mib(info.gpu_bytes),
        mib(info.slot_bytes),
        info.loop_iterations,
        info.syncs
    );
    if info.timestamps {
        let total: Duration = report.timings.total();
        s.push_str(&format!("; GPU time {:.1} ms:", total.as_secs_f64() * 1e3));
        for (n, d, _) in &report.timings.stages {
            s.push_str(&format!(" {n} {:.1}", d.as_secs_f64() * 1e3));
        }
    } else {
        s.push_str("; no timestamp queries on this adapter");
    }
    s
}

fn progress_bar(opts: &RenderOptions, total: Option<u64>) -> Option<indicatif::ProgressBar> {
    if !opts.progress {
        return None;
    }
    let (len, style) = match total {
        Some(t) => (t, "{spinner} rendering on the GPU [{elapsed_precise}] {wide_bar} {percent}% (eta {eta})"),
        None => (1000, "{spinner} rendering on the GPU [{elapsed_precise}] {wide_bar} {percent}% of the time budget"),
    };
    let b = indicatif::ProgressBar::new(len);
    b.set_style(
        indicatif::ProgressStyle::with_template(style)
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    Some(b)
}
