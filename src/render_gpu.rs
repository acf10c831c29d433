//! The GPU session: the same work order, batches and report as the CPU session, run by the
//! GPU executor (the one driver, `render::render_resources`, makes one per device). The
//! scene is uploaded once (its accel's tables, triangles, materials, lights, camera, Sobol
//! table), every stage compiled once; per batch the session writes the work items (pixel,
//! sample) and the store period, and the bounce loop runs on the GPU.
//!
//! What the command line sets beyond the variant ([`crate::setup::Setup`], from the global
//! `--gpu-*` flags) reaches the contexts opened here (adapter, lowered limits, logical
//! devices) and the executor options of `render::Target::of` (trusted shaders, bounces per
//! sync, persistent workgroups, timestamps, slot clearing; each session sets `distribution`
//! from its variant); the variant's `pool.gpu_paths` and
//! `pool.gpu_mib` size the path pool (`choose_pool`). Each batch's wall time is a debug
//! event of [`BATCH_LOG`] (where a short time budget goes: the first batches of a render
//! run on idle clocks and cold caches).

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rayflow_gi::adaptive::{tile_batches, tile_job, Criterion, TileScheduler};
use rayflow_gi::cache::IrradianceCache;
use rayflow_kernels::config::PoolSettings;
use rayflow_kernels::config::{GpuCount, TraversalScheme, Variant};
use rayflow_kernels::gpu::tile_stats::GpuTileStats;
use rayflow_kernels::{gpu as kgpu, slots, SceneResources};
use rayflow_pipeline::gpu::{
    AdapterPolicy, ArenaLayout, GpuContext, GpuError, GpuExecutor, GpuOptions,
};
use rayflow_pipeline::timed_batches::TimedBatches;
use rayflow_pipeline::Sizes;

use crate::cpu_session::pool_size;
use crate::render::{Film, RenderReport};
use crate::session::{fill_work, GraphReport, Session, TimeLeft};

mod clock_warmup;

pub(crate) use clock_warmup::warm_clocks_before_timing;
pub use clock_warmup::{
    arm_clock_warmup, clock_warmups_taken, disarm_clock_warmup, ClockWarmup, WarmClocksWhen,
};

/// Statistics the GPU kernels count without a cache: the cached render's counters but the
/// cache's lookups and misses, its last two.
pub const STATS: &[&str] = slots::CACHE_COUNTERS.split_at(4).0;

/// What a GPU render reports beyond [`RenderReport`] (the sidecar's `gpu` object, under
/// the names given).
#[derive(Clone, Debug, serde::Serialize)]
pub struct GpuInfo {
    pub adapter: String,
    /// Sum of the sizes of every buffer the render allocated on the GPU: all are allocated
    /// up front and live until the end.
    pub gpu_bytes: u64,
    /// Peak GPU memory: `gpu_bytes` and the largest readback buffer of the film (one film
    /// column at a time is read back at the end).
    #[serde(rename = "peak_gpu_bytes")]
    pub peak_bytes: u64,
    pub slot_bytes: u64,
    /// Bytes of the scene's tables (bind group 1) and the storage buffers they take: one per
    /// table, more where a table is split into pages of the adapter's binding.
    #[serde(rename = "scene_table_bytes")]
    pub table_bytes: u64,
    #[serde(rename = "scene_storage_buffers")]
    pub table_buffers: u32,
    /// Of the tables' bytes: the textures (with the triangles' texture coordinates) and the
    /// environment map; 0 where the scene has none.
    pub texture_bytes: u64,
    pub environment_bytes: u64,
    /// The adapter's largest device-local memory heap, where Vulkan reports it.
    pub device_local_bytes: Option<u64>,
    /// Paths in flight per batch, and how it was chosen.
    #[serde(rename = "pool_paths")]
    pub pool: usize,
    pub pool_source: &'static str,
    pub batches: u64,
    pub timestamps: bool,
    /// Bounce iterations dispatched, and those of them that had live paths.
    pub loop_iterations: u64,
    pub loop_iterations_needed: u64,
    /// Waits for a readback of the counters.
    pub syncs: u64,
}

