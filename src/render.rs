//! The render driver: builds the accel, the resources and the integrator's graph, feeds the
//! CPU executor batches of work (pass by pass, tile by tile, Z-curve inside tiles), and
//! turns the film into an image.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use glam::Vec4;
use rayflow_accel::AccelStats;
use rayflow_kernels::config::{Backend, GpuCount, Integrator, Variant};
use rayflow_pipeline::StageTimings;
use rayflow_scenes::Scene;

use crate::cpu_session::CpuSession;
use crate::image_io::RgbImage;
use crate::render_adaptive::AdaptiveReport;
use crate::render_cache::BuiltCache;
use crate::render_hybrid::MissPass;
use crate::session::{Session, TimeLeft};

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

    /// Whether a time budget started at `t0` is spent with `done` work items of a
    /// `pixels`-pixel image traced: its seconds have passed and the first pass is done
    /// (every pixel has a sample, however short the budget). Never for a sample budget.
    pub fn time_spent(self, t0: Instant, done: u64, pixels: usize) -> bool {
        match self {
            Budget::Seconds(s) => t0.elapsed().as_secs_f64() >= s && done >= pixels as u64,
            Budget::Spp(_) => false,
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
}

/// The accumulated film: per-pixel sums as the store stage wrote them.
#[derive(Clone, Debug)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub sum: Vec<Vec4>,
    pub sum_odd: Vec<Vec4>,
    pub sum_even: Vec<Vec4>,
    pub count: Vec<u32>,
}

impl Film {
    fn mean_of(&self, sums: &[Vec4], counts: impl Fn(usize) -> f32) -> RgbImage {
        let mut img = RgbImage::new(self.width, self.height);
        for (i, px) in img.data.iter_mut().enumerate() {
            let c = counts(i);
            if c > 0.0 {
                let m = sums[i] / c;
                *px = [m.x, m.y, m.z];
            }
        }
        img
    }

    /// The image: sum / count per pixel.
    pub fn image(&self) -> RgbImage {
        self.mean_of(&self.sum, |i| self.count[i] as f32)
    }

    /// Add `other`'s samples (a film of the same size: another device's, or the same
    /// render's later samples from another session).
    pub fn add(&mut self, other: &Film) {
        let add = |a: &mut Vec<Vec4>, b: &[Vec4]| a.iter_mut().zip(b).for_each(|(x, y)| *x += *y);
        add(&mut self.sum, &other.sum);
        add(&mut self.sum_odd, &other.sum_odd);
        add(&mut self.sum_even, &other.sum_even);
        self.count
            .iter_mut()
            .zip(&other.count)
            .for_each(|(x, y)| *x += *y);
    }

    /// Means of the odd- and of the even-indexed samples (for noise estimates).
    pub fn odd_even_images(&self) -> (RgbImage, RgbImage) {
        // Samples 0..count alternate even, odd: count/2 odd ones, the rest even.
        let odd = self.mean_of(&self.sum_odd, |i| (self.count[i] / 2) as f32);
        let even = self.mean_of(&self.sum_even, |i| {
            (self.count[i] - self.count[i] / 2) as f32
        });
        (odd, even)
    }
}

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
        for (n, d, c) in &other.timings.stages {
            match self.timings.stages.iter_mut().find(|e| e.0 == *n) {
                Some(e) => {
                    e.1 += *d;
                    e.2 += *c;
                }
                None => self.timings.stages.push((n, *d, *c)),
            }
        }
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

/// The one dispatch of a render over integrator × adaptive × backend × device count, used
/// by `rayflow render`, `bench` and `study`: the integrator picks its driver (the cache
/// first for `direct+cache` and `hybrid`), the driver its backend and devices. A
/// combination without a driver is an error ([`check_combination`]), never a render of
/// something else.
pub fn render_outcome(
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
) -> Result<RenderOutcome> {
    check_combination(variant)?;
    match variant.integrator {
        Integrator::Hybrid => {
            let hy = crate::render_hybrid::render_hybrid(scene, variant, opts)?;
            Ok(RenderOutcome {
                report: hy.report,
                cache: Some(CacheOutcome {
                    built: hy.built,
                    miss_passes: hy.miss_passes,
                    seconds: hy.cache_seconds,
                }),
                adaptive: hy.adaptive,
            })
        }
        Integrator::DirectCache => {
            let (report, built) = crate::render_cache::render_with_cache(scene, variant, opts)?;
            let seconds = built.report.total_s;
            Ok(RenderOutcome {
                report,
                cache: Some(CacheOutcome {
                    built,
                    miss_passes: Vec::new(),
                    seconds,
                }),
                adaptive: None,
            })
        }
        _ if variant.adaptive.enabled => {
            let ad = crate::render_adaptive::render_adaptive(scene, variant, opts)?;
            Ok(RenderOutcome {
                report: ad.report.clone(),
                cache: None,
                adaptive: Some(ad),
            })
        }
        _ => Ok(RenderOutcome {
            report: render_plain(scene, variant, opts, &Resume::default())?,
            cache: None,
            adaptive: None,
        }),
    }
}

