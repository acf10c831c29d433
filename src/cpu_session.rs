//! The CPU session: the scene's accel and kernel resources, the CPU executor for one
//! graph, and the film, behind the [`Session`] trait that the render's one loop drives.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use glam::Vec4;
use rayflow_kernels::config::Variant;
use rayflow_kernels::{slots, KernelSettings, SceneResources};
use rayflow_pipeline::timed_batches::slice_of_budget;
use rayflow_pipeline::{CpuExecutor, Sizes, StageGraph};
use rayflow_scenes::Scene;

use crate::render::{Film, RenderReport};
use crate::session::{fill_work, GraphReport, Session, TimeLeft};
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
    pub graph: GraphReport,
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
        let report = GraphReport::new(
            (width, height),
            "cpu",
            build_time,
            res.accel.stats(),
            &graph,
        );
        let sizes = Sizes {
            path_pool: pool,
            pixels,
            per_path: vec![(slots::SHADOW_PER_PATH, variant.shadow.rays as usize)],
        };
        let mut exec = CpuExecutor::new(graph, &sizes);
        for c in slots::CACHE_COUNTERS {
            exec.store.add_counter(c);
        }
        CpuSession {
            res,
            exec,
            pool,
            graph: report,
        }
    }

    /// Trace `items` (pixel, sample index) in pool-sized batches, in the given order.
    pub fn trace(&mut self, items: &[(u32, u32)]) -> Result<()> {
        for chunk in items.chunks(self.pool) {
            self.run_batch(chunk.len(), |px, sm| {
                for (k, &item) in chunk.iter().enumerate() {
                    (px[k], sm[k]) = item;
                }
            })?;
        }
        Ok(())
    }

    /// One batch of `n` work items, their pixels and sample indices written by `fill`.
    fn run_batch(&mut self, n: usize, fill: impl FnOnce(&mut [u32], &mut [u32])) -> Result<()> {
        {
            let mut px = self.exec.store.get_mut::<u32>(slots::WORK, "items")?;
            let mut sm = self.exec.store.get_mut::<u32>(slots::WORK, "sample")?;
            fill(&mut px[..n], &mut sm[..n]);
        }
        self.exec.store.set_queue_len(slots::WORK, n)?;
        Ok(self.exec.run_batch(&self.res)?)
    }

    pub fn film(&self) -> Result<Film> {
        let s = &self.exec.store;
        let (width, height) = self.graph.size;
        Ok(Film {
            width,
            height,
            sum: s.get::<Vec4>(slots::FILM, "sum")?.to_vec(),
            sum_odd: s.get::<Vec4>(slots::FILM, "sum_odd")?.to_vec(),
            sum_even: s.get::<Vec4>(slots::FILM, "sum_even")?.to_vec(),
            count: s.get::<u32>(slots::FILM, "count")?.to_vec(),
            handed_off: None,
        })
    }
}

impl Session for CpuSession {
    fn size(&self) -> (u32, u32) {
        self.graph.size
    }

    fn next_batch(&self, time: Option<TimeLeft>, done: u64) -> usize {
        match time {
            Some(t) => slice_of_budget(t.budget, t.elapsed, done, self.pool),
            None => self.pool,
        }
    }

    fn trace_range(&mut self, order: &[u32], next: u64, n: usize) -> Result<()> {
        self.run_batch(n, |px, sm| fill_work(order, next, px, sm))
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
        let odd = self.exec.store.get::<Vec4>(slots::FILM, "sum_odd")?;
        let even = self.exec.store.get::<Vec4>(slots::FILM, "sum_even")?;
        let errors = tiles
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
            .collect();
        Ok((work.len() as u64, errors))
    }

    fn host_bytes_per_path(&self) -> Option<u64> {
        Some((self.exec.store.bytes() / self.pool.max(1)) as u64)
    }

    fn load_film(&mut self, f: &Film) -> Result<()> {
        let (w, h) = self.graph.size;
        let n = (w * h) as usize;
        let lens = [
            f.sum.len(),
            f.sum_odd.len(),
            f.sum_even.len(),
            f.count.len(),
        ];
        anyhow::ensure!(
            (f.width, f.height) == (w, h) && lens == [n; 4],
            "resuming: the earlier film is {}x{} with {} pixels, this render is {w}x{h}",
            f.width,
            f.height,
            f.count.len()
        );
        let st = &mut self.exec.store;
        for (column, sums) in [
            ("sum", &f.sum),
            ("sum_odd", &f.sum_odd),
            ("sum_even", &f.sum_even),
        ] {
            st.get_mut::<Vec4>(slots::FILM, column)?
                .copy_from_slice(sums);
        }
        st.get_mut::<u32>(slots::FILM, "count")?
            .copy_from_slice(&f.count);
        Ok(())
    }

    /// The report of what this session traced: `spp` is the mean samples per pixel.
    fn report(&self, spp: f64, elapsed: Duration) -> Result<RenderReport> {
        let film = self.film()?;
        let s = &self.exec.store;
        let timings = self.exec.timings.clone();
        let counter = |c: &str| s.counter(c);
        let report = self
            .graph
            .report(film, spp, elapsed, counter, timings, s.bytes() as u64);
        Ok(report)
    }
    fn counter(&self, name: &str) -> u64 {
        self.exec.store.counter(name)
    }
}
