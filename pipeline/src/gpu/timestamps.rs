//! Per-stage GPU time from timestamp queries: at the start and end of each stage's compute
//! pass, or, where the adapter has `TIMESTAMP_QUERY_INSIDE_PASSES`, between the dispatches
//! of one pass. Where the adapter lacks `TIMESTAMP_QUERY` there are no GPU timings.

use super::context::{map_read, GpuContext};
use super::error::GpuError;

pub struct Timestamps {
    pub set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    capacity: u32,
    /// Queries written since the last collect.
    next: u32,
    /// (start query, end query, label) of each timed interval.
    intervals: Vec<(u32, u32, &'static str)>,
    period_ns: f64,
}

impl Timestamps {
    /// Room for `queries` queries per collect; None when the device has no timestamps.
    pub fn new(ctx: &GpuContext, queries: u32) -> Result<Option<Timestamps>, GpuError> {
        if !ctx.has_timestamps() {
            return Ok(None);
        }
        let capacity = queries.clamp(2, wgpu::QUERY_SET_MAX_QUERIES);
        let set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("stage timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: capacity,
        });
        let bytes = capacity as u64 * 8;
        let resolve = ctx.buffer(
            "timestamp resolve",
            bytes,
            wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
        )?;
        let readback = ctx.buffer(
            "timestamp readback",
            bytes,
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        )?;
        Ok(Some(Timestamps {
            set,
            resolve,
            readback,
            capacity,
            next: 0,
            intervals: Vec::new(),
            period_ns: ctx.queue.get_timestamp_period() as f64,
        }))
    }

    /// Queries the set holds per collect.
    pub fn capacity(&self) -> u32 {
        self.capacity
    }

    /// The next query index, or None when the set is full until the next collect.
    pub fn alloc(&mut self) -> Option<u32> {
        (self.next < self.capacity).then(|| {
            self.next += 1;
            self.next - 1
        })
    }

    /// Time from query `a` to query `b` counts for `label`.
    pub fn interval(&mut self, a: u32, b: u32, label: &'static str) {
        self.intervals.push((a, b, label));
    }

    /// Timestamp writes around a pass labelled `label`, or None when the set is full.
    pub fn pass_writes(
        &mut self,
        label: &'static str,
    ) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        if self.next + 2 > self.capacity {
            return None;
        }
        let k = self.next;
        self.next += 2;
        self.intervals.push((k, k + 1, label));
        Some(wgpu::ComputePassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(k),
            end_of_pass_write_index: Some(k + 1),
        })
    }

    /// Resolve the queries written so far into the readback buffer (call before submit).
    pub fn resolve(&self, enc: &mut wgpu::CommandEncoder) {
        if self.next == 0 {
            return;
        }
        enc.resolve_query_set(&self.set, 0..self.next, &self.resolve, 0);
        enc.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, self.next as u64 * 8);
    }

    /// After the submission that resolved them: (label, seconds) per interval; resets.
    pub fn collect(&mut self, ctx: &GpuContext) -> Result<Vec<(&'static str, f64)>, GpuError> {
        if self.next == 0 {
            self.intervals.clear();
            return Ok(Vec::new());
        }
        let bytes = map_read(ctx, &self.readback, self.next as u64 * 8)?;
        let ticks: Vec<u64> = bytes
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect();
        let out = self
            .intervals
            .drain(..)
            .map(|(a, b, l)| {
                (
                    l,
                    ticks[b as usize].saturating_sub(ticks[a as usize]) as f64
                        * self.period_ns
                        * 1e-9,
                )
            })
            .collect();
        self.next = 0;
        Ok(out)
    }
}
