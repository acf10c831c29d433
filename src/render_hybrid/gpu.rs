//! The hybrid integrator on the GPU executor (`--integrator hybrid --backend gpu`).
//!
//! 1. The cache is built on the GPU (its G-buffer and gather passes:
//!    `render_cache::gpu::build_cache_gpu`).
//! 2. The miss passes (one-sample renders logging lookup misses, gathered as new records)
//!    are CPU stages (`miss_log` has no GPU kernel) and are skipped by default: a miss
//!    continues as a path-traced path (kernels/src/hybrid.rs), so the image stays
//!    unbiased where the cache has no records, it only costs more samples there.
//!    `RAYFLOW_HYBRID_MISS_PASSES=1` runs them on a CPU session between the GPU build and
//!    the render (slow: a whole one-sample CPU render per pass).
//! 3. The render: the hybrid graph (raygen, traverse, intersect, shadow, cache_lookup,
//!    shade, material, store; shade and material with HYBRID) with the cache's records and
//!    structure uploaded behind the scene's node words (kernels/src/gpu/cache.rs, no new
//!    binding), whole passes in the CPU driver's work order (pixel `order[g % P]`, sample
//!    `g / P`), so both backends take the same samples.
//!
//!    With `adaptive.enabled` the render is the adaptive GPU driver
//!    (render_adaptive::gpu::render_adaptive_sessions: the same tile scheduler as the CPU,
//!    tile statistics on the device) over a session of the hybrid graph with the cache
//!    uploaded ([`GpuSession::from_resources`] with the cache): [`render_adaptive_with_cache`].

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use glam::Vec4;
use rayflow_gi::cache::IrradianceCache;
use rayflow_kernels::gpu::cache::CacheTables;
use rayflow_kernels::{gpu as kgpu, slots, SceneResources};
use rayflow_pipeline::gpu::{GpuContext, GpuExecutor, GpuOptions};
use rayflow_pipeline::variant::PoolSettings;
use rayflow_pipeline::{Sizes, Variant};
use rayflow_scenes::Scene;

use super::{miss_passes, HybridOutcome};
use crate::cpu_session::scene_resources;
use crate::integrators;
use crate::render::{Budget, Film, RenderOptions, RenderReport};
use crate::render_adaptive::AdaptiveReport;
use crate::render_cache::gpu::{build_cache_gpu, CACHE_STATS};
use crate::render_cache::CacheBuildOptions;
use crate::render_gpu::{GpuInfo, GpuSession};

/// Paths per batch on a hardware GPU when `pool.paths` is at its default: whole passes of
/// up to 2^20 paths (one 1024×768 pass per batch).
const HARDWARE_POOL: usize = 1 << 20;

/// The whole hybrid render on `ctx`: cache built on the GPU, then the render.
pub fn render_hybrid_gpu(
    ctx: Arc<GpuContext>,
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
) -> Result<HybridOutcome> {
    if variant.gpu_count() != rayflow_pipeline::variant::GpuCount::N(1) {
        bail!(
            "{}: key 'gpus': hybrid on the GPU runs on one device (the multi-device driver has no cache upload); use gpus = \"1\"",
            variant.source
        );
    }
    let features = scene.features();
    let (w, h) = (opts.width, opts.height);
    let (res, build_time) = scene_resources(scene, variant, w, h)?;
    let t0 = Instant::now();
    let mut built = build_cache_gpu(
        ctx.clone(),
        &res,
        variant,
        &CacheBuildOptions::default(),
        gpu_opts,
        1,
    )
    .context("building the irradiance cache on the GPU")?;
    let (res, miss_passes) = if std::env::var("RAYFLOW_HYBRID_MISS_PASSES").is_ok_and(|v| v == "1")
    {
        miss_passes(res, &features, variant, opts, &mut built, t0)?
    } else {
        (res, Vec::new())
    };
    // The cache's time is its build (and miss passes), not the compilation of its passes'
    // shaders: the render's time leaves out its pipeline set-up too, as render_gpu's does.
    let wall_seconds = t0.elapsed().as_secs_f64();
    let cache_seconds = built.report.total_s + miss_passes.iter().map(|m| m.seconds).sum::<f64>();
    if opts.progress {
        eprintln!(
            "hybrid (gpu): cache {} records in {:.4} s ({:.3} s with shader set-up; {} G-buffer passes on the GPU, {} miss passes)",
            built.cache.records.len(),
            cache_seconds,
            wall_seconds,
            built.report.passes.len(),
            miss_passes.len()
        );
    }
    let mut render_opts = opts.clone();
    if let Budget::Seconds(s) = opts.budget {
        render_opts.budget = Budget::Seconds((s - cache_seconds).max(1e-3));
    }
    let (mut report, mut adaptive) = if variant.adaptive.enabled {
        let (ad, info) = render_adaptive_with_cache(
            ctx,
            &res,
            build_time,
            built.cache.clone(),
            variant,
            &render_opts,
            gpu_opts,
        )?;
        eprintln!("{}", crate::render_gpu::describe(&info, &ad.report));
        crate::render_gpu::set_last_info(&info);
        (ad.report.clone(), Some(ad))
    } else {
        let report = render_with_cache(
            ctx,
            &res,
            build_time,
            built.cache.clone(),
            variant,
            &render_opts,
            gpu_opts,
        )?;
        (report, None)
    };
    report.elapsed += Duration::from_secs_f64(cache_seconds);
    report.rays_traced += built.report.gather_rays;
    if let Some(ad) = &mut adaptive {
        ad.report.elapsed = report.elapsed;
        ad.report.rays_traced = report.rays_traced;
    }
    Ok(HybridOutcome {
        report,
        built,
        miss_passes,
        cache_seconds,
        adaptive,
    })
}

