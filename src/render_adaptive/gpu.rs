//! Adaptive rendering on the GPU (`--backend gpu` with `adaptive.enabled`): the one
//! adaptive loop ([`super::adaptive_passes`]) over GPU sessions, one per device; the GPU
//! session traces its tiles of each pass; the tile statistics (both criteria of `gi::adaptive::convergence`) are computed on the
//! device from the film's odd/even sums in place (gi/src/adaptive/convergence.wgsl), and
//! only the per-tile error array comes back. The film is read once, at the end.
//!
//! A pass is traced in batches of at most the pool: the pass's tiles grouped by the samples
//! they take (k), each group's items layer by layer (sample `samples_t + j` of every pixel
//! of the group for j = 0..k), so items g and g + P (P = the group's pixels) share a pixel
//! and the store stage adds each pixel's samples in ascending order without atomics.

use std::sync::Arc;

use anyhow::{Context, Result};
use rayflow_gi::adaptive::{Criterion, Pass, TileScheduler, TILE_STATS_WGSL};
use rayflow_kernels::slots;
use rayflow_pipeline::gpu::executor::create_pipeline;
use rayflow_pipeline::gpu::{
    bytemuck, encode_dispatch, layout_entries, wgpu, BindKind, GpuContext,
};

use crate::render_gpu::GpuSession;

/// convergence.wgsl's `TileStatsParams` uniform.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[bytemuck(crate = "rayflow_pipeline::gpu::bytemuck")]
pub struct TileStatsParams {
    pub width: u32,
    pub odd_base: u32,
    pub even_base: u32,
    pub tiles: u32,
    pub criterion: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// convergence.wgsl's `TileJob`: one tile of the pass and the samples its pixels have.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[bytemuck(crate = "rayflow_pipeline::gpu::bytemuck")]
pub struct TileJob {
    pub x0: u32,
    pub y0: u32,
    pub w: u32,
    pub h: u32,
    pub samples: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

fn criterion_word(c: Criterion) -> u32 {
    match c {
        Criterion::OddEvenMax => 0,
        Criterion::Normalised => 1,
    }
}

/// The tile-statistics kernel and its buffers, sized for `max_tiles` tiles per pass.
pub struct GpuTileStats {
    ctx: Arc<GpuContext>,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    jobs: wgpu::Buffer,
    errors: wgpu::Buffer,
    params: wgpu::Buffer,
    max_tiles: usize,
}

impl GpuTileStats {
    pub fn new(ctx: Arc<GpuContext>, max_tiles: usize) -> Result<GpuTileStats> {
        use BindKind::*;
        let layout = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("tile stats"),
                entries: &layout_entries(&[
                    StorageRead,
                    StorageRead,
                    StorageRead,
                    StorageReadWrite,
                    Uniform,
                ]),
            });
        let pl = ctx
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("tile stats"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
        let pipeline = create_pipeline(
            &ctx,
            "tile stats",
            TILE_STATS_WGSL,
            "tile_stats",
            &pl,
            false,
        )?;
        let max_tiles = max_tiles.max(1);
        use wgpu::BufferUsages as U;
        let jobs = ctx.buffer(
            "tile jobs",
            (max_tiles * std::mem::size_of::<TileJob>()) as u64,
            U::STORAGE | U::COPY_DST,
        )?;
        let errors = ctx.buffer(
            "tile errors",
            max_tiles as u64 * 4,
            U::STORAGE | U::COPY_SRC,
        )?;
        let params = ctx.buffer(
            "tile stats params",
            std::mem::size_of::<TileStatsParams>() as u64,
            U::UNIFORM | U::COPY_DST,
        )?;
        Ok(GpuTileStats {
            ctx,
            pipeline,
            layout,
            jobs,
            errors,
            params,
            max_tiles,
        })
    }

