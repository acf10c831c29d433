//! The render: one dispatch ([`render_outcome`]) over integrator × adaptive × backend ×
//! device count, one driver over its steps ([`render_resources`]: the cache, the sessions,
//! the loop) and the one loop of whole passes ([`render_passes`]); the adaptive loop is
//! [`adaptive_passes`]. What a render made comes back as a [`RenderOutcome`].

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use rayflow_accel::AccelStats;
use rayflow_gi::cache::IrradianceCache;
use rayflow_kernels::config::{Backend, GpuCount, Integrator, Variant};
use rayflow_kernels::{gpu as kgpu, slots, SceneResources};
use rayflow_pipeline::gpu::{wgpu, GpuContext, GpuError, GpuOptions};
use rayflow_pipeline::StageTimings;
use rayflow_scenes::Scene;

use crate::cpu_session::{scene_resources, CpuSession};
use crate::integrators;
use crate::render_adaptive::{adaptive_passes, AdaptiveReport};
use crate::render_cache::BuiltCache;
use crate::render_cache::MissPass;
use crate::render_gpu::{GpuInfo, GpuSession};
use crate::session::{Devices, HandOff, Session, TimeLeft};

/// How long to render: a sample count per pixel or a wall-time budget.
#[derive(Clone, Copy, Debug)]
pub enum Budget {
    Spp(u32),
    Seconds(f64),
}

impl Budget {
    /// What is left of a time budget after `spent` seconds (of a cache build, say): at
    /// least a moment, since a time budget always renders its first pass anyway.
    pub fn after(self, spent: f64) -> Budget {
        match self {
            Budget::Seconds(s) => Budget::Seconds((s - spent).max(1e-3)),
            b => b,
        }
    }
}

#[derive(Clone, Debug)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    pub budget: Budget,
    pub progress: bool,
    /// Screen tile size for the work order.
    pub tile: u32,
    /// The share of the image this process renders (`--part K/N`); None: all of it.
    pub part: Option<Part>,
}

/// Part `index` of `count` of an image (`--part K/N`, K from 0): the pixels that device
/// `index` of `count` would trace ([`Devices`]: runs of the Z-ordered pixels dealt out in
/// turn, so each part is spread over the image and costs about the same). The films of the
/// parts add up to the one-process film bit for bit (`rayflow merge`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Part {
    pub index: u32,
    pub count: u32,
}

impl std::str::FromStr for Part {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Part, String> {
        let bad = || format!("'{s}': expected K/N with 0 <= K < N (the K-th of N parts, from 0)");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        match index < count {
            true => Ok(Part { index, count }),
            false => Err(bad()),
        }
    }
}

impl std::fmt::Display for Part {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

pub use crate::film::{Film, HandedOff};

#[derive(Clone, Debug)]
pub struct RenderReport {
    pub film: Film,
    pub spp: f64,
    pub elapsed: Duration,
    pub build_time: Duration,
    pub rays_traced: u64,
    pub shadow_rays: u64,
    pub paths: u64,
    pub bad_samples: u64,
    pub timings: StageTimings,
    pub accel: AccelStats,
    pub backend: &'static str,
    pub pool_bytes: usize,
    pub graph_text: String,
}

impl RenderReport {
    /// Add the counters and stage times of `other`, a report of another session of the
    /// same render (another device's, or the sessions before and after a hand-off); the
    /// film is the caller's.
    pub fn add_counters(&mut self, other: &RenderReport) {
        self.rays_traced += other.rays_traced;
        self.shadow_rays += other.shadow_rays;
        self.paths += other.paths;
        self.bad_samples += other.bad_samples;
        self.pool_bytes += other.pool_bytes;
        self.timings.merge(&other.timings);
    }

