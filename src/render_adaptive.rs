//! The adaptive CPU driver (issue 6): the tile scheduler of `gi::adaptive` decides which
//! tiles trace how many paths per pass; the session traces them; the per-tile errors are
//! computed from the film's odd/even sums of the tiles of the pass only (on the GPU the same
//! reduction runs on the device and only the per-tile array comes back).
//!
//! With `--backend gpu` (or `auto` on a real GPU) the same loop runs on the GPU session,
//! with the tile statistics on the device ([`gpu`]).
//!
//! Budgets: `--spp N` is the hard cap per pixel (tiles that converge earlier stop earlier);
//! `--time T` stops after the pass that crosses T, with `adaptive.max_spp` as the cap.

use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use rayflow_gi::adaptive::{
    tile_error, tmax_from_budget, Criterion, PixelSums, SchedulerSettings, TileEnd, TileScheduler,
};
use rayflow_kernels::SceneResources;
use rayflow_pipeline::{Backend, ConvergenceCriterion, StageGraph, Variant};
use rayflow_scenes::Scene;

pub mod gpu;

use crate::cpu_session::{scene_resources, CpuSession};
use crate::render::{Budget, RenderOptions, RenderReport};

/// What an adaptive render did besides the image.
#[derive(Clone, Debug)]
pub struct AdaptiveReport {
    pub report: RenderReport,
    /// Samples per pixel, row-major.
    pub sample_map: Vec<u32>,
    pub passes: u32,
    pub tiles: usize,
    pub converged: usize,
    pub capped: usize,
    /// Tiles still active when the time budget ran out.
    pub unfinished: usize,
    pub tmax: usize,
}

pub fn criterion(c: ConvergenceCriterion) -> Criterion {
    match c {
        ConvergenceCriterion::OddEven => Criterion::OddEvenMax,
        ConvergenceCriterion::Normalised => Criterion::Normalised,
    }
}

/// The scheduler settings of `variant` for a render with `budget`; `bytes_per_path` sizes
/// TMAX from `adaptive.memory_mb` when `adaptive.tmax` is 0.
pub fn scheduler_settings(
    variant: &Variant,
    budget: Budget,
    bytes_per_path: u64,
) -> SchedulerSettings {
    let a = &variant.adaptive;
    let tmax = if a.tmax > 0 {
        a.tmax as usize
    } else {
        tmax_from_budget(
            (a.memory_mb as u64) << 20,
            bytes_per_path,
            a.tile,
            a.rays_per_pixel,
        )
    };
    SchedulerSettings {
        tile_size: a.tile,
        tmax,
        rays_per_pixel: a.rays_per_pixel,
        max_rays_per_pixel: a.max_rays_per_pixel,
        min_passes: a.min_passes,
        max_spp: match budget {
            Budget::Spp(n) => n.max(2),
            Budget::Seconds(_) => a.max_spp,
        },
        epsilon: a.epsilon,
        criterion: criterion(a.criterion),
    }
}

/// The scheduler for a render: progressive rounds under a time budget (every tile gets
/// its minimum passes before the budget may stop the render, then the cap doubles round by
/// round; see `gi::adaptive::scheduler`), the paper's sample-budgeted scheduler otherwise.
pub fn new_scheduler(
    width: u32,
    height: u32,
    settings: SchedulerSettings,
    budget: Budget,
) -> TileScheduler {
    let sched = TileScheduler::new(width, height, settings);
    match budget {
        Budget::Seconds(_) => sched.progressive(),
        Budget::Spp(_) => sched,
    }
}

/// A time budget stops the render once it is spent and the first round is done.
pub fn time_is_up(sched: &TileScheduler, budget: Budget, t0: Instant) -> bool {
    match budget {
        Budget::Seconds(s) => t0.elapsed().as_secs_f64() >= s && sched.first_round_done(),
        Budget::Spp(_) => false,
    }
}

/// Render `scene` adaptively with the variant's integrator graph.
pub fn render(scene: Arc<Scene>, variant: &Variant, opts: &RenderOptions) -> Result<RenderReport> {
    Ok(render_adaptive(scene, variant, opts)?.report)
}