    /// The error of every tile of `jobs` under `criterion`, from `session`'s film on the
    /// GPU (after everything submitted to the session's queue so far).
    pub fn compute(
        &self,
        session: &GpuSession,
        jobs: &[TileJob],
        criterion: Criterion,
    ) -> Result<Vec<f32>> {
        anyhow::ensure!(
            jobs.len() <= self.max_tiles,
            "{} tiles in a pass, the tile statistics hold {}",
            jobs.len(),
            self.max_tiles
        );
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        let column = |c: &str| {
            session
                .exec
                .column_buffer(slots::FILM, c)
                .with_context(|| format!("the film has no column {c}"))
        };
        let (odd_buf, odd_base) = column("sum_odd")?;
        let (even_buf, even_base) = column("sum_even")?;
        let p = TileStatsParams {
            width: session.width,
            odd_base: odd_base as u32,
            even_base: even_base as u32,
            tiles: jobs.len() as u32,
            criterion: criterion_word(criterion),
            ..TileStatsParams::default()
        };
        let q = &self.ctx.queue;
        q.write_buffer(&self.params, 0, bytemuck::bytes_of(&p));
        q.write_buffer(&self.jobs, 0, bytemuck::cast_slice(jobs));

        let bg = self
            .ctx
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("tile stats"),
                layout: &self.layout,
                entries: &[
                    entry(0, odd_buf),
                    entry(1, even_buf),
                    entry(2, &self.jobs),
                    entry(3, &self.errors),
                    entry(4, &self.params),
                ],
            });
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("tile stats"),
            });
        let groups = (jobs.len() as u32).min(self.ctx.limits.max_compute_workgroups_per_dimension);
        encode_dispatch(&mut enc, "tile stats", &self.pipeline, &[&bg], groups);
        q.submit([enc.finish()]);
        let bytes = self
            .ctx
            .read_buffer(&self.errors, 0, jobs.len() as u64 * 4)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }
}

fn entry(i: u32, b: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding: i,
        resource: b.as_entire_binding(),
    }
}

/// The job of tile `t` of `sched` after it has taken `k` more samples.
pub fn tile_job(sched: &TileScheduler, t: usize, k: u32) -> TileJob {
    let ts = &sched.tiles[t];
    TileJob {
        x0: ts.tile.x0,
        y0: ts.tile.y0,
        w: ts.tile.w,
        h: ts.tile.h,
        samples: ts.samples + k,
        ..TileJob::default()
    }
}

/// One batch of a pass: pixels, sample indices, store period.
pub type Batch = (Vec<u32>, Vec<u32>, u32);

/// The batches of `pass` for a pool of `pool` paths: (items, samples, store period).
pub fn pass_batches(sched: &TileScheduler, pass: &Pass, pool: usize) -> Vec<Batch> {
    tile_batches(sched, &pass.tiles, pool)
}

/// The batches of `tiles` ((tile, samples to take)) for a pool of `pool` paths.
pub fn tile_batches(sched: &TileScheduler, tiles: &[(usize, u32)], pool: usize) -> Vec<Batch> {
    let mut ks: Vec<u32> = tiles.iter().map(|&(_, k)| k).collect();
    ks.sort_unstable();
    ks.dedup();
    let mut out = Vec::new();
    for k in ks {
        // The group's pixels and each one's first sample of the pass.
        let (mut px, mut base) = (Vec::new(), Vec::new());
        for &(t, tk) in tiles {
            if tk == k {
                let ts = &sched.tiles[t];
                px.extend_from_slice(&ts.pixels);
                base.extend(std::iter::repeat_n(ts.samples, ts.pixels.len()));
            }
        }
        layer_batches(&px, &base, k, pool, &mut out);
    }
    out
}

/// Samples `base[i] .. base[i] + k` of every pixel `px[i]`, layer by layer (sample
/// `base + j` of every pixel for j = 0..k), cut into batches of at most `pool` items with
/// their store period (items g and g + P share a pixel, P = `px.len()`).
pub fn layer_batches(px: &[u32], base: &[u32], k: u32, pool: usize, out: &mut Vec<Batch>) {
    let p = px.len();
    let total = p * k as usize;
    let mut g = 0;
    while g < total {
        let n = pool.max(1).min(total - g);
        let (mut items, mut samples) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for x in g..g + n {
            let (layer, pos) = (x / p, x % p);
            items.push(px[pos]);
            samples.push(base[pos] + layer as u32);
        }
        out.push((items, samples, n.min(p) as u32));
        g += n;
    }
}