impl GpuInfo {
    /// The `gpu` object of the JSON sidecar: these fields, the paths per second and the
    /// per-stage GPU times of `report`.
    pub fn to_json(&self, report: &RenderReport) -> serde_json::Value {
        let t = &report.timings;
        let stages: Vec<serde_json::Value> = t.stages.iter()
            .map(|(n, d, c)| serde_json::json!({"stage": n, "gpu_seconds": d.as_secs_f64(), "dispatches": c}))
            .collect();
        let mut v = serde_json::to_value(self).unwrap_or_default();
        if let Some(o) = v.as_object_mut() {
            let paths_per_s = report.paths as f64 / report.elapsed.as_secs_f64().max(1e-9);
            let total = self.timestamps.then(|| t.total().as_secs_f64());
            o.insert("paths_per_s".into(), paths_per_s.into());
            o.insert("gpu_stage_seconds_total".into(), total.into());
            o.insert("gpu_stage_seconds".into(), stages.into());
        }
        v
    }
}

/// From now on [`gpu_context`] hands out one shared context (`rayflow bench`; each render
/// still has its own buffers and pipelines); single renders and the tests keep a fresh one.
pub use rayflow_pipeline::gpu::context::share_context as share_gpu_context;

/// Between the runs of one process (`rayflow bench`): settle the shared context
/// ([`settle_shared_context`](rayflow_pipeline::gpu::context::settle_shared_context); without
/// `probe`, `rayflow bench --no-settle-probe`, it only waits). Returns the probe's seconds.
pub fn settle_shared_gpu_context(probe: bool) -> Result<f64> {
    rayflow_pipeline::gpu::context::settle_shared_context(probe)
        .context("settling the shared GPU context between renders")
}

/// A context for `backend = "gpu"`: any Vulkan adapter (lavapipe included), else an error;
/// opened with the installed setup's [`ContextOptions`](rayflow_pipeline::gpu::ContextOptions).
pub fn gpu_context() -> Result<Arc<GpuContext>> {
    GpuContext::any_shared(&crate::setup::current().context)?
        .context("backend 'gpu': no Vulkan adapter")
}

/// The devices of the variant's `gpus` key, opened with the installed setup's context
/// options (`--gpu-logical-devices` makes up for missing adapters with logical devices).
pub fn contexts(variant: &Variant) -> Result<Vec<Arc<GpuContext>>> {
    let n = match variant.gpu_count() {
        GpuCount::All => None,
        GpuCount::N(n) => Some(n),
    };
    let options = crate::setup::current().context;
    let ctxs = GpuContext::open_many(AdapterPolicy::Any, n, &options).map_err(|e| {
        let hint = match matches!(e, GpuError::NoAdapter(_)) && !options.logical_devices {
            true => " (--gpu-logical-devices opens those asked for beyond the adapters found as logical devices on the first)",
            false => "",
        };
        anyhow::Error::new(e).context(format!("opening the GPUs{hint}"))
    })?;
    Ok(ctxs.into_iter().map(Arc::new).collect())
}

/// A context for `backend = "auto"`: a real GPU only; None (use the CPU) when there is none
/// or it cannot be opened (the reason goes to stderr). Opened with the installed setup's
/// context options, as [`gpu_context`].
pub fn auto_context() -> Option<Arc<GpuContext>> {
    match GpuContext::with_options(AdapterPolicy::RealGpu, &crate::setup::current().context) {
        Ok(Some(c)) => Some(Arc::new(c)),
        Ok(None) => None,
        Err(e) => {
            eprintln!("backend auto: the GPU could not be opened ({e})");
            None
        }
    }
}

