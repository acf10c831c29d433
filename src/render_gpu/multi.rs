//! A render over several devices (`--gpus N|all`): one [`GpuSession`] per device,
//! each with its own copy of the scene, accel and slots. The image is cut into units of
//! whole tiles; a device that has room (has finished its last unit) takes the next unit
//! from a shared counter and traces every sample of its pixels, in ascending sample order.
//! Each pixel is traced on one device only and its samples are added in the order a single
//! device adds them, so the films merge on the host by addition (the other devices hold
//! exact zeros there) into the image one device gives, bit for bit, whatever the number of
//! devices or which device took which unit: seeds depend on pixel and sample only.
//! Adaptive renders share tiles the same way, pass by pass
//! (`render_adaptive::gpu::render_adaptive_devices`). The hybrid integrator runs both
//! drivers over sessions of its graph with the cache, built once, uploaded to each device
//! (`render_hybrid::gpu::render_hybrid_devices`, through [`render_sessions`]).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rayflow_pipeline::gpu::{AdapterPolicy, GpuContext, GpuError, GpuOptions};
use rayflow_pipeline::variant::GpuCount;
use rayflow_pipeline::Variant;
use rayflow_scenes::Scene;

use super::{GpuInfo, GpuSession};
use crate::render::{Budget, Film, RenderOptions, RenderReport};
use crate::render_adaptive::gpu::layer_batches;

/// The devices of the variant's `gpus` key, opened with the installed setup's context
/// options (`--gpu-logical-devices` makes up for missing adapters with logical devices).
pub fn contexts(variant: &Variant) -> Result<Vec<Arc<GpuContext>>> {
    let n = match variant.gpu_count() {
        GpuCount::All => None,
        GpuCount::N(n) => Some(n),
    };
    let options = crate::setup::current().context;
    let ctxs = GpuContext::open_many(AdapterPolicy::Any, n, &options).map_err(|e| {
        let hint = matches!(e, GpuError::NoAdapter(_)) && !options.logical_devices;
        let e = anyhow::Error::new(e);
        match hint {
            true => e.context(
                "opening the GPUs (--gpu-logical-devices opens those asked for beyond the adapters found as logical devices on the first)",
            ),
            false => e.context("opening the GPUs"),
        }
    })?;
    Ok(ctxs.into_iter().map(Arc::new).collect())
}

/// Units of work: runs of consecutive tiles, about eight per device (so a faster device
/// takes more of them), each as its pixels (Z order inside a tile).
fn units(w: u32, h: u32, tile: u32, devices: usize) -> Vec<Vec<u32>> {
    let tiles = rayflow_gi::tiles::tiles(w, h, tile);
    let per = tiles.len().div_ceil(8 * devices.max(1)).max(1);
    tiles
        .chunks(per)
        .map(|c| {
            c.iter()
                .flat_map(|t| rayflow_gi::tiles::tile_pixels_morton(t, w))
                .collect()
        })
        .collect()
}

/// The samples per pixel of a render over several devices: `opts.budget` must be
/// `--spp` (a time budget would cut the units unevenly).
pub fn spp_budget(variant: &Variant, opts: &RenderOptions) -> Result<u32> {
    match opts.budget {
        Budget::Spp(spp) => Ok(spp),
        Budget::Seconds(_) => anyhow::bail!(
            "{}: key 'gpus': a render over several GPUs takes --spp (a time budget would cut the units unevenly)",
            variant.source
        ),
    }
}

/// Work items per device of a render of `spp` samples per pixel at `w` × `h` over
/// `devices` devices (caps each session's pool).
pub fn work_per_device(spp: u32, w: u32, h: u32, devices: usize) -> u64 {
    (spp as u64 * (w * h) as u64).div_ceil(devices.max(1) as u64)
}

