//! The irradiance cache on the GPU executor.
//!
//! Building: [`GpuPasses`] runs the cache's G-buffer pass (raygen, traverse, intersect,
//! gbuffer), its gather passes (gather_raygen, traverse, intersect, gather_hit, shadow,
//! shade, material, gather_reduce) and its miss lookups (over the G-buffer where that pass
//! left it) and its quadtree placement on the GPU; neighbour clamping and the lookup
//! structure stay on the CPU (`build_cache_with`). The one-off kernels over the G-buffer (usable bits, placement,
//! gather points) are `gpu::gbuffer_io`'s, the miss lookups `gpu::cache`'s.
//!
//! A render then uploads the cache's records and lookup structure with the scene's tables
//! (`gpu::cache::CacheTables`).

use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use glam::{Vec3, Vec4};
use rayflow_gi::cache::{IrradianceCache, PlacementParams, Record};
use rayflow_pipeline::batch_cost::BatchCost;
use rayflow_pipeline::gpu::{ArenaKind, GpuContext, GpuExecutor, GpuOptions};
use rayon::prelude::*;

use super::{
    build_cache_with, graphs, past, placement_params, profiling, sizes, BuiltCache,
    CacheBuildOptions, CachePasses, GBuffer, GATHER_ID_BASE,
};
use crate::config::Variant;
use crate::gather::{assemble_records, GATHERED_COLUMNS};
use crate::gbuffer::usable_material;
use crate::gpu::cache::{CacheMissKernel, CacheTables};
use crate::gpu::gbuffer_io::{GBufferColumns, GBufferIo, GatherPointColumns};
use crate::{gpu as kgpu, slots, SceneResources};

/// Statistics the direct+cache kernels count on the GPU.
pub const CACHE_STATS: &[&str] = slots::CACHE_COUNTERS;

/// Paths per GPU batch of the cache passes, largest first: the variant's pool on a software
/// adapter; else 2^23 (a 1024×768 pass of ~19,000 records of 432 sectors in one batch: on
/// an H200 each extra batch cost a bounce loop's tail and a readback, ~10 ms), then
/// smaller where the adapter's buffer limits refuse it or its slots exceed the GPU memory
/// budget.
fn pass_pools(ctx: &GpuContext, variant: &Variant) -> Vec<usize> {
    if ctx.is_software() {
        vec![variant.pool.paths]
    } else {
        vec![1 << 23, 1 << 22, 1 << 21]
    }
}

/// The cache's G-buffer and gather passes on the GPU executor.
pub struct GpuPasses<'a> {
    res: &'a SceneResources,
    variant: &'a Variant,
    gbuffer: GpuExecutor<SceneResources>,
    gbuffer_pool: usize,
    gather: GpuExecutor<SceneResources>,
    per_record: usize,
    records_per_batch: usize,
    /// The miss lookups (compiled once; they read the G-buffer where the G-buffer pass
    /// left it, and the tables are swapped every pass).
    miss_kernel: CacheMissKernel,
    /// The usable bits, the placement and the gather points, made on the GPU from the
    /// G-buffer columns.
    io: GBufferIo,
    /// Usable pixels of the last placement.
    usable: usize,
    /// Gather rays of the set-up's warm-up.
    warm_up_rays: u64,
    /// In the warm-up (no profile lines).
    priming: bool,
    /// Gather batches' times, for sizing batches under a deadline (kept over the passes).
    batch_cost: BatchCost,
    ctx: Arc<GpuContext>,
}

/// A G-buffer column of `kind` where a kernel outside the stages binds it.
fn gbuffer_column<'e>(
    exec: &'e GpuExecutor<SceneResources>,
    column: &str,
    kind: ArenaKind,
) -> Result<(&'e wgpu::Buffer, u64)> {
    exec.column_buffer(slots::GBUFFER, column)
        .filter(|_| exec.column_kind(slots::GBUFFER, column) == Some(kind))
        .with_context(|| format!("the G-buffer has no {kind:?} column {column}"))
}

