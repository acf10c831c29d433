//! The hybrid integrator on the GPU executor (`--integrator hybrid --backend gpu`).
//!
//! 1. The cache is built on the GPU (its G-buffer and gather passes:
//!    `render_cache::gpu::build_cache_gpu`).
//! 2. The miss passes (one-sample renders logging lookup misses, gathered as new records)
//!    are CPU stages (`miss_log` has no GPU kernel), as many as
//!    `cache.render_miss_passes` (default 0: a miss continues as a path-traced path,
//!    kernels/src/hybrid.rs, so the image stays unbiased where the cache has no records,
//!    it only costs more samples there); they run on a CPU session between the GPU build
//!    and the render (slow: a whole one-sample CPU render per pass).
//! 3. The render: the hybrid graph (raygen, traverse, intersect, shadow, cache_lookup,
//!    shade, material, store; shade and material with HYBRID) with the cache's records and
//!    structure uploaded behind the scene's node words (kernels/src/gpu/cache.rs, no new
//!    binding), run by the one render loop (`render::render_passes` over the
//!    [`GpuSession`]: the pool sized from the GPU memory budget, batches sized to a time
//!    budget's remaining time) in the CPU's work order (pixel `order[g % P]`, sample
//!    `g / P`), so both backends take the same samples.
//!
//!    With `adaptive.enabled` the render is the adaptive GPU driver
//!    (render_adaptive::gpu::render_adaptive_sessions: the same tile scheduler as the CPU,
//!    tile statistics on the device) over a session of the hybrid graph with the cache
//!    uploaded ([`GpuSession::from_resources`] with the cache): [`render_adaptive_with_cache`].
//! 4. Several devices (`--gpus N`): [`render_hybrid_devices`]. The cache is built
//!    once, on the first device; every device gets its own session (scene, accel and cache
//!    uploaded); plain renders go through the one render loop over them as one
//!    `session::Devices` (with the hand-off to path tracing's graph, as on one device),
//!    adaptive ones through the adaptive driver over all the sessions; the films are
//!    merged on the host, and the image is the same for the same seed whatever the number
//!    of devices.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rayflow_gi::cache::IrradianceCache;
use rayflow_kernels::config::Variant;
use rayflow_kernels::{slots, SceneResources};
use rayflow_pipeline::gpu::{GpuContext, GpuOptions};
use rayflow_scenes::Scene;

use super::{miss_passes, HybridOutcome};
use crate::cpu_session::scene_resources;
use crate::render::{Budget, RenderOptions, RenderReport};
use crate::render_adaptive::AdaptiveReport;
use crate::render_cache::gpu::build_cache_gpu;
use crate::render_gpu::{GpuInfo, GpuSession};

/// The whole hybrid render on `ctx`: cache built on the GPU, then the render (the
/// single-device drivers: [`render_with_cache`], [`render_adaptive_with_cache`]). The
/// variant's `gpus` key is `render_hybrid`'s routing: a count other than 1 goes to
/// [`render_hybrid_devices`].
pub fn render_hybrid_gpu(
    ctx: Arc<GpuContext>,
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
) -> Result<HybridOutcome> {
    with_gpu_cache(
        ctx.clone(),
        scene,
        variant,
        opts,
        gpu_opts,
        |res, build_time, cache, render_opts| {
            if variant.adaptive.enabled {
                let (ad, info) = render_adaptive_with_cache(
                    ctx,
                    res,
                    build_time,
                    cache,
                    variant,
                    render_opts,
                    gpu_opts,
                )?;
                eprintln!("{}", crate::render_gpu::describe(&info, &ad.report));
                crate::render_gpu::set_last_info(&info);
                Ok((ad.report.clone(), Some(ad)))
            } else {
                let report =
                    render_with_cache(ctx, res, build_time, cache, variant, render_opts, gpu_opts)?;
                Ok((report, None))
            }
        },
    )
}