/// Stop at once when a scene of `size` cannot fit the GPU a `backend = "gpu"` render would
/// open (the installed setup's adapter and limits; [`kgpu::fit`]): before the scene is
/// generated or its accel built. No adapter, or one that cannot be probed, is left to the
/// render to report.
pub fn preflight(scene: &str, size: &rayflow_scenes::SceneSize) -> Result<()> {
    let options = crate::setup::current().context;
    let Ok(Some(offer)) = GpuContext::probe_adapter(AdapterPolicy::Any, &options) else {
        return Ok(());
    };
    let fit = kgpu::fit::DeviceFit::from_limits(&offer.limits, offer.device_memory);
    kgpu::fit::check(scene, kgpu::fit::lower_bound_lens(size), &fit, true)
        .with_context(|| format!("on {} ({:?})", offer.info.name, offer.info.device_type))?;
    Ok(())
}

/// The tracing target of the GPU batch log: each batch's wall time, each clock warm-up's
/// submissions and the bench's settling between runs, as debug events (`rayflow --log
/// rayflow::gpu::batches=debug`).
pub const BATCH_LOG: &str = "rayflow::gpu::batches";

/// Whether the batch log is on (the clock warm-up's line is assembled only then).
pub(crate) fn batch_log_enabled() -> bool {
    tracing::enabled!(target: BATCH_LOG, tracing::Level::DEBUG)
}

/// A render the GPU cannot take at all (over its limits), as opposed to one that failed.
pub fn is_refusal(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<GpuError>()
            .is_some_and(GpuError::is_refusal)
    })
}

/// One render's GPU state: the scene uploaded, every stage compiled, the slots allocated
/// for a pool of paths. The render's loop feeds it through [`Session`]; a caller of its
/// own feeds it batches of (pixel, sample) work items ([`run_items`](Self::run_items)) and
/// reads the film at the end.
pub struct GpuSession {
    pub ctx: Arc<GpuContext>,
    pub exec: GpuExecutor<SceneResources>,
    pub pool: usize,
    pub pool_source: &'static str,
    pub batches: u64,
    pub graph: GraphReport,
    texture_bytes: u64,
    environment_bytes: u64,
    /// The work of a render through [`render_passes`](crate::render::render_passes), from
    /// [`Session::prepare`].
    feed: Option<WorkFeed>,
    /// The tile statistics of an adaptive render, made at its first pass.
    tile_stats: Option<GpuTileStats>,
}

/// How a [`GpuSession`] feeds the global work order to its device. A pool of whole passes
/// holds the same pixels in every batch: its work items are written once (sample index =
/// pass within the batch) and each batch only moves the sample base (batch word 1) on by
/// the passes before it. A partial pool's next batch is filled on another thread while the
/// GPU runs the current one.
struct WorkFeed {
    whole_passes: bool,
    /// Pixels of a pass (the order's) and work items of a full batch.
    pixels: usize,
    pool: usize,
    total: Option<u64>,
    items: Vec<u32>,
    samples: Vec<u32>,
    next_items: Vec<u32>,
    next_samples: Vec<u32>,
    /// The first work item `items` holds, when it holds a batch's.
    filled_from: Option<u64>,
    sizer: TimedBatches,
    t0: Instant,
}