/// A gather-point column's buffer and byte offset (the fill copies into it).
fn gather_point_column<'e>(
    exec: &'e GpuExecutor<SceneResources>,
    column: &str,
) -> Result<(&'e wgpu::Buffer, u64)> {
    exec.column_bytes_at(slots::GATHER_POINTS, column)
        .filter(|_| exec.column_kind(slots::GATHER_POINTS, column) == Some(ArenaKind::Vec4))
        .map(|(b, at, _)| (b, at))
        .with_context(|| format!("the gather points have no vec4 column {column}"))
}

fn upload_scene(
    ctx: &GpuContext,
    res: &SceneResources,
    variant: &Variant,
) -> Result<rayflow_pipeline::gpu::GpuResourceSet> {
    kgpu::upload_with(ctx, res, variant.accel).context("uploading the scene to the GPU")
}

impl<'a> GpuPasses<'a> {
    /// Compile both passes' stages and allocate their slots (not part of the build time).
    pub fn new(
        ctx: Arc<GpuContext>,
        res: &'a SceneResources,
        variant: &'a Variant,
        opts: &CacheBuildOptions,
        gpu_opts: &GpuOptions,
    ) -> Result<GpuPasses<'a>> {
        let features = res.scene.features();
        let pixels = (res.camera.width * res.camera.height) as usize;
        let pools = pass_pools(&ctx, variant);
        let gbuffer_pool = pools[pools.len() - 1].min(pixels).max(64);
        let gbuffer = GpuExecutor::new(
            ctx.clone(),
            graphs::build_gbuffer_graph(&features, variant)?,
            &sizes(variant, gbuffer_pool, pixels),
            CACHE_STATS,
            upload_scene(&ctx, res, variant)?,
            gpu_opts.clone(),
        )
        .context("building the cache's G-buffer pass on the GPU")?;
        let per_record = graphs::sector_layout(variant).count();
        // The gather's slots obey the render's GPU memory budget (`pool.gpu_mib`).
        let budget = variant.pool.gpu_mib << 20;
        let gather_variant = graphs::gather_variant(variant);
        let mut made = None;
        for (k, &pool) in pools.iter().enumerate() {
            let records_per_batch = (pool / per_record).max(1);
            let exec = GpuExecutor::new(
                ctx.clone(),
                graphs::build_gather_graph(&features, variant, opts.include_emitted)?,
                // `pixels` = records per batch: the capacity of the `gathered` slot;
                // shadow rays per path are the gather's own (`cache.shadow_rays`).
                &sizes(
                    &gather_variant,
                    records_per_batch * per_record,
                    records_per_batch,
                ),
                CACHE_STATS,
                upload_scene(&ctx, res, variant)?,
                gpu_opts.clone(),
            );
            match exec {
                Ok(e) if e.slot_bytes() > budget && k + 1 < pools.len() => {}
                Ok(e) => {
                    made = Some((e, records_per_batch));
                    break;
                }
                // Too big for the adapter's limits: try the next smaller pool.
                Err(_) if k + 1 < pools.len() => {}
                Err(e) => {
                    return Err(anyhow::Error::new(e))
                        .context("building the cache's gather pass on the GPU")
                }
            }
        }
        let (gather, records_per_batch) = made.expect("the last pool returns or errs");
        let usable_kinds: Vec<bool> = res.bsdfs.iter().map(|b| usable_material(b.kind)).collect();
        let (w_px, h_px) = (res.camera.width, res.camera.height);
        let io = GBufferIo::new(
            ctx.clone(),
            w_px,
            h_px,
            &GBufferColumns {
                position: gbuffer_column(&gbuffer, "position", ArenaKind::Vec4)?,
                shading_normal: gbuffer_column(&gbuffer, "shading_normal", ArenaKind::Vec4)?,
                geo_normal: gbuffer_column(&gbuffer, "geo_normal", ArenaKind::Vec4)?,
                material: gbuffer_column(&gbuffer, "material", ArenaKind::Words)?,
            },
            &usable_kinds,
            &placement_params(variant, w_px, h_px),
            &GatherPointColumns {
                position: gather_point_column(&gather, "position")?,
                shading_normal: gather_point_column(&gather, "shading_normal")?,
                geo_normal: gather_point_column(&gather, "geo_normal")?,
            },
            records_per_batch,
        )
        .context("compiling the cache's G-buffer kernels")?;
        let mut passes = GpuPasses {
            res,
            variant,
            gbuffer,
            gbuffer_pool,
            gather,
            per_record,
            records_per_batch,
            // Compiled here rather than in the first build.
            miss_kernel: CacheMissKernel::new(ctx.clone(), variant.cache.lookup)?,
            io,
            usable: 0,
            warm_up_rays: 0,
            priming: false,
            batch_cost: Default::default(),
            ctx,
        };
        passes.write_gather_items()?;
        passes.write_gbuffer_items()?;
        // The readback buffer (the largest read is a full gather batch's records), allocated
        // here rather than in the first build.
        let per_batch = (GATHERED_COLUMNS.len() + 2) * 16;
        passes
            .ctx
            .reserve_readback((passes.records_per_batch * per_batch) as u64)?;
        // The items' upload happens here too, not in the first build's first submission.
        passes
            .ctx
            .flush_writes()
            .context("uploading the cache passes' work items")?;
        passes.warm_up().context("priming the cache passes")?;
        // A gather path ends within the gather's depth: its loop length is known up front.
        // Set after the warm-up, whose one-record gather would otherwise teach the executor
        // its own, shorter loop (the first build's first batch then took 33 bounce
        // iterations and 2 readbacks against 14 and 1: 10.0 against 7.8 ms on an H100).
        passes.gather.expect_bounces(variant.cache.gather_depth + 1);
        Ok(passes)
    }

    /// Run every kernel of a build once, at set-up: the G-buffer pass, the placement, a
    /// one-record gather and the miss lookups over an empty cache. wgpu zero-fills a
    /// buffer's unwritten ranges the first time a submission uses it, and the gather's
    /// slots are gigabytes: on an H100 the first build of a process gathered its first
    /// batch in 11.7 ms against 8.2 ms in the builds after it.
    fn warm_up(&mut self) -> Result<()> {
        self.priming = true;
        let g = self.gbuffer()?;
        let pp = placement_params(self.variant, g.width, g.height);
        let candidates = self.place(&g, &pp)?;
        if let Some(&px) = candidates.first() {
            self.gather(&g, &[px], 0, None)?;
        }
        let empty =
            IrradianceCache::empty(self.variant.cache.lookup, graphs::ward_params(self.variant));
        self.misses(&empty, &g)?;
        // The build's ray count leaves these out.
        self.warm_up_rays = self.gather.counter(slots::COUNT_RAYS);
        self.priming = false;
        Ok(())
    }

    /// The G-buffer's items (item i = pixel i, sample 0), written once at set-up where one
    /// batch holds the whole G-buffer (a hardware GPU); smaller pools write theirs per batch.
    fn write_gbuffer_items(&mut self) -> Result<()> {
        let pixels = (self.res.camera.width * self.res.camera.height) as usize;
        if self.gbuffer_pool < pixels {
            return Ok(());
        }
        let items: Vec<u32> = (0..pixels as u32).collect();
        self.gbuffer.write_column(slots::WORK, "items", &items)?;
        self.gbuffer
            .write_column(slots::WORK, "sample", &vec![0u32; pixels])?;
        Ok(())
    }

    /// Item i of every gather batch = (record i / per, sector i % per): written once, at
    /// set-up (a full batch's 2^23 items are 64 MiB to upload); a shorter last batch uses a
    /// prefix.
    fn write_gather_items(&mut self) -> Result<()> {
        let per = self.per_record;
        let all = self.records_per_batch * per;
        let items: Vec<u32> = (0..all).into_par_iter().map(|i| (i / per) as u32).collect();
        let samples: Vec<u32> = (0..all).into_par_iter().map(|i| (i % per) as u32).collect();
        self.gather.write_column(slots::WORK, "items", &items)?;
        self.gather.write_column(slots::WORK, "sample", &samples)?;
        Ok(())
    }
}