/// Adaptive render of the hybrid graph on `ctx` with `cache` (uploaded with the scene):
/// the adaptive GPU driver over one session built from `res`. `elapsed` is the render's
/// own time (the caller adds the cache's).
pub fn render_adaptive_with_cache(
    ctx: Arc<GpuContext>,
    res: &SceneResources,
    build_time: Duration,
    cache: Arc<IrradianceCache>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
) -> Result<(AdaptiveReport, GpuInfo)> {
    anyhow::ensure!(
        (res.camera.width, res.camera.height) == (opts.width, opts.height),
        "resources for {}x{}, an adaptive hybrid render of {}x{}",
        res.camera.width,
        res.camera.height,
        opts.width,
        opts.height
    );
    let records = cache.records.len();
    let session = GpuSession::from_resources(
        ctx.clone(),
        (res, build_time),
        variant,
        gpu_opts,
        crate::render_gpu::gpu_layout(variant)?,
        None,
        Some(cache),
    )
    .context("building the adaptive hybrid GPU session")?;
    let (ad, mut infos) =
        crate::render_adaptive::gpu::render_adaptive_sessions(vec![session], variant, opts)
            .with_context(|| format!("adaptive hybrid render on {}", ctx.describe()))?;
    if opts.progress {
        eprintln!(
            "hybrid (gpu adaptive on {}): {records} records, {} passes, {} of {} tiles converged, render {:.3} s",
            ctx.describe(),
            ad.passes,
            ad.converged,
            ad.tiles,
            ad.report.elapsed.as_secs_f64()
        );
    }
    Ok((ad, infos.remove(0)))
}

/// The path pool: `RAYFLOW_GPU_POOL` if set; the variant's `pool.paths` on a software
/// adapter or when set away from its default; else [`HARDWARE_POOL`]; a multiple of the
/// pixels when it holds a pass, and no more than the render's work.
fn pool_size(
    ctx: &GpuContext,
    variant: &Variant,
    pixels: usize,
    total: Option<u64>,
) -> Result<usize> {
    if let Ok(v) = std::env::var("RAYFLOW_GPU_POOL") {
        let n: usize = v
            .trim()
            .parse()
            .with_context(|| format!("RAYFLOW_GPU_POOL={v:?} is not a number of paths"))?;
        anyhow::ensure!(n >= 1, "RAYFLOW_GPU_POOL must be at least 1");
        return Ok(n);
    }
    let small = |p: usize| p.min(pixels.max(64) * 64).max(64);
    if ctx.is_software() || variant.pool.paths != PoolSettings::default().paths {
        return Ok(small(variant.pool.paths));
    }
    let mut n = HARDWARE_POOL;
    if let Some(t) = total {
        n = n.min(t.max(64) as usize);
    }
    if n >= pixels {
        n -= n % pixels;
    }
    Ok(n.max(64))
}