/// Render `scene` at `opts.budget` samples per pixel over `ctxs`: one session of the
/// variant's integrator graph per device, then [`render_sessions`].
pub fn render_devices(
    ctxs: &[Arc<GpuContext>],
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
) -> Result<(RenderReport, Vec<GpuInfo>)> {
    anyhow::ensure!(!ctxs.is_empty(), "a GPU render needs a device");
    let spp = spp_budget(variant, opts)?;
    let (w, h) = (opts.width, opts.height);
    let layout = super::gpu_layout(variant)?;
    let per_device = work_per_device(spp, w, h, ctxs.len());
    let mut sessions = Vec::new();
    for ctx in ctxs {
        sessions.push(GpuSession::new(
            ctx.clone(),
            scene.clone(),
            variant,
            (w, h),
            gpu_opts,
            layout,
            Some(per_device),
        )?);
    }
    render_sessions(&mut sessions, variant, opts)
}

/// The tile-unit driver over sessions already built, one per device, each with the same
/// graph (the variant's own: [`render_devices`]; the hybrid graph with its cache uploaded:
/// `render_hybrid::gpu::render_with_cache_devices`) and an empty film of `opts.width` ×
/// `opts.height`: every pixel gets `opts.budget` samples (`--spp` only), the films are
/// merged on the host. The sessions stay with the caller (their counters, after
/// [`GpuExecutor::finish`](rayflow_pipeline::gpu::GpuExecutor::finish)).
pub fn render_sessions(
    sessions: &mut [GpuSession],
    variant: &Variant,
    opts: &RenderOptions,
) -> Result<(RenderReport, Vec<GpuInfo>)> {
    anyhow::ensure!(!sessions.is_empty(), "a GPU render needs a device");
    let spp = spp_budget(variant, opts)?;
    let (w, h) = (opts.width, opts.height);
    for s in sessions.iter() {
        anyhow::ensure!(
            (s.width, s.height) == (w, h),
            "a GPU session of {}x{} for a render of {w}x{h}",
            s.width,
            s.height
        );
    }
    let units = units(w, h, opts.tile, sessions.len());
    let next = AtomicUsize::new(0);
    let warm: Vec<&GpuContext> = sessions.iter().map(|s| s.ctx.as_ref()).collect();
    super::warm_clocks_before_timing(&warm)?;
    let t0 = Instant::now();
    let results = crate::session::on_each(sessions, |_, session| -> Result<()> {
        let mut batches = Vec::new();
        loop {
            let u = next.fetch_add(1, Ordering::Relaxed);
            let Some(px) = units.get(u) else {
                break;
            };
            batches.clear();
            layer_batches(px, &vec![0; px.len()], spp, session.pool, &mut batches);
            for (items, samples, period) in &batches {
                session.run_items(items, samples, *period)?;
            }
        }
        let d = session.ctx.describe();
        session
            .exec
            .finish()
            .with_context(|| format!("finishing the GPU render on {d}"))
    });
    for r in results {
        r?;
    }
    merged_report(sessions, spp as f64, t0.elapsed())
}

/// The report of a render over `sessions`: their films added, their counters and stage
/// times summed.
pub fn merged_report(
    sessions: &[GpuSession],
    spp: f64,
    elapsed: Duration,
) -> Result<(RenderReport, Vec<GpuInfo>)> {
    let first = sessions.first().context("no session")?;
    let mut film: Film = first.film()?;
    for s in &sessions[1..] {
        film.add(&s.film()?);
    }
    let (mut report, _) = first.report_with(film, spp, elapsed)?;
    let mut infos = vec![first.info()];
    for s in &sessions[1..] {
        let (r, info) = s.report_with(empty_film(), spp, elapsed)?;
        report.add_counters(&r);
        infos.push(info);
    }
    Ok((report, infos))
}

/// A film of no pixels (the other sessions' reports only lend their counters).
fn empty_film() -> Film {
    Film {
        width: 0,
        height: 0,
        sum: Vec::new(),
        sum_odd: Vec::new(),
        sum_even: Vec::new(),
        count: Vec::new(),
    }
}