impl GpuPasses<'_> {
    /// The gather executor's counter readbacks so far (tests: one per batch).
    pub fn gather_syncs(&self) -> u64 {
        self.gather.syncs
    }

    /// The whole G-buffer of the last [`CachePasses::gbuffer`] on the host (position,
    /// footprint, shading normal, usable; not the geometric normals): for the tests and the
    /// lookup-cost report, not the build, which leaves it on the GPU.
    pub fn read_gbuffer(&self) -> Result<GBuffer> {
        let (w_px, h_px) = (self.res.camera.width, self.res.camera.height);
        let pixels = (w_px * h_px) as usize;
        let exec = &self.gbuffer;
        let range = |c: &str| {
            exec.column_bytes_at(slots::GBUFFER, c)
                .map(|(b, at, len)| (b, at, len.min(pixels as u64) * 16))
                .with_context(|| format!("the G-buffer has no column {c}"))
        };
        let ranges = [
            range("position")?,
            range("shading_normal")?,
            (&self.io.usable_bits, 0, pixels.div_ceil(32) as u64 * 4),
        ];
        Ok(self.ctx.read_buffers_with(&ranges, |cols| {
            let pos: &[[f32; 4]] = bytemuck::cast_slice(cols[0]);
            let ns: &[[f32; 4]] = bytemuck::cast_slice(cols[1]);
            let bits: &[u32] = bytemuck::cast_slice(cols[2]);
            let xyz = |v: &[[f32; 4]]| -> Vec<Vec3> {
                v.par_iter().map(|p| Vec3::new(p[0], p[1], p[2])).collect()
            };
            GBuffer {
                width: w_px,
                height: h_px,
                position: xyz(pos),
                footprint: pos.par_iter().map(|p| p[3]).collect(),
                shading_normal: xyz(ns),
                geo_normal: Vec::new(),
                tri_scale: Vec::new(),
                usable: (0..pixels)
                    .into_par_iter()
                    .map(|i| bits[i >> 5] >> (i & 31) & 1 != 0)
                    .collect(),
            }
        })?)
    }

    /// The gather points a batch at G-buffer pixels `pixels` gets (position with footprint,
    /// shading normal, geometric normal with triangle scale), as the GPU filled them: for
    /// the tests, which compare them with the CPU's G-buffer. Run [`CachePasses::gbuffer`]
    /// first.
    pub fn filled_gather_points(&mut self, pixels: &[u32]) -> Result<Vec<[Vec4; 3]>> {
        self.io.fill_gather_points(pixels)?;
        let names = ["position", "shading_normal", "geo_normal"].map(|c| (slots::GATHER_POINTS, c));
        let cols: Vec<Vec<Vec4>> =
            self.gather
                .read_column_prefixes_with(&names, pixels.len(), |views| {
                    views
                        .iter()
                        .map(|b| bytemuck::pod_collect_to_vec(b))
                        .collect()
                })?;
        Ok((0..pixels.len())
            .map(|r| [cols[0][r], cols[1][r], cols[2][r]])
            .collect())
    }
}