/// Render the hybrid graph on `ctx` with `cache` (uploaded with the scene). `elapsed` is
/// the render's own time (the caller adds the cache's).
pub fn render_with_cache(
    ctx: Arc<GpuContext>,
    res: &SceneResources,
    build_time: Duration,
    cache: Arc<IrradianceCache>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
) -> Result<RenderReport> {
    let features = res.scene.features();
    let (w, h) = (opts.width, opts.height);
    let pixels = (w * h) as usize;
    let graph = integrators::build_hybrid_graph(&features, variant, cache.clone(), None)?;
    let graph_text = graph.to_text();
    let layout = crate::render_gpu::gpu_layout(variant)?;
    let tables = kgpu::SceneTables::build_with(res, layout).map_err(anyhow::Error::msg)?;
    let cache_tables = CacheTables::build(&cache);
    let set = cache_tables
        .upload_with_scene(&ctx, &tables)
        .context("uploading the scene and the irradiance cache to the GPU")?;
    let total: Option<u64> = match opts.budget {
        Budget::Spp(s) => Some(s as u64 * pixels as u64),
        Budget::Seconds(_) => None,
    };
    let pool = pool_size(&ctx, variant, pixels, total)?;
    let sizes = Sizes {
        path_pool: pool,
        pixels,
        per_path: vec![(slots::SHADOW_PER_PATH, variant.shadow.rays as usize)],
    };
    let gpu_opts = GpuOptions {
        distribution: variant.traversal.distribution,
        ..gpu_opts.clone()
    };
    let mut exec = GpuExecutor::new(ctx.clone(), graph, &sizes, CACHE_STATS, set, gpu_opts)
        .with_context(|| format!("building the hybrid GPU pipeline for {pool} paths"))?;
    let order = rayflow_gi::tiles::pixel_order(w, h, opts.tile);
    // A pool of whole passes holds the same pixels every batch: items written once, each
    // batch moves the sample base (batch word 1), as render_gpu does.
    let whole_passes = pool % pixels == 0;
    let (mut items, mut samples) = (vec![0u32; pool], vec![0u32; pool]);
    let fill = |next: u64, n: usize, items: &mut [u32], samples: &mut [u32]| {
        for k in 0..n {
            let g = next + k as u64;
            items[k] = order[(g % pixels as u64) as usize];
            samples[k] = (g / pixels as u64) as u32;
        }
    };
    if whole_passes {
        fill(0, pool, &mut items, &mut samples);
        exec.write_column(slots::WORK, "items", &items)?;
        exec.write_column(slots::WORK, "sample", &samples)?;
    }
    let t0 = Instant::now();
    let mut next: u64 = 0;
    loop {
        let n = total.map_or(pool as u64, |t| (pool as u64).min(t - next)) as usize;
        if n == 0 {
            break;
        }
        if let Budget::Seconds(s) = opts.budget {
            // A time budget always finishes the first pass (every pixel gets a sample).
            if t0.elapsed().as_secs_f64() >= s && next >= pixels as u64 {
                break;
            }
        }
        // Store period: the first min(n, pixels) items of a batch are distinct pixels.
        let period = n.min(pixels) as u32;
        if whole_passes {
            let base =
                u32::try_from(next / pixels as u64).context("more than 2^32 samples per pixel")?;
            exec.set_queue_len(slots::WORK, n)?;
            exec.set_batch_words(&[period, base])?;
        } else {
            fill(next, n, &mut items, &mut samples);
            exec.write_column(slots::WORK, "items", &items[..n])?;
            exec.write_column(slots::WORK, "sample", &samples[..n])?;
            exec.set_queue_len(slots::WORK, n)?;
            exec.set_batch_words(&[period, 0])?;
        }
        exec.run_batch().with_context(|| {
            format!("hybrid GPU batch at work item {next} on {}", ctx.describe())
        })?;
        next += n as u64;
    }
    exec.finish()
        .with_context(|| format!("finishing the hybrid GPU render on {}", ctx.describe()))?;
    let elapsed = t0.elapsed();
    let lookups = exec.counter(slots::COUNT_CACHE_LOOKUPS);
    let misses = exec.counter(slots::COUNT_CACHE_MISSES);
    if opts.progress {
        eprintln!(
            "hybrid (gpu render on {}, pool {pool}): {} records ({:.1} KiB on the GPU), render {:.3} s, {} of {} lookups missed ({:.3} %)",
            ctx.describe(),
            cache.records.len(),
            cache_tables.bytes() as f64 / 1024.0,
            elapsed.as_secs_f64(),
            misses,
            lookups,
            100.0 * misses as f64 / lookups.max(1) as f64
        );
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
    Ok(RenderReport {
        spp: next as f64 / pixels as f64,
        film,
        elapsed,
        build_time,
        rays_traced: exec.counter(slots::COUNT_RAYS),
        shadow_rays: exec.counter(slots::COUNT_SHADOW_RAYS),
        paths: exec.counter(slots::COUNT_PATHS),
        bad_samples: exec.counter(slots::COUNT_BAD_SAMPLES),
        timings: exec.timings.clone(),
        accel: res.accel.stats().clone(),
        backend: "gpu",
        pool_bytes: exec.slot_bytes().saturating_sub(film_bytes) as usize,
        graph_text,
    })
}
