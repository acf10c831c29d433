//! Per-stage GPU time from timestamp queries written at the start and end of each stage's
//! compute pass. Where the adapter lacks `TIMESTAMP_QUERY` there are simply no GPU timings.

use super::context::{map_read, GpuContext};
use super::error::GpuError;

pub struct Timestamps {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    capacity: u32,
    /// Labels of the query pairs written since the last collect.
    labels: Vec<&'static str>,
    period_ns: f64,
}

impl Timestamps {
    /// `pairs` begin/end pairs per collect; None when the device has no timestamp queries.
    pub fn new(ctx: &GpuContext, pairs: u32) -> Result<Option<Timestamps>, GpuError> {
        if !ctx.has_timestamps() {
            return Ok(None);
        }
        let capacity = (pairs * 2).clamp(2, wgpu::QUERY_SET_MAX_QUERIES) & !1;
        let set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor { label: Some("stage timestamps"), ty: wgpu::QueryType::Timestamp, count: capacity });
        let bytes = capacity as u64 * 8;
        let resolve = ctx.buffer("timestamp resolve", bytes, wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC)?;
        let readback = ctx.buffer("timestamp readback", bytes, wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST)?;
        Ok(Some(Timestamps { set, resolve, readback, capacity, labels: Vec::new(), period_ns: ctx.queue.get_timestamp_period() as f64 }))
    }

    /// Timestamp writes for a pass labelled `label`, or None when the set is full.
    pub fn pass_writes(&mut self, label: &'static str) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        let k = self.labels.len() as u32 * 2;
        if k + 2 > self.capacity {
            return None;
        }
        self.labels.push(label);
        Some(wgpu::ComputePassTimestampWrites { query_set: &self.set, beginning_of_pass_write_index: Some(k), end_of_pass_write_index: Some(k + 1) })
    }

    /// Room for `pairs` more passes before the next collect.
    pub fn has_room(&self, pairs: u32) -> bool {
        (self.labels.len() as u32 + pairs) * 2 <= self.capacity
    }

    /// Resolve the queries written so far into the readback buffer (call before submit).
    pub fn resolve(&self, enc: &mut wgpu::CommandEncoder) {
        let n = self.labels.len() as u32 * 2;
        if n == 0 {
            return;
        }
        enc.resolve_query_set(&self.set, 0..n, &self.resolve, 0);
        enc.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, n as u64 * 8);
    }

    /// After the submission that resolved them: (label, seconds) per pass; resets.
    pub fn collect(&mut self, ctx: &GpuContext) -> Result<Vec<(&'static str, f64)>, GpuError> {
        let n = self.labels.len();
        if n == 0 {
            return Ok(Vec::new());
        }
        let bytes = map_read(ctx, &self.readback, n as u64 * 16)?;
        let ticks: Vec<u64> = bytes.chunks_exact(8).map(|c| u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])).collect();
        let out = self
            .labels
            .drain(..)
            .enumerate()
            .map(|(i, l)| {
                let (a, b) = (ticks[2 * i], ticks[2 * i + 1]);
                (l, b.saturating_sub(a) as f64 * self.period_ns * 1e-9)
            })
            .collect();
        Ok(out)
    }
}