/// Render adaptively on the variant's backend (`gpu`: any Vulkan adapter; `auto`: a real
/// GPU when there is one, else the CPU).
pub fn render_adaptive(
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
) -> Result<AdaptiveReport> {
    let ctx = match variant.backend {
        Backend::Cpu => None,
        Backend::Gpu => Some(crate::render_gpu::gpu_context()?),
        Backend::Auto => crate::render_gpu::auto_context(),
    };
    if let Some(ctx) = ctx {
        // `gpus` other than 1: one session per device, tiles shared out (issue 10).
        let ctxs = if variant.gpu_count() == rayflow_pipeline::variant::GpuCount::N(1) {
            vec![ctx]
        } else {
            crate::render_gpu::multi::contexts(variant)?
        };
        let (ad, infos) = gpu::render_adaptive_devices(&ctxs, scene, variant, opts)?;
        for info in &infos {
            eprintln!("{}", crate::render_gpu::describe(info, &ad.report));
        }
        if let Some(i) = infos.first() {
            crate::render_gpu::set_last_info(i);
        }
        return Ok(ad);
    }
    let features = scene.features();
    let graph = crate::integrators::build_graph(&features, variant)?;
    let (res, build_time) = scene_resources(scene, variant, opts.width, opts.height)?;
    render_graph(res, build_time, graph, variant, opts)
}

/// The adaptive loop over any integrator graph whose input is (pixel, sample) work.
pub fn render_graph(
    res: SceneResources,
    build_time: std::time::Duration,
    graph: StageGraph<SceneResources>,
    variant: &Variant,
    opts: &RenderOptions,
) -> Result<AdaptiveReport> {
    let mut session = CpuSession::new(res, (opts.width, opts.height), build_time, graph, variant);
    let bytes_per_path = (session.exec.store.bytes() / session.pool.max(1)) as u64;
    let settings = scheduler_settings(variant, opts.budget, bytes_per_path);
    let tmax = settings.tmax;
    let mut sched = new_scheduler(opts.width, opts.height, settings, opts.budget);
    let t0 = Instant::now();
    let mut work = Vec::new();
    let mut total_samples = 0u64;
    while let Some(pass) = sched.next_pass() {
        sched.work_items(&pass, &mut work);
        session.trace(&work)?;
        total_samples += work.len() as u64;
        let crit = sched.settings.criterion;
        let errors = session.with_odd_even(|odd, even| {
            pass.tiles
                .iter()
                .map(|&(t, k)| {
                    let ts = &sched.tiles[t];
                    let samples = ts.samples + k;
                    tile_error(
                        crit,
                        ts.pixels.iter().map(|&p| {
                            let (o, e) = (odd[p as usize], even[p as usize]);
                            PixelSums {
                                sum_odd: [o.x, o.y, o.z],
                                sum_even: [e.x, e.y, e.z],
                                samples,
                            }
                        }),
                    )
                })
                .collect::<Vec<f32>>()
        })?;
        sched.finish_pass(&pass, &errors);
        if time_is_up(&sched, opts.budget, t0) {
            break;
        }
    }
    let elapsed = t0.elapsed();
    let pixels = (opts.width * opts.height) as f64;
    let report = session.report(total_samples as f64 / pixels, elapsed)?;
    let count = |e: TileEnd| sched.tiles.iter().filter(|t| t.end == Some(e)).count();
    Ok(AdaptiveReport {
        sample_map: sched.sample_map(),
        passes: sched.passes(),
        tiles: sched.tiles.len(),
        converged: count(TileEnd::Converged),
        capped: count(TileEnd::Capped),
        unfinished: sched.tiles.iter().filter(|t| t.end.is_none()).count(),
        tmax,
        report,
    })
}

/// The sample-count map as an sRGB8 image (magma, log scale from 1 to the largest count).
pub fn sample_map_rgb8(map: &[u32]) -> Vec<u8> {
    let max = map.iter().copied().max().unwrap_or(1).max(2) as f64;
    map.iter()
        .flat_map(|&n| {
            let x = (n.max(1) as f64).ln() / max.ln();
            crate::metrics::magma_lut()[(x.clamp(0.0, 1.0) * 255.0).round() as usize]
        })
        .collect()
}