impl GpuSession {
    /// A session over resources built by
    /// [`scene_resources`](crate::cpu_session::scene_resources) (`build_time` their accel
    /// build; the image is the resources' camera's) for the graph of the variant's
    /// integrator ([`integrators::build_graph_with`]): over `cache`, where it has one, with
    /// the cache's records and structure uploaded behind the scene's node words
    /// (kernels/src/gpu/cache.rs) and the cache's lookup/miss counters
    /// (render_cache::gpu::CACHE_STATS). `total_items` (work items of the whole render, if
    /// known) caps the pool.
    pub fn from_resources(
        ctx: Arc<GpuContext>,
        (res, build_time): (&SceneResources, Duration),
        variant: &Variant,
        gpu_opts: &GpuOptions,
        total_items: Option<u64>,
        cache: Option<Arc<IrradianceCache>>,
    ) -> Result<GpuSession> {
        let (w, h) = (res.camera.width, res.camera.height);
        let features = res.scene.features();
        let tables =
            kgpu::SceneTables::build_with(res, variant.accel).map_err(anyhow::Error::msg)?;
        let (texture_bytes, environment_bytes) =
            (tables.texture_bytes(), tables.environment_bytes());
        let graph = crate::integrators::build_graph_with(&features, variant, cache.clone())?;
        let (set, stats) = match &cache {
            None => (
                tables
                    .upload(&ctx)
                    .context("uploading the scene to the GPU")?,
                STATS,
            ),
            Some(cache) => (
                kgpu::cache::CacheTables::build(cache)
                    .upload_with_scene(&ctx, &tables)
                    .context("uploading the scene and the irradiance cache to the GPU")?,
                crate::render_cache::gpu::CACHE_STATS,
            ),
        };
        crate::memory::log("uploading the scene");
        let report = GraphReport::new((w, h), "gpu", build_time, res.accel.stats(), &graph);
        let pixels = (w * h) as usize;
        let per_path = per_path_sizes(variant, &set)?;
        let (pool, pool_source) = choose_pool(
            &ctx,
            &graph.slots,
            variant,
            &per_path,
            pixels,
            total_items,
            set.storage_buffers,
        )?;
        let sizes = Sizes {
            path_pool: pool,
            pixels,
            per_path,
        };
        let gpu_opts = GpuOptions {
            distribution: variant.traversal.distribution,
            ..gpu_opts.clone()
        };
        let exec = GpuExecutor::new(ctx.clone(), graph, &sizes, stats, set, gpu_opts)
            .with_context(|| format!("building the GPU pipeline for a pool of {pool} paths"))?;
        Ok(GpuSession {
            ctx,
            exec,
            pool,
            pool_source,
            batches: 0,
            graph: report,
            texture_bytes,
            environment_bytes,
            feed: None,
            tile_stats: None,
        })
    }

    /// Trace one batch: `items[i]` pixel, `samples[i]` its sample index (at most `pool`
    /// items), laid out so that items k and k + `period` share a pixel and the first
    /// `period` are distinct (0: every item a different pixel). The film accumulates.
    pub fn run_items(&mut self, items: &[u32], samples: &[u32], period: u32) -> Result<()> {
        anyhow::ensure!(
            items.len() == samples.len() && items.len() <= self.pool,
            "a GPU batch of {} items for a pool of {}",
            items.len(),
            self.pool
        );
        if items.is_empty() {
            return Ok(());
        }
        let n = items.len();
        run_work(&mut self.exec, Some((items, samples)), n, [period, 0])
            .with_context(|| self.batch_failed(format!("{n} work items")))?;
        self.batches += 1;
        Ok(())
    }

    /// What a failed batch's error says first: its number, `what` it ran and the device.
    fn batch_failed(&self, what: String) -> String {
        format!(
            "GPU batch {} ({what}) on {}",
            self.batches,
            self.ctx.describe()
        )
    }

    /// The film as it is on the GPU now (waits for the GPU).
    pub fn film(&self) -> Result<Film> {
        let f = slots::FILM;
        let columns = [(f, "sum"), (f, "sum_odd"), (f, "sum_even"), (f, "count")];
        let cols = self.exec.read_columns_bytes(&columns)?;
        Ok(Film {
            width: self.graph.size.0,
            height: self.graph.size.1,
            sum: bytemuck::pod_collect_to_vec(&cols[0]),
            sum_odd: bytemuck::pod_collect_to_vec(&cols[1]),
            sum_even: bytemuck::pod_collect_to_vec(&cols[2]),
            count: bytemuck::pod_collect_to_vec(&cols[3]),
            handed_off: None,
        })
    }

    /// The summary, after [`GpuExecutor::finish`].
    pub fn info(&self) -> GpuInfo {
        let exec = &self.exec;
        let pixels = self.graph.size.0 as u64 * self.graph.size.1 as u64;
        GpuInfo {
            adapter: self.ctx.describe(),
            gpu_bytes: exec.gpu_bytes(),
            peak_bytes: exec.gpu_bytes() + pixels * 16,
            slot_bytes: exec.slot_bytes(),
            table_bytes: exec.resources().bytes,
            table_buffers: exec.resources().storage_buffers,
            texture_bytes: self.texture_bytes,
            environment_bytes: self.environment_bytes,
            device_local_bytes: self.ctx.device_memory,
            pool: self.pool,
            pool_source: self.pool_source,
            batches: self.batches,
            timestamps: exec.has_timestamps(),
            loop_iterations: exec.loop_iterations,
            loop_iterations_needed: exec.loop_iterations_needed,
            syncs: exec.syncs,
        }
    }
}