impl CachePasses for GpuPasses<'_> {
    fn gbuffer(&mut self) -> Result<GBuffer> {
        let (w_px, h_px) = (self.res.camera.width, self.res.camera.height);
        let pixels = (w_px * h_px) as usize;
        let exec = &mut self.gbuffer;
        let mut next = 0usize;
        // One batch holds the whole G-buffer (a hardware GPU): its items were written at
        // set-up (write_gbuffer_items). Smaller pools write each batch's.
        let batched = self.gbuffer_pool < pixels;
        let per_batch = if batched { self.gbuffer_pool } else { 0 };
        let (mut items, samples) = (vec![0u32; per_batch], vec![0u32; per_batch]);
        while next < pixels {
            let n = self.gbuffer_pool.min(pixels - next);
            if batched {
                for (k, it) in items[..n].iter_mut().enumerate() {
                    *it = (next + k) as u32;
                }
                exec.write_column(slots::WORK, "items", &items[..n])?;
                exec.write_column(slots::WORK, "sample", &samples[..n])?;
            }
            exec.set_queue_len(slots::WORK, n)?;
            exec.set_batch_words(&[0, 0])?;
            exec.run_batch()
                .with_context(|| format!("cache G-buffer batch at pixel {next}"))?;
            next += n;
        }
        // The usable bits, on the GPU; placement, the gathers and the miss lookups read the
        // G-buffer there, so only its size is on the host.
        self.io.compute_usable_bits();
        let exec = &self.gbuffer;
        self.miss_kernel.set_gbuffer(
            gbuffer_column(exec, "position", ArenaKind::Vec4)?,
            gbuffer_column(exec, "shading_normal", ArenaKind::Vec4)?,
            &self.io.usable_bits,
            pixels,
        )?;
        Ok(GBuffer::size_only(w_px, h_px))
    }

    /// The quadtree on the GPU (`GBufferIo::place`): one bit per pixel comes back.
    fn place(&mut self, _g: &GBuffer, _params: &PlacementParams) -> Result<Vec<u32>> {
        let (candidates, usable) = self.io.place().context("cache placement on the GPU")?;
        self.usable = usable;
        Ok(candidates)
    }

    fn usable_pixels(&self, _g: &GBuffer) -> usize {
        self.usable
    }

    fn gather(
        &mut self,
        _g: &GBuffer,
        pixels: &[u32],
        first_id: u32,
        deadline: Option<Instant>,
    ) -> Result<Vec<Record>> {
        let per = self.per_record;
        let mut out = Vec::with_capacity(pixels.len());
        // Under a deadline each batch is sized to end before it, from the fixed and
        // per-record cost of the batches measured so far (`BatchCost`, this pass's and the
        // earlier passes'); the first batch of a build is small. A gather batch's bounce
        // loop runs its roulette tail whatever its size, so fixed small batches would make
        // the whole build slower (2048-record batches took the Conference room's 0.51-s
        // build to 0.82 s on an H100).
        let (mut start, mut b) = (0usize, 0usize);
        while start < pixels.len() {
            if past(deadline) {
                break;
            }
            let size = match deadline {
                None => self.records_per_batch,
                Some(d) => {
                    let left = d.saturating_duration_since(Instant::now()).as_secs_f64();
                    match self.batch_cost.units_within(left) {
                        None => self.records_per_batch.min(DEADLINE_FIRST_BATCH),
                        // Too little time for a batch worth its fixed cost: stop here.
                        Some(n) if n < DEADLINE_FIRST_BATCH / 4 && n < pixels.len() - start => {
                            break
                        }
                        Some(n) => n.min(self.records_per_batch),
                    }
                }
            };
            let t_batch = Instant::now();
            let chunk = &pixels[start..(start + size).min(pixels.len())];
            let offset = start;
            start += chunk.len();
            b += 1;
            // The points' positions and normals are copied from the G-buffer on the GPU.
            self.io
                .fill_gather_points(chunk)
                .with_context(|| format!("cache gather batch {b}: its gather points"))?;
            let exec = &mut self.gather;
            let first = GATHER_ID_BASE + first_id + offset as u32;
            let gid: Vec<u32> = (0..chunk.len() as u32).map(|r| first + r).collect();
            exec.write_column(slots::GATHER_POINTS, "id", &gid)?;
            exec.set_queue_len(slots::WORK, chunk.len() * per)?;
            exec.set_batch_words(&[0, 0])?;
            let before = (
                exec.loop_iterations,
                exec.loop_iterations_needed,
                exec.syncs,
            );
            let stage_before = exec.timings.clone();
            let t_run = Instant::now();
            exec.run_batch()
                .with_context(|| format!("cache gather batch {b}"))?;
            let run_s = t_run.elapsed().as_secs_f64();
            // The records' irradiance and gradients, and their points as the fill made them
            // (the G-buffer stays on the GPU).
            let mut names: Vec<(&str, &str)> = GATHERED_COLUMNS
                .iter()
                .map(|&name| (slots::GATHERED, name))
                .collect();
            names.push((slots::GATHER_POINTS, "position"));
            names.push((slots::GATHER_POINTS, "shading_normal"));
            let cols: Vec<Vec<Vec4>> =
                exec.read_column_prefixes_with(&names, chunk.len(), |views| {
                    views
                        .iter()
                        .map(|b| bytemuck::pod_collect_to_vec(b))
                        .collect()
                })?;
            let (points, normals) = (&cols[cols.len() - 2], &cols[cols.len() - 1]);
            let cols: Vec<&[Vec4]> = cols.iter().map(|c| &c[..]).collect();
            let at = |r: usize| (points[r].truncate(), points[r].w, normals[r].truncate());
            assemble_records(&cols, at, chunk.len(), self.variant, &mut out);
            if !self.priming {
                self.batch_cost
                    .record(chunk.len(), t_batch.elapsed().as_secs_f64());
            }
            if profiling() && !self.priming {
                // Where a gather's fixed cost goes: bounce iterations (the roulette tail of
                // the gather paths), readbacks, and with --gpu-timestamps the GPU
                // time of each stage in this batch.
                let mut stages = String::new();
                for (name, d, _) in &exec.timings.stages {
                    let was = stage_before
                        .stages
                        .iter()
                        .find(|(n, _, _)| n == name)
                        .map_or(0.0, |e| e.1.as_secs_f64());
                    stages.push_str(&format!(" {name} {:.2}", (d.as_secs_f64() - was) * 1e3));
                }
                eprintln!(
                    "cache gather batch {b}: {} records ({} paths), run {run_s:.4} s, read back and assembled {:.4} s; {} bounce iterations ({} with paths), {} syncs{}",
                    chunk.len(),
                    chunk.len() * per,
                    t_run.elapsed().as_secs_f64() - run_s,
                    exec.loop_iterations - before.0,
                    exec.loop_iterations_needed - before.1,
                    exec.syncs - before.2,
                    if stages.is_empty() { String::new() } else { format!("; GPU ms:{stages}") }
                );
            }
        }
        Ok(out)
    }

    fn gather_rays(&self) -> u64 {
        self.gather.counter(slots::COUNT_RAYS) - self.warm_up_rays
    }

    /// The miss lookups on the GPU (cache_lookup.wgsl over the G-buffer in place; one bit
    /// per pixel comes back).
    fn misses(&mut self, cache: &IrradianceCache, _g: &GBuffer) -> Result<Vec<u32>> {
        let t = Instant::now();
        let tables = CacheTables::build(cache);
        let built_s = t.elapsed().as_secs_f64();
        self.miss_kernel.set_tables(&tables)?;
        let uploaded_s = t.elapsed().as_secs_f64();
        let misses = self.miss_kernel.misses()?;
        if profiling() && !self.priming {
            // Where a pass's miss lookups go: flattening the structure on the host, the
            // upload (new buffers and bind group), the lookup kernel with the read-back.
            eprintln!(
                "cache miss lookups: tables {:.4} s ({:.1} MiB), upload {:.4} s, lookups and read-back {:.4} s ({} misses)",
                built_s,
                tables.bytes() as f64 / (1 << 20) as f64,
                uploaded_s - built_s,
                t.elapsed().as_secs_f64() - uploaded_s,
                misses.len()
            );
        }
        Ok(misses)
    }
}

