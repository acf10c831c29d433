//! One CPU render session: the scene's accel and kernel resources, an executor for an
//! integrator's graph, and the film. Every CPU driver (progressive, adaptive, cache passes)
//! builds one and feeds it (pixel, sample) work items; only the order and the stopping rule
//! differ between drivers.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use glam::Vec4;
use rayflow_accel::AccelStats;
use rayflow_kernels::config::Variant;
use rayflow_kernels::{slots, KernelSettings, SceneResources};
use rayflow_pipeline::{CpuExecutor, Sizes, StageGraph};
use rayflow_scenes::Scene;

use crate::render::{Film, HandedOff, RenderReport};
use crate::session::{Session, TimeLeft};
use rayflow_gi::adaptive::{tile_error, Criterion, Pass, PixelSums, TileScheduler};

/// Validate the scene, build the variant's accel over it and the kernels' resources at
/// `width`×`height`. Returns the resources and the accel build time.
pub fn scene_resources(
    scene: Arc<Scene>,
    variant: &Variant,
    width: u32,
    height: u32,
) -> Result<(SceneResources, Duration)> {
    scene
        .validate()
        .with_context(|| format!("scene '{}'", scene.name))?;
    let kind = variant.accel.cpu();
    let t = Instant::now();
    // Flat `kind` for a scene without instances; two-level over `kind` otherwise. A GPU
    // render's accel skips the CPU-only views (the GPU walks its own layout of it).
    let user = match variant.backend {
        rayflow_kernels::config::Backend::Gpu => rayflow_accel::AccelUse::Gpu,
        _ => rayflow_accel::AccelUse::Cpu,
    };
    let accel = rayflow_kernels::motion::build_scene_accel_for(kind, &scene, user)
        .map_err(|e| anyhow::anyhow!("building {}: {e}", kind.name()))?;
    let build = t.elapsed();
    Ok((
        SceneResources::new(
            scene,
            accel,
            width,
            height,
            KernelSettings::from_variant(variant),
        ),
        build,
    ))
}

/// Paths in flight: the variant's pool, but never more than 64 per pixel of the image.
pub fn pool_size(variant: &Variant, pixels: usize) -> usize {
    variant.pool.paths.min(pixels.max(64) * 64).max(64)
}

pub struct CpuSession {
    pub res: SceneResources,
    pub exec: CpuExecutor<SceneResources>,
    pub pool: usize,
    pub width: u32,
    pub height: u32,
    pub build_time: Duration,
    pub accel: AccelStats,
    pub graph_text: String,
    /// Where the render hands off to path tracing ([`CpuSession::hand_off_at`]).
    hand_off: Option<CpuHandOff>,
}

/// A hybrid render's hand-off on the CPU: one graph traces every sample (the lookup
/// schedule stops looking the cache up from `from` on), and the film as it stood at the
/// hand-off is kept, so the report can tell the samples after it apart (crate::film).
struct CpuHandOff {
    from: u32,
    at_hand_off: Option<Film>,
}

impl CpuSession {
    /// A session for `graph` over resources built by [`scene_resources`].
    pub fn new(
        res: SceneResources,
        (width, height): (u32, u32),
        build_time: Duration,
        graph: StageGraph<SceneResources>,
        variant: &Variant,
    ) -> CpuSession {
        let pixels = (width * height) as usize;
        let pool = pool_size(variant, pixels);
        let graph_text = graph.to_text();
        let sizes = Sizes {
            path_pool: pool,
            pixels,
            per_path: vec![(slots::SHADOW_PER_PATH, variant.shadow.rays as usize)],
        };
        let mut exec = CpuExecutor::new(graph, &sizes);
        for c in slots::CACHE_COUNTERS {
            exec.store.add_counter(c);
        }
        let accel = res.accel.stats().clone();
        CpuSession {
            res,
            exec,
            pool,
            width,
            height,
            build_time,
            accel,
            graph_text,
            hand_off: None,
        }
    }