/// One batch on `exec`: `n` work items, written first where `work` gives them (else the
/// items written before), with the batch words `[store period, sample base]`.
fn run_work(
    exec: &mut GpuExecutor<SceneResources>,
    work: Option<(&[u32], &[u32])>,
    n: usize,
    words: [u32; 2],
) -> Result<()> {
    if let Some((items, samples)) = work {
        exec.write_column(slots::WORK, "items", items)?;
        exec.write_column(slots::WORK, "sample", samples)?;
    }
    exec.set_queue_len(slots::WORK, n)?;
    exec.set_batch_words(&words)?;
    Ok(exec.run_batch()?)
}

impl Session for GpuSession {
    fn size(&self) -> (u32, u32) {
        self.graph.size
    }

    fn prepare(&mut self, order: &[u32], total: Option<u64>, time: Option<f64>) -> Result<()> {
        // A pass is the order's pixels: the whole film, or a device's share of it
        // (session::Devices). Batches of whole passes use the largest multiple of it that
        // the pool holds.
        let pixels = order.len();
        anyhow::ensure!(pixels > 0, "a GPU render over no pixels");
        let pool = match self.pool >= pixels {
            true => self.pool - self.pool % pixels,
            false => self.pool,
        };
        let whole_passes = pool.is_multiple_of(pixels);
        // A whole-pass pool's items are written once, here; a partial pool keeps two sets
        // on the host, the batch's and the next one's.
        let host = if whole_passes { 0 } else { pool };
        let feed = WorkFeed {
            whole_passes,
            pixels,
            pool,
            total,
            items: vec![0; host],
            samples: vec![0; host],
            next_items: vec![0; host],
            next_samples: vec![0; host],
            filled_from: None,
            sizer: TimedBatches::new(time, pool, pixels),
            t0: Instant::now(),
        };
        if whole_passes {
            let n = feed.len_at(pool, 0);
            let (mut items, mut samples) = (vec![0; pool], vec![0; pool]);
            fill_work(order, 0, &mut items[..n], &mut samples[..n]);
            self.exec.write_column(slots::WORK, "items", &items)?;
            self.exec.write_column(slots::WORK, "sample", &samples)?;
            self.ctx
                .flush_writes()
                .with_context(|| format!("writing the work items on {}", self.ctx.describe()))?;
        }
        // The render's clock starts after the whole-pass work items are written: they are
        // the same for every batch (set-up, like the scene's upload), and filling and
        // uploading a 2 GiB pool's 8.6 M of them took 66 ms on an H100, more than a 0.1-s
        // budget's render. A partial pool's batches fill their own items, inside the clock.
        warm_clocks_before_timing(&self.ctx)?;
        self.feed = Some(WorkFeed {
            t0: Instant::now(),
            ..feed
        });
        Ok(())
    }

    fn next_batch(&self, time: Option<TimeLeft>, _done: u64) -> usize {
        match (time, &self.feed) {
            (Some(t), Some(feed)) => feed.sizer.next_len(t.elapsed),
            (None, Some(feed)) => feed.pool,
            _ => self.pool,
        }
    }