/// Records of the first gather batch of a pass when the build has a time limit (the later
/// batches follow the rate it ran at).
const DEADLINE_FIRST_BATCH: usize = 2048;

/// Build the cache with its traced passes on the GPU (`builds` times, each earlier build's
/// times printed: the first build of a process runs with cold shader caches and idle clocks;
/// the last is kept).
pub fn build_cache_gpu(
    ctx: Arc<GpuContext>,
    res: &SceneResources,
    variant: &Variant,
    opts: &CacheBuildOptions,
    gpu_opts: &GpuOptions,
    builds: u32,
) -> Result<BuiltCache> {
    GpuPasses::new(ctx, res, variant, opts, gpu_opts)?.build(opts, builds)
}

impl GpuPasses<'_> {
    /// Build the cache `builds` times with these passes (see [`build_cache_gpu`]).
    pub fn build(&mut self, opts: &CacheBuildOptions, builds: u32) -> Result<BuiltCache> {
        let variant = self.variant;
        let mut built = build_cache_with(self, variant, opts.time_limit)?;
        for _ in 1..builds {
            eprintln!(
                "cache build on the GPU: {} records in {:.4} s (placement {:.4}, gathering {:.4}, structure {:.4}, miss lookups {:.4})",
                built.report.records,
                built.report.total_s,
                built.report.placement_s,
                built.report.gathering_s,
                built.report.structure_s,
                built.report.miss_lookups_s
            );
            built = build_cache_with(self, variant, opts.time_limit)?;
        }
        Ok(built)
    }
}
