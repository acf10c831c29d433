//! One-off compute kernels for tests and checks: bind a few input buffers and one output
//! buffer in group 0 (and optionally a resource group 1), run, read the output back.

use super::context::GpuContext;
use super::error::GpuError;
use super::executor::{create_pipeline, encode_dispatch, layout_entries, BindKind};

pub struct Probe<'a> {
    /// Complete WGSL: inputs at `@group(0) @binding(0..k)` (storage, read), the output at
    /// `@binding(k)` (storage, read_write).
    pub source: String,
    pub entry: &'a str,
    pub inputs: Vec<Vec<u8>>,
    pub output_bytes: u64,
    /// Workgroups dispatched (x).
    pub workgroups: u32,
    /// Bind group 1, if the kernel reads resources.
    pub resources: Option<(&'a wgpu::BindGroupLayout, &'a wgpu::BindGroup)>,
}

pub fn run_probe(ctx: &GpuContext, p: &Probe<'_>) -> Result<Vec<u8>, GpuError> {
    let mut kinds = vec![BindKind::StorageRead; p.inputs.len()];
    kinds.push(BindKind::StorageReadWrite);
    let bgl = ctx
        .device
        .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("probe"),
            entries: &layout_entries(&kinds),
        });
    let mut bufs = Vec::new();
    for (i, d) in p.inputs.iter().enumerate() {
        bufs.push(ctx.buffer_init(&format!("probe input {i}"), d, wgpu::BufferUsages::STORAGE)?);
    }
    let out = ctx.buffer(
        "probe output",
        p.output_bytes,
        wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
    )?;
    bufs.push(out);
    let entries: Vec<wgpu::BindGroupEntry> = bufs
        .iter()
        .enumerate()
        .map(|(i, b)| wgpu::BindGroupEntry {
            binding: i as u32,
            resource: b.as_entire_binding(),
        })
        .collect();
    let bg = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("probe"),
        layout: &bgl,
        entries: &entries,
    });
    let mut layouts = vec![Some(&bgl)];
    if let Some((l, _)) = p.resources {
        layouts.push(Some(l));
    }
    let pl = ctx
        .device
        .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("probe"),
            bind_group_layouts: &layouts,
            immediate_size: 0,
        });
    let pipeline = create_pipeline(ctx, "probe", &p.source, p.entry, &pl, false)?;
    let mut enc = ctx
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("probe"),
        });
    let mut groups = vec![&bg];
    if let Some((_, g)) = p.resources {
        groups.push(g);
    }
    encode_dispatch(&mut enc, "probe", &pipeline, &groups, p.workgroups);
    ctx.queue.submit([enc.finish()]);
    ctx.wait()?;
    ctx.read_buffer(bufs.last().expect("output"), 0, p.output_bytes)
}
