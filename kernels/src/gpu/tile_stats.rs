//! The tile statistics of an adaptive render on the GPU: both criteria of
//! `gi::adaptive::convergence` computed on the device from the film's odd/even sums where
//! the store stage left them (gi/src/adaptive/convergence.wgsl, the WGSL twin of
//! `tile_error`), so only the per-tile error array comes back and the film is read once, at
//! the end of the render.

use std::sync::Arc;

use rayflow_gi::adaptive::{criterion_word, Criterion, TileJob, TileStatsParams, TILE_STATS_WGSL};
use rayflow_pipeline::gpu::pass::ComputePass;
use rayflow_pipeline::gpu::{GpuContext, GpuError, ShaderLibrary};
use rayflow_pipeline::GpuExecutor;

use crate::slots;

/// The tile-statistics kernel and its buffers, sized for `max_tiles` tiles per pass.
pub struct GpuTileStats {
    ctx: Arc<GpuContext>,
    pass: ComputePass,
    jobs: wgpu::Buffer,
    errors: wgpu::Buffer,
    params: wgpu::Buffer,
    max_tiles: usize,
}

impl GpuTileStats {
    pub fn new(ctx: Arc<GpuContext>, max_tiles: usize) -> Result<GpuTileStats, GpuError> {
        let composed = ShaderLibrary::new()
            .compose_source("convergence.wgsl", TILE_STATS_WGSL, &[])
            .map_err(GpuError::Other)?;
        let pass = ComputePass::new(ctx.clone(), "tile stats", &composed, "tile_stats", &[])?;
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
            pass,
            jobs,
            errors,
            params,
            max_tiles,
        })
    }

    /// The error of every tile of `jobs` under `criterion`, from the film of `exec` (a
    /// render of `width` pixels a row) on the GPU, after everything submitted to its queue
    /// so far.
    pub fn compute<R>(
        &self,
        exec: &GpuExecutor<R>,
        width: u32,
        jobs: &[TileJob],
        criterion: Criterion,
    ) -> Result<Vec<f32>, GpuError> {
        if jobs.len() > self.max_tiles {
            return Err(GpuError::Other(format!(
                "{} tiles in a pass, the tile statistics hold {}",
                jobs.len(),
                self.max_tiles
            )));
        }
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        let column = |c: &str| {
            exec.column_buffer(slots::FILM, c)
                .ok_or_else(|| GpuError::Other(format!("the film has no column {c}")))
        };
        let (odd_buf, odd_base) = column("sum_odd")?;
        let (even_buf, even_base) = column("sum_even")?;
        let p = TileStatsParams {
            width,
            odd_base: odd_base as u32,
            even_base: even_base as u32,
            tiles: jobs.len() as u32,
            criterion: criterion_word(criterion),
            ..TileStatsParams::default()
        };
        let q = &self.ctx.queue;
        q.write_buffer(&self.params, 0, bytemuck::bytes_of(&p));
        q.write_buffer(&self.jobs, 0, bytemuck::cast_slice(jobs));

        let bg = self.pass.bind(&[
            ("film_odd", odd_buf),
            ("film_even", even_buf),
            ("jobs", &self.jobs),
            ("errors", &self.errors),
            ("params", &self.params),
        ])?;
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("tile stats"),
            });
        // One workgroup per tile.
        let groups = (jobs.len() as u32).min(self.ctx.limits.max_compute_workgroups_per_dimension);
        self.pass.encode(&mut enc, &[&bg], groups);
        q.submit([enc.finish()]);
        let bytes = self
            .ctx
            .read_buffer(&self.errors, 0, jobs.len() as u64 * 4)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }
}
