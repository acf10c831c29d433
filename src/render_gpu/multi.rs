//! A render over several devices (`--gpus N|all`): one [`GpuSession`] per device, each
//! with its own copy of the scene, accel and slots, driven by the one render loop as one
//! [`Devices`](crate::session::Devices) session: every pixel belongs to one device, which
//! adds its samples in ascending sample order, so the films merge on the host by addition
//! (the other devices hold exact zeros there) into the image one device gives, bit for
//! bit: seeds depend on pixel and sample only. Adaptive renders share tiles pass by pass
//! (`render_adaptive::adaptive_passes` over the sessions). The hybrid integrator runs
//! both over sessions of its graph with the cache, built once, uploaded to each device
//! (`render_hybrid::gpu::render_hybrid_devices`).

use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use rayflow_kernels::config::{GpuCount, Variant};
use rayflow_pipeline::gpu::{AdapterPolicy, GpuContext, GpuError, GpuOptions};
use rayflow_scenes::Scene;

use super::{GpuInfo, GpuSession};
use crate::render::{Budget, Film, RenderOptions, RenderReport};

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

/// Render `scene` over `ctxs`: one session of the variant's integrator graph per device,
/// driven by the one render loop as one [`Devices`](crate::session::Devices) session (each
/// device traces whole passes over its own pixels; `--spp` or `--time`).
pub fn render_devices(
    ctxs: &[Arc<GpuContext>],
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
    gpu_opts: &GpuOptions,
) -> Result<(RenderReport, Vec<GpuInfo>)> {
    anyhow::ensure!(!ctxs.is_empty(), "a GPU render needs a device");
    let (w, h) = (opts.width, opts.height);
    let per_device = work_per_device(opts, ctxs.len());
    let mut sessions = Vec::new();
    for ctx in ctxs {
        sessions.push(GpuSession::new(
            ctx.clone(),
            scene.clone(),
            variant,
            (w, h),
            gpu_opts,
            per_device,
        )?);
    }
    let mut devices = crate::session::Devices::new(sessions)?;
    let report = crate::render::render_passes(&mut devices, opts, &Default::default())?;
    let infos = devices.sessions.iter().map(|s| s.info()).collect();
    Ok((report, infos))
}

/// Work items per device of a render of `opts.budget` over `devices` devices, when it is
/// a sample count (caps each session's pool).
pub fn work_per_device(opts: &RenderOptions, devices: usize) -> Option<u64> {
    match opts.budget {
        Budget::Spp(spp) => {
            Some((spp as u64 * (opts.width * opts.height) as u64).div_ceil(devices.max(1) as u64))
        }
        Budget::Seconds(_) => None,
    }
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