    /// Keep the samples from sample index `from` on apart in the report's film, as a
    /// hand-off to path tracing's own sessions does on the GPU.
    pub fn hand_off_at(&mut self, from: u32) {
        self.hand_off = Some(CpuHandOff {
            from,
            at_hand_off: None,
        });
    }

    /// Trace `items` (pixel, sample index) in pool-sized batches, in the given order.
    pub fn trace(&mut self, items: &[(u32, u32)]) -> Result<()> {
        for chunk in items.chunks(self.pool) {
            {
                let mut px = self.exec.store.get_mut::<u32>(slots::WORK, "items")?;
                let mut sm = self.exec.store.get_mut::<u32>(slots::WORK, "sample")?;
                for (k, &(p, s)) in chunk.iter().enumerate() {
                    px[k] = p;
                    sm[k] = s;
                }
            }
            self.exec.store.set_queue_len(slots::WORK, chunk.len())?;
            self.exec.run_batch(&self.res)?;
        }
        Ok(())
    }

    /// The film's odd and even sums (for per-tile convergence), borrowed.
    pub fn with_odd_even<T>(&self, f: impl FnOnce(&[Vec4], &[Vec4]) -> T) -> Result<T> {
        let odd = self.exec.store.get::<Vec4>(slots::FILM, "sum_odd")?;
        let even = self.exec.store.get::<Vec4>(slots::FILM, "sum_even")?;
        Ok(f(&odd, &even))
    }

    pub fn film(&self) -> Result<Film> {
        let s = &self.exec.store;
        Ok(Film {
            width: self.width,
            height: self.height,
            sum: s.get::<Vec4>(slots::FILM, "sum")?.to_vec(),
            sum_odd: s.get::<Vec4>(slots::FILM, "sum_odd")?.to_vec(),
            sum_even: s.get::<Vec4>(slots::FILM, "sum_even")?.to_vec(),
            count: s.get::<u32>(slots::FILM, "count")?.to_vec(),
            handed_off: None,
        })
    }

    /// The report of what this session traced: `spp` is the mean samples per pixel.
    pub fn report(&self, spp: f64, elapsed: Duration) -> Result<RenderReport> {
        let pixels = (self.width * self.height) as usize;
        let film_bytes = pixels * (3 * 16 + 4);
        let s = &self.exec.store;
        let mut film = self.film()?;
        if let Some(CpuHandOff {
            from,
            at_hand_off: Some(before),
        }) = &self.hand_off
        {
            film.handed_off = Some(Box::new(HandedOff {
                from: *from,
                film: film.minus(before),
            }));
        }
        Ok(RenderReport {
            spp,
            film,
            elapsed,
            build_time: self.build_time,
            rays_traced: s.counter(slots::COUNT_RAYS),
            shadow_rays: s.counter(slots::COUNT_SHADOW_RAYS),
            paths: s.counter(slots::COUNT_PATHS),
            bad_samples: s.counter(slots::COUNT_BAD_SAMPLES),
            timings: self.exec.timings.clone(),
            accel: self.accel.clone(),
            backend: "cpu",
            pool_bytes: s.bytes().saturating_sub(film_bytes),
            graph_text: self.graph_text.clone(),
        })
    }
}

impl Session for CpuSession {
    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    fn prepare(&mut self, _order: &[u32], _total: Option<u64>, _time: Option<f64>) -> Result<()> {
        Ok(())
    }

    fn next_batch(&self, time: Option<TimeLeft>, done: u64) -> usize {
        match time {
            Some(t) => time_budget_batch(t, done, self.pool),
            None => self.pool,
        }
    }

