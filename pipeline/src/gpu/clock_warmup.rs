//! Bringing a GPU's clocks up before a timed render.
//!
//! A GPU lowers its clocks when it idles and raises them again only after some time under
//! load. In one `rayflow bench` process the CPU's work between runs (comparing, writing
//! images) idles the GPU for about a second per run, and runs of 0.06–0.15 s then began at
//! 345–975 MHz instead of 1980 (on an H100, nvidia-smi sampled every 100 ms), so
//! each of their batches took 3–5× its time and `path` rendered 3 spp at 0.08 s where it
//! renders 24. A process that starts a render sees full clocks (opening the device raises
//! them), so a single `rayflow render` does not need this.
//!
//! [`GpuContext::warm_clocks`] submits a small arithmetic kernel back to back, each
//! submission waited for and timed, until the times stop falling or a time cap. What
//! raises the clocks is the sustained activity: on an H200 a submission
//! took 1.0–1.8 ms, mostly the queue's round trip, so the times seldom settled within 3 %
//! and the warm-ups ran 0.1–1 s (0.57 s on average, 28 s over teapot-gpu-1e3.toml's 49
//! runs); the SM clock then stayed at 1980 MHz through the suite, where without them it
//! sat at 345–885 MHz for 30 s, and `path` rendered 25 spp at 0.08 s instead of 3.

use std::time::Instant;

use super::context::GpuContext;
use super::error::GpuError;
use super::executor::{create_pipeline, encode_dispatch, layout_entries, BindKind};

pub const CLOCK_WARMUP_WGSL: &str = include_str!("clock_warmup.wgsl");

/// Threads per submission: enough to fill an H100's SMs several times over.
const WORKGROUPS: u32 = 2048;
/// The arithmetic per thread is calibrated so that one submission takes about this long
/// at the clocks it starts at (long enough that its time is the kernel's, not the queue's).
const TARGET_SUBMISSION_S: f64 = 0.002;

/// When to stop.
#[derive(Clone, Copy, Debug)]
pub struct WarmClocks {
    /// Keep the GPU busy at least this long.
    pub min_s: f64,
    /// Never longer than this (a GPU whose times keep moving).
    pub max_s: f64,
    /// Stop once the last `settled` submissions are all within `tolerance` of the fastest
    /// seen (and `min_s` is over).
    pub settled: usize,
    pub tolerance: f64,
    /// Run on a software adapter too (the tests; lavapipe has no clocks to raise).
    pub on_software: bool,
}

impl Default for WarmClocks {
    fn default() -> Self {
        WarmClocks {
            min_s: 0.1,
            max_s: 1.0,
            settled: 5,
            tolerance: 0.03,
            on_software: false,
        }
    }
}

/// What a warm-up did.
#[derive(Clone, Debug, Default)]
pub struct ClockWarmupReport {
    /// Wall seconds, calibration included.
    pub seconds: f64,
    /// Each submission's seconds at the calibrated size, in order: the first and the last
    /// show how far the clocks rose (their ratio is about the clock ratio).
    pub times: Vec<f64>,
    /// Skipped on a software adapter (it has no clocks to raise).
    pub skipped: bool,
}

impl ClockWarmupReport {
    pub fn first_s(&self) -> f64 {
        self.times.first().copied().unwrap_or(0.0)
    }

    pub fn last_s(&self) -> f64 {
        self.times.last().copied().unwrap_or(0.0)
    }
}

/// The warm-up kernel, made once per context.
pub(super) struct ClockWarmupKernel {
    pipeline: wgpu::ComputePipeline,
    bind_group: wgpu::BindGroup,
    iterations: wgpu::Buffer,
}