    pub fn mrays_per_s(&self) -> f64 {
        self.rays_traced as f64 / self.elapsed.as_secs_f64().max(1e-9) / 1e6
    }
}

/// Where a render starts: a continuation of an earlier render of the same scene, camera,
/// size and seed stream (a resumable reference). The default starts from scratch.
#[derive(Clone, Debug, Default)]
pub struct Resume {
    /// Sample index (pass) of the first sample this render takes; earlier passes are in `film`.
    pub start_sample: u32,
    /// The film sums of passes `0..start_sample`, which this render adds to. Its sums must
    /// be the raw f32 sums (not means) for the result to equal one uninterrupted render.
    pub film: Option<Film>,
    /// With a time budget, finish the pass in progress when time runs out, so every pixel
    /// has the same sample count (a reference must not have uneven pixels).
    pub whole_passes: bool,
}

/// Everything a render made: its report, and what its integrator and driver made on the
/// way (the irradiance cache of `direct+cache` and `hybrid`, the adaptive driver's tiles).
pub struct RenderOutcome {
    pub report: RenderReport,
    pub cache: Option<CacheOutcome>,
    pub adaptive: Option<AdaptiveReport>,
    /// The GPU summaries, one per device (none on the CPU).
    pub gpu: Vec<GpuInfo>,
}

/// The cache a render built before its samples.
pub struct CacheOutcome {
    pub built: BuiltCache,
    /// The hybrid's miss passes (none for `direct+cache`).
    pub miss_passes: Vec<MissPass>,
    /// The build and the miss passes, part of the report's `elapsed`.
    pub seconds: f64,
}

/// Render `scene` with `variant`.
pub fn render(scene: Arc<Scene>, variant: &Variant, opts: &RenderOptions) -> Result<RenderReport> {
    Ok(render_outcome(scene, variant, opts)?.report)
}

/// Where a render runs: the CPU's cores, or one GPU session per context (several: one
/// [`Devices`] composite), with the executor options of the GPU sessions.
pub enum Target {
    Cpu,
    Gpu {
        ctxs: Vec<Arc<GpuContext>>,
        options: GpuOptions,
    },
}

impl Target {
    /// The variant's `backend` and `gpus`: `gpu`, any Vulkan adapter (an error without
    /// one); `auto`, a real GPU when there is one, else the CPU. The flag says whether
    /// `auto` chose the GPU (a render the GPU refuses then falls back to the CPU).
    pub fn of(variant: &Variant) -> Result<(Target, bool)> {
        let first = match variant.backend {
            Backend::Cpu => return Ok((Target::Cpu, false)),
            Backend::Gpu => crate::render_gpu::gpu_context()?,
            Backend::Auto => match crate::render_gpu::auto_context() {
                Some(ctx) => ctx,
                None => {
                    eprintln!("backend auto: no hardware GPU adapter, using the CPU");
                    return Ok((Target::Cpu, false));
                }
            },
        };
        let ctxs = match variant.gpu_count() != GpuCount::N(1) {
            true => {
                drop(first);
                crate::render_gpu::contexts(variant)?
            }
            false => vec![first],
        };
        // The executor options the installed setup gives (the global `--gpu-*` flags).
        let options = crate::setup::current().executor;
        let target = Target::Gpu { ctxs, options };
        let (backend, integrator) = (variant.backend, variant.integrator);
        eprintln!("backend {backend}: {integrator} on {}", target.describe());
        Ok((target, backend == Backend::Auto))
    }