/// The whole hybrid render over `ctxs` (`--gpus N`): the cache built once, on the
/// first device, then one session per device with its own copy of the scene, accel and
/// cache ([`GpuSession::from_resources`] with the cache), the render through the
/// multi-device drivers ([`render_with_cache_devices`], [`render_adaptive_with_cache_devices`]):
/// the films are merged on the host, and the image is the same for the same seed whatever
/// the number of devices, and the same as the single-device driver's
/// ([`render_hybrid_gpu`]), bit for bit: every driver adds a pixel's samples in ascending
/// sample order.
pub fn render_hybrid_devices(
    ctxs: &[Arc<GpuContext>],
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
) -> Result<HybridOutcome> {
    let first = ctxs
        .first()
        .context("a hybrid render over several GPUs needs a device")?
        .clone();
    with_gpu_cache(
        first,
        scene,
        variant,
        opts,
        gpu_opts,
        |res, build_time, cache, render_opts| {
            let (report, adaptive, infos) = if variant.adaptive.enabled {
                let (ad, infos) = render_adaptive_with_cache_devices(
                    ctxs,
                    res,
                    build_time,
                    cache,
                    variant,
                    render_opts,
                    gpu_opts,
                )?;
                (ad.report.clone(), Some(ad), infos)
            } else {
                let (report, infos) = render_with_cache_devices(
                    ctxs,
                    res,
                    build_time,
                    cache,
                    variant,
                    render_opts,
                    gpu_opts,
                )?;
                (report, None, infos)
            };
            for info in &infos {
                eprintln!("{}", crate::render_gpu::describe(info, &report));
            }
            eprintln!(
                "gpus: {} devices, one cache uploaded to each, films merged on the host",
                infos.len()
            );
            if let Some(i) = infos.first() {
                crate::render_gpu::set_last_info(i);
            }
            Ok((report, adaptive))
        },
    )
}

/// Resources, the cache built on `ctx` (and the miss passes when asked for), then
/// `render` (resources, their build time, the cache, the options with the cache's time
/// taken off a time budget → the report and, adaptive, its adaptive report); the
/// outcome's `elapsed` includes the cache's time and its rays the gather's.
fn with_gpu_cache(
    ctx: Arc<GpuContext>,
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
    render: impl FnOnce(
        &SceneResources,
        Duration,
        Arc<IrradianceCache>,
        &RenderOptions,
    ) -> Result<(RenderReport, Option<AdaptiveReport>)>,
) -> Result<HybridOutcome> {
    let features = scene.features();
    let (w, h) = (opts.width, opts.height);
    let (res, build_time) = scene_resources(scene, variant, w, h)?;
    crate::render_gpu::warm_clocks_before_timing(&[ctx.as_ref()])?;
    let t0 = Instant::now();
    let mut built = build_cache_gpu(
        ctx,
        &res,
        variant,
        &super::cache_options(variant, opts),
        gpu_opts,
        1,
    )
    .context("building the irradiance cache on the GPU")?;
    let (res, miss_passes) = miss_passes(res, &features, variant, opts, &mut built, t0)?;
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
    render_opts.budget = opts.budget.after(cache_seconds);
    let (mut report, mut adaptive) = render(&res, build_time, built.cache.clone(), &render_opts)?;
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
    let (ad, mut infos) = render_adaptive_with_cache_devices(
        &[ctx],
        res,
        build_time,
        cache,
        variant,
        opts,
        gpu_opts,
    )?;
    Ok((ad, infos.remove(0)))
}

/// One hybrid-graph session per device, each with the scene from `res` and `cache`
/// uploaded (`total`: work items per device, when known, caps the pool).
fn hybrid_sessions(
    ctxs: &[Arc<GpuContext>],
    (res, build_time): (&SceneResources, Duration),
    cache: Arc<IrradianceCache>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
    total: Option<u64>,
) -> Result<Vec<GpuSession>> {
    anyhow::ensure!(
        (res.camera.width, res.camera.height) == (opts.width, opts.height),
        "resources for {}x{}, a hybrid render of {}x{}",
        res.camera.width,
        res.camera.height,
        opts.width,
        opts.height
    );
    anyhow::ensure!(!ctxs.is_empty(), "a hybrid render needs a device");
    ctxs.iter()
        .map(|ctx| {
            GpuSession::from_resources(
                ctx.clone(),
                (res, build_time),
                variant,
                gpu_opts,
                total,
                crate::render_gpu::SessionGraph::Hybrid(cache.clone()),
            )
            .with_context(|| format!("building the hybrid GPU session on {}", ctx.describe()))
        })
        .collect()
}

/// Adaptive render of the hybrid graph over `ctxs` with `cache`: one session per device
/// built from `res` with the cache uploaded, the adaptive GPU driver over them
/// (render_adaptive::gpu::render_adaptive_sessions: tiles shared out, films merged).
/// `elapsed` is the render's own time (the caller adds the cache's).
pub fn render_adaptive_with_cache_devices(
    ctxs: &[Arc<GpuContext>],
    res: &SceneResources,
    build_time: Duration,
    cache: Arc<IrradianceCache>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
) -> Result<(AdaptiveReport, Vec<GpuInfo>)> {
    let records = cache.records.len();
    let sessions = hybrid_sessions(
        ctxs,
        (res, build_time),
        cache,
        variant,
        opts,
        gpu_opts,
        None,
    )?;
    let on = devices_text(ctxs);
    let (ad, infos) =
        crate::render_adaptive::gpu::render_adaptive_sessions(sessions, variant, opts)
            .with_context(|| format!("adaptive hybrid render on {on}"))?;
    if opts.progress {
        eprintln!(
            "hybrid (gpu adaptive on {on}): {records} records, {} passes, {} of {} tiles converged, render {:.3} s",
            ad.passes,
            ad.converged,
            ad.tiles,
            ad.report.elapsed.as_secs_f64()
        );
    }
    Ok((ad, infos))
}