    fn trace_range(&mut self, order: &[u32], next: u64, n: usize) -> Result<()> {
        let pixels = order.len() as u64;
        if let Some(h) = &self.hand_off {
            let b = h.from as u64 * pixels;
            if h.at_hand_off.is_none() && next + n as u64 > b {
                if next < b {
                    self.trace_range(order, next, (b - next) as usize)?;
                }
                let film = self.film()?;
                if let Some(h) = &mut self.hand_off {
                    h.at_hand_off = Some(film);
                }
                let start = next.max(b);
                return self.trace_range(order, start, (next + n as u64 - start) as usize);
            }
        }
        {
            let mut items = self.exec.store.get_mut::<u32>(slots::WORK, "items")?;
            let mut samples = self.exec.store.get_mut::<u32>(slots::WORK, "sample")?;
            for k in 0..n {
                let g = next + k as u64;
                items[k] = order[(g % pixels) as usize];
                samples[k] = (g / pixels) as u32;
            }
        }
        self.exec.store.set_queue_len(slots::WORK, n)?;
        self.exec.run_batch(&self.res)?;
        Ok(())
    }

    fn pool(&self) -> usize {
        self.pool
    }

    fn trace_tiles(
        &mut self,
        sched: &TileScheduler,
        tiles: &[(usize, u32)],
        criterion: Criterion,
    ) -> Result<(u64, Vec<f32>)> {
        let pass = Pass {
            index: 0,
            tiles: tiles.to_vec(),
        };
        let mut work = Vec::new();
        sched.work_items(&pass, &mut work);
        self.trace(&work)?;
        let errors = self.with_odd_even(|odd, even| {
            tiles
                .iter()
                .map(|&(t, k)| {
                    let ts = &sched.tiles[t];
                    let samples = ts.samples + k;
                    tile_error(
                        criterion,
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
                .collect()
        })?;
        Ok((work.len() as u64, errors))
    }

    fn host_bytes_per_path(&self) -> Option<u64> {
        Some((self.exec.store.bytes() / self.pool.max(1)) as u64)
    }

    fn finish(&mut self) -> Result<()> {
        Ok(())
    }

    fn load_film(&mut self, f: &Film) -> Result<()> {
        let (w, h) = (self.width, self.height);
        let n = (w * h) as usize;
        if f.width != w
            || f.height != h
            || [
                f.sum.len(),
                f.sum_odd.len(),
                f.sum_even.len(),
                f.count.len(),
            ] != [n; 4]
        {
            anyhow::bail!(
                "resuming: the earlier film is {}x{} with {} pixels, this render is {w}x{h}",
                f.width,
                f.height,
                f.count.len()
            );
        }
        let st = &mut self.exec.store;
        st.get_mut::<Vec4>(slots::FILM, "sum")?
            .copy_from_slice(&f.sum);
        st.get_mut::<Vec4>(slots::FILM, "sum_odd")?
            .copy_from_slice(&f.sum_odd);
        st.get_mut::<Vec4>(slots::FILM, "sum_even")?
            .copy_from_slice(&f.sum_even);
        st.get_mut::<u32>(slots::FILM, "count")?
            .copy_from_slice(&f.count);
        Ok(())
    }

    fn report(&self, spp: f64, elapsed: Duration) -> Result<RenderReport> {
        CpuSession::report(self, spp, elapsed)
    }
    fn counter(&self, name: &str) -> u64 {
        self.exec.store.counter(name)
    }
}

/// Paths in the next CPU batch under a time budget, `done` paths in: the budget is only
/// checked between batches, so a batch is kept to about an eighth of the budget (and to
/// the time left) at the rate measured so far, or a full pool of 131072 paths would overrun
/// a 0.1 s budget several times on a small CPU. The first batch, before any rate is known,
/// is 1024 paths.
fn time_budget_batch(t: TimeLeft, done: u64, pool: usize) -> usize {
    const FIRST: usize = 1024;
    if done == 0 || t.elapsed <= 0.0 {
        return FIRST.min(pool);
    }
    let rate = done as f64 / t.elapsed;
    let slice = (t.budget / 8.0)
        .min((t.budget - t.elapsed).max(0.0))
        .max(1e-3);
    ((rate * slice) as usize).clamp(256.min(pool), pool)
}