    fn trace_range(&mut self, order: &[u32], next: u64, n: usize) -> Result<()> {
        let feed = self
            .feed
            .as_mut()
            .context("a GPU session traced work before it was prepared")?;
        let (pixels, pool) = (feed.pixels, feed.pool);
        anyhow::ensure!(n <= pool, "a GPU batch of {n} items for a pool of {pool}");
        let t_batch = Instant::now();
        // Store period: items k and k + pixels of a batch share a pixel (the batch is a run
        // of consecutive global work indices), and the first min(n, pixels) are distinct.
        let period = n.min(pixels) as u32;
        let after = next + n as u64;
        let exec = &mut self.exec;
        let ran = if feed.whole_passes {
            let base =
                u32::try_from(next / pixels as u64).context("more than 2^32 samples per pixel")?;
            run_work(exec, None, n, [period, base])
        } else {
            if feed.filled_from != Some(next) {
                fill_work(order, next, &mut feed.items[..n], &mut feed.samples[..n]);
            }
            let m = feed.len_at(pool, after);
            let WorkFeed {
                items,
                samples,
                next_items,
                next_samples,
                ..
            } = &mut *feed;
            let ran = std::thread::scope(|sc| {
                sc.spawn(|| fill_work(order, after, &mut next_items[..m], &mut next_samples[..m]));
                run_work(exec, Some((&items[..n], &samples[..n])), n, [period, 0])
            });
            std::mem::swap(items, next_items);
            std::mem::swap(samples, next_samples);
            feed.filled_from = Some(after);
            ran
        };
        let t_log = feed.t0;
        feed.sizer.record(n, t_batch.elapsed().as_secs_f64());
        ran.with_context(|| self.batch_failed(format!("work items {next}..{after}")))?;
        tracing::debug!(
            target: BATCH_LOG,
            "gpu batch {}: {n} work items ({:.2} spp) in {:.4} s, {:.4} s since the start",
            self.batches,
            n as f64 / pixels as f64,
            t_batch.elapsed().as_secs_f64(),
            t_log.elapsed().as_secs_f64()
        );
        self.batches += 1;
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
        let mut n = 0u64;
        for (items, samples, period) in tile_batches(sched, tiles, self.pool) {
            self.run_items(&items, &samples, period)?;
            n += items.len() as u64;
        }
        // The statistics kernel and its buffers, made at the first pass for every tile.
        let stats = match self.tile_stats.take() {
            Some(s) => s,
            None => GpuTileStats::new(self.ctx.clone(), sched.tiles.len())?,
        };
        let jobs: Vec<_> = tiles.iter().map(|&(t, k)| tile_job(sched, t, k)).collect();
        let errors = stats.compute(&self.exec, self.graph.size.0, &jobs, criterion);
        self.tile_stats = Some(stats);
        Ok((n, errors?))
    }

    fn before_clock(&mut self) -> Result<()> {
        warm_clocks_before_timing(&self.ctx)
    }

    fn finish(&mut self) -> Result<()> {
        self.exec
            .finish()
            .with_context(|| format!("finishing the GPU render on {}", self.ctx.describe()))
    }

    fn report(&self, spp: f64, elapsed: Duration) -> Result<RenderReport> {
        let (exec, film) = (&self.exec, self.film()?);
        let counter = |c: &str| exec.counter(c);
        let timings = exec.timings.clone();
        Ok(self
            .graph
            .report(film, spp, elapsed, counter, timings, exec.slot_bytes()))
    }

    fn counter(&self, name: &str) -> u64 {
        self.exec.counter(name)
    }

    fn gpu_infos(&self) -> Vec<GpuInfo> {
        vec![self.info()]
    }
}

impl WorkFeed {
    /// Work items of a full batch starting at global item `at`: the pool, or what a sample
    /// budget has left.
    fn len_at(&self, pool: usize, at: u64) -> usize {
        match self.total {
            Some(t) => (pool as u64).min(t.saturating_sub(at)) as usize,
            None => pool,
        }
    }
}

/// Per-path multiplicities of the slots: shadow rays per shading point and, for the split
/// scheme, the words of a saved walk (the layout's WALK_SIZE) and of a leaf list.
pub fn per_path_sizes(
    variant: &Variant,
    set: &rayflow_pipeline::GpuResourceSet,
) -> Result<Vec<(&'static str, usize)>> {
    let mut v = vec![(slots::SHADOW_PER_PATH, variant.shadow.rays as usize)];
    if variant.traversal.scheme == TraversalScheme::Split {
        let walk = kgpu::raytrace::walk_size(set).context("the split scheme's walk size")?;
        v.push((slots::WALK_WORDS_PER_PATH, 2 * walk as usize));
        v.push((
            slots::LEAF_WORDS_PER_PATH,
            2 * variant.traversal.leaf_list as usize,
        ));
    }
    Ok(v)
}