    /// The devices, for messages: the CPU, one adapter's name, or how many.
    pub fn describe(&self) -> String {
        match self {
            Target::Cpu => "the CPU".into(),
            Target::Gpu { ctxs, .. } => match &ctxs[..] {
                [one] => one.describe(),
                many => format!("{} GPUs ({})", many.len(), many[0].describe()),
            },
        }
    }
}

/// The one dispatch of a render over integrator × adaptive × backend × device count, used
/// by `rayflow render`, `bench` and `study`: the variant's [`Target`], then [`render_on`].
/// A combination without a meaning is an error ([`check_combination`]), never a render of
/// something else.
pub fn render_outcome(
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
) -> Result<RenderOutcome> {
    check_combination(variant)?;
    let (target, auto) = Target::of(variant)?;
    match render_on(&target, scene.clone(), variant, opts) {
        Err(e) if auto && crate::render_gpu::is_refusal(&e) => {
            eprintln!("backend auto: the GPU cannot take this render ({e:#}); using the CPU");
            let cpu = Variant {
                backend: Backend::Cpu,
                ..variant.clone()
            };
            render_on(&Target::Cpu, scene, &cpu, opts)
        }
        r => r,
    }
}

/// The combinations of integrator, adaptive sampling, backend and device count that have
/// no meaning, as errors naming the keys.
pub fn check_combination(v: &Variant) -> Result<()> {
    let several = v.gpu_count() != GpuCount::N(1);
    if several && v.backend == Backend::Cpu {
        bail!(
            "{}: keys 'gpus' and 'backend': gpus = {} needs backend gpu or auto (the CPU backend renders on one machine's cores)",
            v.source,
            v.gpus
        );
    }
    if v.integrator == Integrator::DirectCache && v.adaptive.enabled {
        bail!(
            "{}: keys 'integrator' and 'adaptive.enabled': direct+cache renders the cache's own image, which has no noise for adaptive sampling to follow (adaptive sampling with the cache is integrator hybrid)",
            v.source
        );
    }
    Ok(())
}

/// Render `scene` with `variant`, continuing from `resume` (a resumable reference): plain
/// `path` or `direct` on the CPU. `opts.budget` counts the *new* samples; the report's
/// film holds all of them and the report's `spp` counts only the new ones.
pub fn render_resumed(
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
    resume: &Resume,
) -> Result<RenderReport> {
    let resuming = resume.start_sample > 0 || resume.film.is_some() || resume.whole_passes;
    if !resuming {
        return render(scene, variant, opts);
    }
    check_combination(variant)?;
    anyhow::ensure!(
        !variant.adaptive.enabled && !variant.integrator.has_cache(),
        "{}: resuming a render (a reference) needs a plain path or direct render, not integrator {}{}",
        variant.source,
        variant.integrator,
        if variant.adaptive.enabled { " with adaptive.enabled" } else { "" }
    );
    anyhow::ensure!(
        variant.backend == Backend::Cpu,
        "{}: key 'backend': resuming a render (a reference) needs backend cpu",
        variant.source
    );
    let res = scene_resources(scene, variant, opts.width, opts.height)?;
    Ok(render_resources(&Target::Cpu, res, None, variant, opts, resume)?.report)
}

/// Render `scene` with `variant` on `target`: the scene's resources (after a check that
/// its tables fit each GPU), then [`render_resources`]. A failure on a lost device says so
/// first.
pub fn render_on(
    target: &Target,
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
) -> Result<RenderOutcome> {
    let ctxs: &[Arc<GpuContext>] = match target {
        Target::Cpu => &[],
        Target::Gpu { ctxs, .. } => ctxs,
    };
    for ctx in ctxs {
        // Before the accel is built: a scene whose tables cannot fit the device stops here.
        kgpu::fit::check(
            &scene.name,
            kgpu::fit::lower_bound_lens(&scene.size()),
            &kgpu::fit::DeviceFit::of(ctx),
            true,
        )?;
    }
    let resources = scene_resources(scene, variant, opts.width, opts.height)?;
    crate::memory::log("building the accel");
    render_resources(target, resources, None, variant, opts, &Resume::default()).map_err(|e| {
        for ctx in ctxs {
            // A failure on a lost device is the loss's consequence (a poll delivers the
            // device-lost callback).
            let _ = ctx.device.poll(wgpu::PollType::Poll);
            if let Some(why) = ctx.lost() {
                return e.context(GpuError::DeviceLost(format!(
                    "{why} (on {}; the render cannot go on)",
                    ctx.describe()
                )));
            }
        }
        e
    })
}

/// The render of `variant`'s integrator over resources already built (with their accel's
/// build time) on `target`, every combination through the same steps:
/// 1. `direct+cache` and `hybrid`: the irradiance cache, unless `cache` brings one built
///    before, on the target's first device (the hybrid's miss passes after it); a time
///    budget's render gets what the cache left.
/// 2. The sessions: one per device of the target, each with the integrator's graph (and the
///    cache uploaded); on several devices one [`Devices`] composite; a GPU hybrid hands its
///    samples from `cache.path_from` on to path tracing's own graph ([`HandOff`]).
/// 3. The loop: [`adaptive_passes`] with `adaptive.enabled`, else [`render_passes`]
///    (continuing from `resume`).
pub fn render_resources(
    target: &Target,
    (res, build_time): (SceneResources, Duration),
    cache: Option<Arc<IrradianceCache>>,
    variant: &Variant,
    opts: &RenderOptions,
    resume: &Resume,
) -> Result<RenderOutcome> {
    anyhow::ensure!(
        (res.camera.width, res.camera.height) == (opts.width, opts.height),
        "resources for {}x{}, a render of {}x{}",
        res.camera.width,
        res.camera.height,
        opts.width,
        opts.height
    );
    let has_cache = variant.integrator.has_cache();
    let (res, built) = match (has_cache, &cache) {
        (true, None) => {
            let (res, built) = crate::render_cache::build_on(target, res, variant, opts)?;
            (res, Some(built))
        }
        _ => (res, None),
    };
    let cache = match has_cache {
        true => cache.or_else(|| built.as_ref().map(|b| b.built.cache.clone())),
        false => None,
    };
    let cache_seconds = built.as_ref().map_or(0.0, |c| c.seconds);
    let mut render_opts = opts.clone();
    render_opts.budget = opts.budget.after(cache_seconds);
    let mut session = sessions(target, (res, build_time), cache, variant, &render_opts)?;
    if let Some(part) = opts.part {
        anyhow::ensure!(
            !variant.adaptive.enabled && matches!(opts.budget, Budget::Spp(_)),
            "{}: --part {part}: a render splits into parts with --spp and without adaptive.enabled (a time budget or the adaptive scheduler decides its samples from the whole image)",
            variant.source
        );
        session = Box::new(Devices::part(
            session,
            part.index as usize,
            part.count as usize,
        )?);
    }
    let mut adaptive = match variant.adaptive.enabled {
        true => Some(adaptive_passes(&mut *session, variant, &render_opts)?),
        false => None,
    };
    let mut report = match &adaptive {
        Some(ad) => ad.report.clone(),
        None => render_passes(&mut *session, &render_opts, resume)?,
    };
    if let Some(c) = &built {
        report.elapsed += Duration::from_secs_f64(c.seconds);
        report.rays_traced += c.built.report.gather_rays;
    }
    if let Some(ad) = &mut adaptive {
        ad.report = report.clone();
    }
    if opts.progress && has_cache {
        let (lookups, misses) = (
            session.counter(slots::COUNT_CACHE_LOOKUPS),
            session.counter(slots::COUNT_CACHE_MISSES),
        );
        eprintln!(
            "{} on {}: {} records, cache {:.3} s, render {:.3} s, {misses} of {lookups} lookups missed ({:.3} %)",
            variant.integrator,
            target.describe(),
            built.as_ref().map_or(0, |c| c.built.cache.records.len()),
            cache_seconds,
            report.elapsed.as_secs_f64() - cache_seconds,
            100.0 * misses as f64 / lookups.max(1) as f64
        );
    }
    let gpu = session.gpu_infos();
    for info in &gpu {
        eprintln!("{}", crate::render_gpu::describe(info, &report));
    }
    Ok(RenderOutcome {
        report,
        cache: built,
        adaptive,
        gpu,
    })
}

/// The session of a render on `target` of the variant's integrator's graph (over `cache`
/// where it has one): a [`CpuSession`], one [`GpuSession`], or a [`Devices`] composite of
/// one per GPU; a GPU hybrid whose render reaches `cache.path_from` is a [`HandOff`] to
/// sessions of path tracing's own graph, set up here, before the render's clock, as the
/// hybrid graph's are. The GPU sessions hold their own copies of everything, so the host's
/// resources are dropped here.
fn sessions(
    target: &Target,
    (res, build_time): (SceneResources, Duration),
    cache: Option<Arc<IrradianceCache>>,
    variant: &Variant,
    opts: &RenderOptions,
) -> Result<Box<dyn Session + Send>> {
    let hybrid = variant.integrator == Integrator::Hybrid && cache.is_some();
    let Target::Gpu { ctxs, options } = target else {
        let graph = integrators::build_graph_with(&res.scene.features(), variant, cache)?;
        let size = (opts.width, opts.height);
        let session = Box::new(CpuSession::new(res, size, build_time, graph, variant));
        return Ok(
            match hybrid && !variant.adaptive.enabled && variant.cache.path_from > 0 {
                true => Box::new(HandOff::new(session, None, variant.cache.path_from)?),
                false => session,
            },
        );
    };
    let pixels = (opts.width * opts.height) as u64;
    let total: Option<u64> = match opts.budget {
        Budget::Spp(s) if !variant.adaptive.enabled => Some(s as u64 * pixels),
        _ => None,
    };
    // The work item where path tracing's graph takes over, when a plain render gets there.
    let from = variant.cache.path_from as u64 * pixels;
    let hand_off =
        hybrid && !variant.adaptive.enabled && from > 0 && total.is_none_or(|t| t > from);
    let make = |cache: Option<&Arc<IrradianceCache>>,
                v: &Variant,
                total: Option<u64>|
     -> Result<Box<dyn Session + Send>> {
        let mut all = ctxs
            .iter()
            .map(|ctx| -> Result<Box<dyn Session + Send>> {
                let session = GpuSession::from_resources(
                    ctx.clone(),
                    (&res, build_time),
                    v,
                    options,
                    total.map(|t| t.div_ceil(ctxs.len() as u64)),
                    cache.cloned(),
                );
                let what = || {
                    format!(
                        "building the {} GPU session on {}",
                        v.integrator,
                        ctx.describe()
                    )
                };
                Ok(Box::new(session.with_context(what)?))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(match all.len() {
            1 => all.remove(0),
            _ => Box::new(Devices::new(all)?),
        })
    };
    let session = match hand_off {
        false => make(cache.as_ref(), variant, total)?,
        true => {
            let first = make(cache.as_ref(), variant, total.map(|t| t.min(from)))?;
            let path = integrators::path_variant(variant);
            let second = make(None, &path, total.map(|t| t - from))?;
            Box::new(HandOff::new(first, Some(second), variant.cache.path_from)?)
        }
    };
    drop(res);
    crate::memory::log("dropping the host's accel");
    Ok(session)
}

/// The one render loop: whole passes over the image (every pixel one sample per pass, tiles
/// in Z-curve order) through `session` until `opts.budget` is spent, continuing from
/// `resume`, on whichever backend the session runs ([`Session`]).
pub fn render_passes<S: Session + ?Sized>(
    session: &mut S,
    opts: &RenderOptions,
    resume: &Resume,
) -> Result<RenderReport> {
    let (w, h) = session.size();
    anyhow::ensure!(
        (w, h) == (opts.width, opts.height),
        "a session of {w}x{h} for a render of {}x{}",
        opts.width,
        opts.height
    );
    let pixels = (w * h) as usize;
    let order = rayflow_gi::tiles::pixel_order(w, h, opts.tile);
    if let Some(f) = &resume.film {
        session.load_film(f)?;
    }

    let first: u64 = resume.start_sample as u64 * pixels as u64;
    let (total_items, time_budget) = match opts.budget {
        Budget::Spp(s) => (Some(s as u64 * pixels as u64), None),
        Budget::Seconds(s) => (None, Some(s)),
    };
    session.prepare(&order, total_items, time_budget)?;
    let bar = progress_bar(opts, total_items);
    let t0 = Instant::now();
    // global work index: pass = next / pixels, pixel = order[next % pixels]
    let mut next: u64 = first;
    // With whole passes, the end of the pass in progress once the time budget is spent.
    let mut pass_end: Option<u64> = None;
    loop {
        let remaining = match total_items {
            Some(t) => first + t - next,
            None => pass_end.map_or(u64::MAX, |e| e - next),
        };
        if remaining == 0 {
            break;
        }
        if let (Some(s), None) = (time_budget, pass_end) {
            if t0.elapsed().as_secs_f64() >= s {
                // A time budget always finishes the first pass: every pixel gets a sample,
                // however short the budget (a hybrid render's is what its cache build left).
                let first_pass_done = next >= first + pixels as u64;
                if first_pass_done
                    && (!resume.whole_passes || (next - first).is_multiple_of(pixels as u64))
                {
                    break;
                }
                // The end of the pass in progress (or of the first, not begun).
                pass_end = Some((next + 1).div_ceil(pixels as u64) * pixels as u64);
                continue;
            }
        }
        let time = match (time_budget, pass_end) {
            (Some(budget), None) => Some(TimeLeft {
                budget,
                elapsed: t0.elapsed().as_secs_f64(),
            }),
            _ => None,
        };
        let n = (session.next_batch(time, next - first) as u64).min(remaining) as usize;
        session.trace_range(&order, next, n)?;
        next += n as u64;
        if let Some(b) = &bar {
            match opts.budget {
                Budget::Spp(_) => b.set_position(next - first),
                Budget::Seconds(s) => {
                    b.set_position(((t0.elapsed().as_secs_f64() / s) * 1000.0).min(1000.0) as u64)
                }
            }
        }
    }
    session.finish()?;
    let elapsed = t0.elapsed();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    session.report((next - first) as f64 / pixels as f64, elapsed)
}

fn progress_bar(opts: &RenderOptions, total: Option<u64>) -> Option<indicatif::ProgressBar> {
    if !opts.progress {
        return None;
    }
    let (len, style) = match total {
        Some(t) => (
            t,
            "{spinner} rendering [{elapsed_precise}] {wide_bar} {percent}% (eta {eta})",
        ),
        None => (
            1000,
            "{spinner} rendering [{elapsed_precise}] {wide_bar} {percent}% of the time budget",
        ),
    };
    let b = indicatif::ProgressBar::new(len);
    b.set_style(
        indicatif::ProgressStyle::with_template(style)
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    Some(b)
}