impl ClockWarmupKernel {
    fn new(ctx: &GpuContext) -> Result<Self, GpuError> {
        let bgl = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("clock warm-up"),
                entries: &layout_entries(&[BindKind::StorageRead, BindKind::StorageReadWrite]),
            });
        let iterations = ctx.buffer(
            "clock warm-up iterations",
            16,
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        )?;
        let sink = ctx.buffer("clock warm-up sink", 4096, wgpu::BufferUsages::STORAGE)?;
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("clock warm-up"),
            layout: &bgl,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: iterations.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: sink.as_entire_binding(),
                },
            ],
        });
        let layout = ctx
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("clock warm-up"),
                bind_group_layouts: &[Some(&bgl)],
                immediate_size: 0,
            });
        let pipeline = create_pipeline(
            ctx,
            "clock warm-up",
            CLOCK_WARMUP_WGSL,
            "spin",
            &layout,
            true,
        )?;
        Ok(ClockWarmupKernel {
            pipeline,
            bind_group,
            iterations,
        })
    }

    /// One submission of `iterations` per thread, waited for: its seconds.
    fn run(&self, ctx: &GpuContext, iterations: u32) -> Result<f64, GpuError> {
        ctx.queue.write_buffer(
            &self.iterations,
            0,
            bytemuck::bytes_of(&[iterations, 0, 0, 0]),
        );
        let mut enc = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("clock warm-up"),
            });
        encode_dispatch(
            &mut enc,
            "clock warm-up",
            &self.pipeline,
            &[&self.bind_group],
            WORKGROUPS,
        );
        let t = Instant::now();
        ctx.queue.submit([enc.finish()]);
        ctx.wait()?;
        Ok(t.elapsed().as_secs_f64())
    }
}

/// The last `n` of `times` are within `tol` of the fastest of all.
fn settled(times: &[f64], n: usize, tol: f64) -> bool {
    if times.len() < n.max(1) {
        return false;
    }
    let fastest = times.iter().cloned().fold(f64::INFINITY, f64::min);
    times[times.len() - n..]
        .iter()
        .all(|&t| t <= fastest * (1.0 + tol))
}

impl GpuContext {
    fn clock_warmup_kernel(&self) -> Result<&ClockWarmupKernel, GpuError> {
        if let Some(k) = self.clock_warmup.get() {
            return Ok(k);
        }
        let k = ClockWarmupKernel::new(self)?;
        Ok(self.clock_warmup.get_or_init(|| k))
    }

    /// Keep the GPU busy until its clocks are up (see the module's notes); a no-op on a
    /// software adapter. Waits for the queue first, so earlier work does not count.
    pub fn warm_clocks(&self, w: WarmClocks) -> Result<ClockWarmupReport, GpuError> {
        if self.is_software() && !w.on_software {
            return Ok(ClockWarmupReport {
                skipped: true,
                ..Default::default()
            });
        }
        self.wait()?;
        let kernel = self.clock_warmup_kernel()?;
        let t0 = Instant::now();
        // Calibrate: grow the loop until one submission takes about the target.
        let mut iterations = 64u32;
        let mut t = kernel.run(self, iterations)?;
        while t < TARGET_SUBMISSION_S * 0.5 && iterations < (1 << 24) {
            let scale = (TARGET_SUBMISSION_S / t.max(1e-6)).clamp(2.0, 16.0);
            iterations = ((iterations as f64) * scale).min((1 << 24) as f64) as u32;
            t = kernel.run(self, iterations)?;
        }
        let mut times = vec![t];
        while t0.elapsed().as_secs_f64() < w.max_s {
            if t0.elapsed().as_secs_f64() >= w.min_s && settled(&times, w.settled, w.tolerance) {
                break;
            }
            times.push(kernel.run(self, iterations)?);
        }
        Ok(ClockWarmupReport {
            seconds: t0.elapsed().as_secs_f64(),
            times,
            skipped: false,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::settled;

    #[test]
    fn settled_needs_the_last_times_near_the_fastest() {
        // Clocks rising: times fall, then hold.
        let rising = [6.0, 4.0, 3.0, 2.1, 2.0, 2.02, 2.01, 2.03];
        assert!(!settled(&rising[..4], 3, 0.03));
        assert!(settled(&rising, 4, 0.03));
        // A plateau above the fastest seen is not settled.
        assert!(!settled(&[2.0, 3.0, 3.0, 3.0], 3, 0.03));
        assert!(!settled(&[2.0], 2, 0.03));
    }
}