/// Plain render of the hybrid graph over `ctxs` with `cache`: one session per device built
/// from `res` with the cache uploaded, driven by the one render loop as one
/// [`Devices`](crate::session::Devices) session (`--spp` or `--time`). The samples from
/// `cache.path_from` on go to sessions of path tracing's own graph
/// ([`HandOff`](crate::session::HandOff)), the same pixels on the same devices. The image
/// is the same whatever the number of devices, bit for bit. `elapsed` is the render's own
/// time (the caller adds the cache's).
pub fn render_with_cache_devices(
    ctxs: &[Arc<GpuContext>],
    res: &SceneResources,
    build_time: Duration,
    cache: Arc<IrradianceCache>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
) -> Result<(RenderReport, Vec<GpuInfo>)> {
    use crate::session::{Devices, HandOff};
    let pixels = (opts.width * opts.height) as u64;
    let total: Option<u64> = match opts.budget {
        Budget::Spp(s) => Some(s as u64 * pixels),
        Budget::Seconds(_) => None,
    };
    // The work item where path tracing's graph takes over, when the render gets there.
    let hand_off = match (variant.cache.path_from, total) {
        (0, _) => None,
        (from, Some(t)) if t <= from as u64 * pixels => None,
        (from, _) => Some(from as u64 * pixels),
    };
    let per_device = |t: u64| t.div_ceil(ctxs.len() as u64);
    let records = cache.records.len();
    let sessions = hybrid_sessions(
        ctxs,
        (res, build_time),
        cache,
        variant,
        opts,
        gpu_opts,
        total.map(|t| per_device(t.min(hand_off.unwrap_or(u64::MAX)))),
    )?;
    let mut hybrid = Devices::new(sessions)?;
    let on = devices_text(ctxs);
    let report = match hand_off {
        None => crate::render::render_passes(&mut hybrid, opts, &Default::default()),
        Some(b) => {
            // Path tracing's sessions, set up before the render's clock starts, as the
            // hybrid graph's are.
            let path_variant = crate::integrators::path_variant(variant);
            let path = ctxs
                .iter()
                .map(|ctx| {
                    GpuSession::from_resources(
                        ctx.clone(),
                        (res, build_time),
                        &path_variant,
                        gpu_opts,
                        total.map(|t| per_device(t - b)),
                        crate::render_gpu::SessionGraph::Integrator,
                    )
                    .with_context(|| {
                        format!("building the hand-off's path session on {}", ctx.describe())
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            let mut both = HandOff::new(hybrid, Devices::new(path)?, variant.cache.path_from)?;
            let report = crate::render::render_passes(&mut both, opts, &Default::default());
            hybrid = both.first;
            report
        }
    }
    .with_context(|| format!("hybrid render on {on}"))?;
    let sessions = &hybrid.sessions;
    if opts.progress {
        let count = |c: &str| sessions.iter().map(|s| s.exec.counter(c)).sum::<u64>();
        let (lookups, misses) = (
            count(slots::COUNT_CACHE_LOOKUPS),
            count(slots::COUNT_CACHE_MISSES),
        );
        eprintln!(
            "hybrid (gpu render on {on}, pool {}, {} batches{}): {records} records, render {:.3} s, {misses} of {lookups} lookups missed ({:.3} %)",
            sessions.iter().map(|s| s.pool).sum::<usize>(),
            sessions.iter().map(|s| s.batches).max().unwrap_or(0),
            match hand_off {
                Some(_) => format!(", path tracing from sample {}", variant.cache.path_from),
                None => String::new(),
            },
            report.elapsed.as_secs_f64(),
            100.0 * misses as f64 / lookups.max(1) as f64
        );
    }
    Ok((report, sessions.iter().map(|s| s.info()).collect()))
}

/// The devices of a render, for messages: the one's name, or how many.
fn devices_text(ctxs: &[Arc<GpuContext>]) -> String {
    match ctxs {
        [one] => one.describe(),
        many => format!("{} devices ({})", many.len(), many[0].describe()),
    }
}

/// [`render_with_cache_devices`] on one device.
pub fn render_with_cache(
    ctx: Arc<GpuContext>,
    res: &SceneResources,
    build_time: Duration,
    cache: Arc<IrradianceCache>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
) -> Result<RenderReport> {
    let (report, infos) =
        render_with_cache_devices(&[ctx], res, build_time, cache, variant, opts, gpu_opts)?;
    if let Some(info) = infos.first() {
        crate::render_gpu::set_last_info(info);
    }
    Ok(report)
}
