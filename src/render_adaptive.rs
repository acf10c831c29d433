//! Adaptive rendering: the tile scheduler of `gi::adaptive` decides which tiles trace how
//! many paths per pass; one loop ([`adaptive_passes`]) hands each pass's tiles to the
//! sessions ([`Session`]: the CPU's, or one GPU session per device); each traces its tiles
//! and returns their errors, computed from the film's odd/even sums of those tiles only (on
//! the GPU the same reduction runs on the device and only the per-tile array comes back,
//! [`gpu`]).
//!
//! Budgets: `--spp N` is the hard cap per pixel (tiles that converge earlier stop earlier);
//! `--time T` stops after the pass that crosses T, with `adaptive.max_spp` as the cap.

use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use rayflow_gi::adaptive::{
    tmax_from_budget, Criterion, SchedulerSettings, TileEnd, TileScheduler,
};
use rayflow_kernels::config::{Backend, ConvergenceCriterion, Variant};
use rayflow_kernels::SceneResources;
use rayflow_pipeline::StageGraph;
use rayflow_scenes::Scene;

pub mod gpu;

use crate::cpu_session::{scene_resources, CpuSession};
use crate::render::{Budget, RenderOptions, RenderReport};
use crate::session::Session;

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
        // `gpus` other than 1: one session per device, tiles shared out.
        let ctxs = if variant.gpu_count() == rayflow_kernels::config::GpuCount::N(1) {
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

/// The adaptive loop over any integrator graph whose input is (pixel, sample) work, on
/// the CPU.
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
    let run = adaptive_passes(
        std::slice::from_mut(&mut session),
        settings,
        opts,
        || Ok(()),
    )?;
    let pixels = (opts.width * opts.height) as f64;
    let report = session.report(run.samples as f64 / pixels, run.elapsed)?;
    Ok(run.into_report(report))
}

/// What a session returns from a pass: (index in the pass, error) of its tiles, and the
/// work items it traced.
type TileShare = (Vec<(usize, f32)>, u64);

/// What [`adaptive_passes`] did: the scheduler at the end, the samples traced and the time.
pub struct AdaptiveRun {
    pub sched: TileScheduler,
    pub samples: u64,
    pub elapsed: std::time::Duration,
}

impl AdaptiveRun {
    /// The adaptive report around the render's `report`.
    pub fn into_report(self, report: RenderReport) -> AdaptiveReport {
        let sched = &self.sched;
        let count = |e: TileEnd| sched.tiles.iter().filter(|t| t.end == Some(e)).count();
        AdaptiveReport {
            sample_map: sched.sample_map(),
            passes: sched.passes(),
            tiles: sched.tiles.len(),
            converged: count(TileEnd::Converged),
            capped: count(TileEnd::Capped),
            unfinished: sched.tiles.iter().filter(|t| t.end.is_none()).count(),
            tmax: sched.settings.tmax,
            report,
        }
    }
}

/// The one adaptive loop, over one session or several (one per GPU), each with the same
/// graph and an empty film of `opts.width` × `opts.height`. The scheduler (one, on the
/// host) picks each pass's tiles; a tile belongs to the session it was first handed to,
/// the one with the fewest tiles of the pass so far, for as long as it is active, so its
/// film and statistics stay there. Every pass the sessions trace their tiles at the same
/// time and return their errors; the scheduler decides the next pass from all of them.
/// Each pixel is traced by one session only, in ascending sample order, so the films add
/// up to the image one session gives, whatever the number of sessions. `before_clock` runs
/// just before the clock starts (the GPU's clock warm-up). The sessions are finished.
pub fn adaptive_passes<S: Session + Send>(
    sessions: &mut [S],
    settings: SchedulerSettings,
    opts: &RenderOptions,
    before_clock: impl FnOnce() -> Result<()>,
) -> Result<AdaptiveRun> {
    anyhow::ensure!(!sessions.is_empty(), "an adaptive render needs a session");
    let (w, h) = (opts.width, opts.height);
    for s in sessions.iter() {
        let (sw, sh) = s.size();
        anyhow::ensure!(
            (sw, sh) == (w, h),
            "a session of {sw}x{sh} for an adaptive render of {w}x{h}"
        );
    }
    let mut sched = new_scheduler(w, h, settings, opts.budget);
    let mut owner: Vec<Option<usize>> = vec![None; sched.tiles.len()];
    before_clock()?;
    let t0 = Instant::now();
    let mut samples = 0u64;
    while let Some(pass) = sched.next_pass() {
        // Each session's share of the pass: (index in the pass, tile, samples).
        let mut share: Vec<Vec<(usize, usize, u32)>> = vec![Vec::new(); sessions.len()];
        for (i, &(t, k)) in pass.tiles.iter().enumerate() {
            let d = *owner[t].get_or_insert_with(|| {
                (0..share.len())
                    .min_by_key(|&d| share[d].len())
                    .unwrap_or(0)
            });
            share[d].push((i, t, k));
        }
        let crit = sched.settings.criterion;
        let sched_ref = &sched;
        let trace = |session: &mut S, mine: &[(usize, usize, u32)]| -> Result<TileShare> {
            if mine.is_empty() {
                return Ok((Vec::new(), 0));
            }
            let tiles: Vec<(usize, u32)> = mine.iter().map(|&(_, t, k)| (t, k)).collect();
            let n = session.trace_tiles(sched_ref, &tiles)?;
            let errors = session.tile_errors(sched_ref, &tiles, crit)?;
            Ok((mine.iter().map(|m| m.0).zip(errors).collect(), n))
        };
        let trace = &trace;
        let results: Vec<Result<TileShare>> = match &mut sessions[..] {
            [one] => vec![trace(one, &share[0])],
            many => crate::session::on_each(many, |d, session| trace(session, &share[d])),
        };
        let mut errors = vec![f32::INFINITY; pass.tiles.len()];
        for r in results {
            let (errs, n) = r.with_context(|| format!("adaptive pass {}", pass.index))?;
            samples += n;
            for (i, e) in errs {
                errors[i] = e;
            }
        }
        sched.finish_pass(&pass, &errors);
        if time_is_up(&sched, opts.budget, t0) {
            break;
        }
    }
    for s in sessions.iter_mut() {
        s.finish()?;
    }
    Ok(AdaptiveRun {
        sched,
        samples,
        elapsed: t0.elapsed(),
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