/// The combinations of integrator, adaptive sampling, backend and device count that have
/// no driver, as errors naming the keys.
pub fn check_combination(v: &Variant) -> Result<()> {
    let several = v.gpu_count() != GpuCount::N(1);
    if several && v.backend == Backend::Cpu {
        bail!(
            "{}: keys 'gpus' and 'backend': gpus = {} needs backend gpu or auto (the CPU backend renders on one machine's cores)",
            v.source,
            v.gpus
        );
    }
    if v.integrator == Integrator::DirectCache {
        if v.adaptive.enabled {
            bail!(
                "{}: keys 'integrator' and 'adaptive.enabled': direct+cache renders the cache's own image and has no adaptive driver (adaptive sampling with the cache is integrator hybrid)",
                v.source
            );
        }
        if several {
            bail!(
                "{}: keys 'integrator' and 'gpus': direct+cache renders on one device (integrator hybrid spreads a cached render over several)",
                v.source
            );
        }
    }
    Ok(())
}

/// Render `scene` with `variant`, continuing from `resume`: the plain (non-adaptive,
/// cacheless) drivers, CPU backend only when resuming. `opts.budget` counts the *new*
/// samples; the report's film holds all of them and the report's `spp` counts only the
/// new ones.
pub fn render_resumed(
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
    resume: &Resume,
) -> Result<RenderReport> {
    let resuming = resume.start_sample > 0 || resume.film.is_some() || resume.whole_passes;
    if variant.adaptive.enabled || variant.integrator.has_cache() {
        anyhow::ensure!(
            !resuming,
            "{}: resuming a render (a reference) needs a plain path or direct render, not integrator {}{}",
            variant.source,
            variant.integrator,
            if variant.adaptive.enabled { " with adaptive.enabled" } else { "" }
        );
        return Ok(render_outcome(scene, variant, opts)?.report);
    }
    check_combination(variant)?;
    if resuming && variant.backend != Backend::Cpu {
        anyhow::bail!(
            "{}: key 'backend': resuming a render (a reference) needs backend cpu",
            variant.source
        );
    }
    render_plain(scene, variant, opts, resume)
}

/// A plain (non-adaptive, cacheless) render on the variant's backend, its combination
/// already checked.
fn render_plain(
    scene: Arc<Scene>,
    variant: &Variant,
    opts: &RenderOptions,
    resume: &Resume,
) -> Result<RenderReport> {
    match variant.backend {
        Backend::Cpu => {}
        Backend::Gpu => {
            eprintln!("backend gpu: rendering on the GPU executor");
            return crate::render_gpu::render(scene, variant, opts);
        }
        Backend::Auto => match crate::render_gpu::auto_context() {
            Some(ctx) => {
                eprintln!("backend auto: using the GPU ({})", ctx.describe());
                return crate::render_gpu::render_with(ctx, scene, variant, opts);
            }
            None => eprintln!("backend auto: no hardware GPU adapter, using the CPU"),
        },
    }
    let (w, h) = (opts.width, opts.height);
    let (res, build_time) = crate::cpu_session::scene_resources(scene.clone(), variant, w, h)?;
    let graph = crate::integrators::build_graph(&scene.features(), variant)?;
    let mut session = CpuSession::new(res, (w, h), build_time, graph, variant);
    render_passes(&mut session, opts, resume)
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
                let p = pixels as u64;
                pass_end = Some(if next == first {
                    first + p
                } else {
                    next.div_ceil(p) * p
                });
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