/// The path pool: the variant's `pool.gpu_paths` if set (not 0); its `pool.paths` on a
/// software adapter or when set away from its default; else, on a hardware GPU, as many
/// paths as `pool.gpu_mib` MiB of slots hold, no more than the render's work, within the
/// adapter's binding and buffer limits, and a multiple of the pixels when it holds a pass.
fn choose_pool(
    ctx: &GpuContext,
    decls: &[rayflow_pipeline::SlotDecl],
    variant: &Variant,
    per_path: &[(&'static str, usize)],
    pixels: usize,
    total_items: Option<u64>,
    resource_buffers: u32,
) -> Result<(usize, &'static str)> {
    if variant.pool.gpu_paths > 0 {
        return Ok((variant.pool.gpu_paths, "variant pool.gpu_paths"));
    }
    if ctx.is_software() || variant.pool.paths != PoolSettings::default().paths {
        return Ok((pool_size(variant, pixels), "variant pool.paths"));
    }
    let budget = variant.pool.gpu_mib << 20;
    let per_path = |n: usize| -> Option<ArenaLayout> {
        let sizes = Sizes {
            path_pool: n,
            pixels,
            per_path: per_path.to_vec(),
        };
        let l = ArenaLayout::new(
            decls,
            &sizes,
            STATS,
            ctx.limits.max_storage_buffer_binding_size,
        )
        .ok()?;
        let fits = l.arenas.len() as u32 + 1 + resource_buffers
            <= ctx.limits.max_storage_buffers_per_shader_stage
            && l.arenas
                .iter()
                .all(|a| a.bytes <= ctx.limits.max_buffer_size);
        fits.then_some(l)
    };
    let probe = 1usize << 16;
    let Some(l) = per_path(probe) else {
        return Ok((pool_size(variant, pixels), "variant pool.paths"));
    };
    let film = per_path(0).map(|f| f.bytes()).unwrap_or(0);
    let bytes_per_path = (l.bytes().saturating_sub(film) / probe as u64).max(1);
    let mut n = (budget / bytes_per_path).clamp(64, 1 << 26) as usize;
    if let Some(t) = total_items {
        n = n.min(t.max(64) as usize);
    }
    while n > 64 && per_path(n).is_none() {
        n /= 2;
    }
    if n >= pixels {
        n -= n % pixels;
    }
    Ok((n.max(64), "sized from the GPU memory budget"))
}

/// One line for stderr: adapter, GPU memory, per-stage GPU time.
pub fn describe(info: &GpuInfo, report: &RenderReport) -> String {
    let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
    let mut s = format!(
        "gpu: {}; peak {:.1} MiB on the GPU ({:.1} MiB slots, {:.1} MiB scene tables in {} storage buffers); pool {} paths ({}), {} batches, {} bounce iterations ({} with paths), {} syncs; {:.1} M paths/s",
        info.adapter,
        mib(info.peak_bytes),
        mib(info.slot_bytes),
        mib(info.table_bytes),
        info.table_buffers,
        info.pool,
        info.pool_source,
        info.batches,
        info.loop_iterations,
        info.loop_iterations_needed,
        info.syncs,
        report.paths as f64 / report.elapsed.as_secs_f64().max(1e-9) / 1e6,
    );
    if info.timestamps {
        let total: Duration = report.timings.total();
        s.push_str(&format!("; GPU time {:.1} ms:", total.as_secs_f64() * 1e3));
        for (n, d, _) in &report.timings.stages {
            s.push_str(&format!(" {n} {:.1}", d.as_secs_f64() * 1e3));
        }
    } else {
        s.push_str("; per-stage GPU times: off (--gpu-timestamps, where the adapter has timestamp queries)");
    }
    s
}
