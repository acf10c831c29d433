//! The GPU executor: compiles each stage of a validated graph once, allocates the slot
//! arenas from the slot declarations, and runs batches wavefront style like the CPU
//! executor, with the bounce loop on the GPU: stages dispatch indirectly over their queue,
//! the writing stage appends with an atomic counter, a one-thread flip kernel turns the
//! count into the next dispatch's arguments. The CPU reads the counters back once per chunk
//! of bounces: the first batch starts with `bounces_per_sync` and lets the chunks grow with
//! the decay of the live count; later batches start with as many bounces as the last batch
//! needed (the flip counts them on the GPU), so a batch usually costs one readback (empty
//! dispatches past the end of the loop cost next to nothing).
//!
//! Generic over the resources type like the CPU executor: the caller supplies a
//! [`GpuResourceSet`] (bind group 1 and the WGSL that declares it) and knows what it holds.

use std::sync::Arc;
use std::time::Duration;

use crate::cpu::StageTimings;
use crate::graph::StageGraph;
use crate::slot::{Elem, Sizes, QUEUE_ITEMS};

use super::arena::{entry_wgsl, ArenaKind, ArenaLayout, Distribution, QUEUE_NONEMPTY_FLIPS};
use super::compose::{validate_wgsl, ShaderLibrary};
use super::context::{map_read, GpuContext};
use super::error::GpuError;
use super::timestamps::Timestamps;

/// Longest the bounce loop may run before the executor calls it a runaway (as on the CPU).
const MAX_LOOP_ITERATIONS: u64 = 1 << 16;
/// Longest chunk of bounces between two readbacks while the loop's length is unknown.
const MAX_CHUNK: u32 = 64;
/// Longest first chunk of a batch whose length is known from the batch before.
const MAX_LEARNED_CHUNK: u32 = 256;

/// Bounces to dispatch before the next readback: with `live` paths left after a chunk of
/// `k` bounces that started with `prev` (None: the first chunk, length unknown), the
/// per-bounce survival r = (live / prev)^(1/k) predicts ln(2 live) / -ln(r) bounces until
/// the queue is empty; one more for safety, at least `k0`, at most MAX_CHUNK.
pub fn next_chunk(k: u32, prev: Option<u32>, live: u32, k0: u32) -> u32 {
    let Some(prev) = prev.filter(|&p| p > live) else {
        return (k * 2).clamp(k0, MAX_CHUNK);
    };
    let r = (live as f64 / prev as f64).powf(1.0 / k as f64);
    let left = ((2.0 * live as f64).ln() / -r.ln()).ceil();
    if !left.is_finite() {
        return MAX_CHUNK;
    }
    (left as u32 + 1).clamp(k0, MAX_CHUNK)
}

/// How the kernels that declare themselves persistent spread their items over the GPU.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum WorkDistribution {
    /// One thread per item.
    #[default]
    Plain,
    /// Persistent threads, a static share of the items per workgroup (the paper).
    PersistentStatic,
    /// Persistent threads fetching batches from an atomic counter (Aila & Laine).
    PersistentAtomic,
}

#[derive(Clone, Debug)]
pub struct GpuOptions {
    /// Bounces dispatched between two reads of the loop queue's length.
    pub bounces_per_sync: u32,
    /// Create shader modules without runtime bounds checks (`ShaderRuntimeChecks::unchecked`).
    pub trusted_shaders: bool,
    /// Per-stage timestamp queries, where the adapter has them (a query between every two
    /// dispatches: off unless asked for, as it costs GPU time on some drivers).
    pub timestamps: bool,
    /// Work distribution of the kernels that declare themselves persistent
    /// ([`GpuKernel::persistent`](crate::GpuKernel)); the others run plain.
    pub distribution: WorkDistribution,
    /// Workgroups of a persistent dispatch.
    pub persistent_groups: u32,
    /// Items a persistent-atomic workgroup fetches at once (a multiple of its size).
    pub atomic_batch: u32,
    /// Zero the slot arenas in one submission at set-up (see `clear_at_setup`); off leaves
    /// the zero-filling to wgpu, inside the first batch (for comparison).
    pub clear_slots: bool,
    /// Module-scope `var<private>` variables the stages leave uninitialised (a traversal
    /// stack written before it is read): the stages then go to the driver as SPIR-V without
    /// WGSL's zero-fill of those variables ([`super::spirv`]; the device needs SPIR-V
    /// passthrough). Empty: the WGSL as it is.
    pub uninitialised_private: Vec<&'static str>,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            bounces_per_sync: 4,
            trusted_shaders: false,
            timestamps: false,
            distribution: WorkDistribution::Plain,
            persistent_groups: 2048,
            atomic_batch: 256,
            clear_slots: true,
            uninitialised_private: Vec::new(),
        }
    }
}

/// The distribution a kernel runs with under `opts`: a persistent one only where the kernel
/// asks for it.
pub fn stage_distribution(
    persistent: bool,
    opts: &GpuOptions,
    wg: u32,
    work_counter: u32,
) -> Distribution {
    match (persistent, opts.distribution) {
        (false, _) | (true, WorkDistribution::Plain) => Distribution::Plain,
        (true, WorkDistribution::PersistentStatic) => Distribution::PersistentStatic,
        (true, WorkDistribution::PersistentAtomic) => Distribution::PersistentAtomic {
            counter: work_counter,
            batch: opts.atomic_batch.max(wg).next_multiple_of(wg),
        },
    }
}

/// What the kernels read besides slots, on the GPU: bind group 1 and its WGSL.
pub struct GpuResourceSet {
    /// Every WGSL module a stage may import.
    pub library: ShaderLibrary,
    /// Module of `library` imported by every stage first: the group(1) declarations.
    pub prelude: String,
    pub layout: wgpu::BindGroupLayout,
    pub bind_group: wgpu::BindGroup,
    /// Storage buffers in group 1 (for the per-stage limit).
    pub storage_buffers: u32,
    /// Bytes of the buffers in group 1.
    pub bytes: u64,
}

struct StagePipeline {
    name: &'static str,
    pipeline: wgpu::ComputePipeline,
    /// Index of its indirect arguments in the indirect buffer.
    dispatch_slot: u32,
    /// Queues (indices into layout.queues) flipped after the stage, and whether the flip
    /// counts a bounce (`nonempty_flips`; false for a mid-loop flip of the loop's queue).
    flips: Vec<(usize, bool)>,
}

pub struct GpuExecutor<R> {
    pub graph: StageGraph<R>,
    pub layout: ArenaLayout,
    pub ctx: Arc<GpuContext>,
    pub timings: StageTimings,
    pub opts: GpuOptions,
    arenas: Vec<wgpu::Buffer>,
    counters: wgpu::Buffer,
    counters_readback: wgpu::Buffer,
    indirect: wgpu::Buffer,
    batch: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    flip_bind_group: wgpu::BindGroup,
    res: GpuResourceSet,
    stages: Vec<StagePipeline>,
    /// Per queue: the flip kernel that counts non-empty flips, and the one that does not.
    flips: Vec<[Option<wgpu::ComputePipeline>; 2]>,
    /// Indirect slots: (queue index, workgroup size, max workgroups).
    dispatch: Vec<(usize, u32, u32)>,
    /// Persistent-atomic work counters: (domain queue, counter word).
    work_counters: Vec<(usize, u32)>,
    timestamps: Option<Timestamps>,
    stats: Vec<u64>,
    queue_lens: Vec<u32>,
    /// Bounce-loop iterations dispatched, summed over batches.
    pub loop_iterations: u64,
    /// Bounce-loop iterations that had live paths, summed over batches (the rest were
    /// empty dispatches past the end of a batch's loop).
    pub loop_iterations_needed: u64,
    /// Per queue: flips that left items, since the queue's count was last reset.
    nonempty_flips: Vec<u32>,
    /// Bounces the last batch's loop needed (the first chunk of the next batch).
    learned_bounces: Option<u32>,
    /// Submissions that waited for a counter readback.
    pub syncs: u64,
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// Bind group layout entries for storage buffers and uniforms, in binding order.
pub fn layout_entries(kinds: &[BindKind]) -> Vec<wgpu::BindGroupLayoutEntry> {
    kinds
        .iter()
        .enumerate()
        .map(|(i, k)| match k {
            BindKind::StorageRead => storage_entry(i as u32, true),
            BindKind::StorageReadWrite => storage_entry(i as u32, false),
            BindKind::Uniform => uniform_entry(i as u32),
        })
        .collect()
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BindKind {
    StorageRead,
    StorageReadWrite,
    Uniform,
}

/// Zero the slot arenas in one submission at set-up: wgpu zero-fills the unwritten ranges
/// of a buffer the first time a submission uses it, which put the clear of a render's
/// slots (gigabytes for a cache's gather) inside its first timed batch; a clear marks them
/// written. [`GpuOptions::clear_slots`] off leaves the zero-filling to wgpu (for comparison).
fn clear_at_setup(ctx: &GpuContext, arenas: &[wgpu::Buffer]) {
    let mut enc = ctx
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("clear slots"),
        });
    for a in arenas {
        enc.clear_buffer(a, 0, None);
    }
    ctx.queue.submit([enc.finish()]);
}

/// Encode one compute pass of `pipeline` over `workgroups` (x) workgroups, with
/// `groups[i]` at bind group i: the one-off kernels outside a stage graph (cache queries and
/// misses, the G-buffer's bits and placement, tile statistics, probes, the clock warm-up).
pub fn encode_dispatch(
    enc: &mut wgpu::CommandEncoder,
    label: &str,
    pipeline: &wgpu::ComputePipeline,
    groups: &[&wgpu::BindGroup],
    workgroups: u32,
) {
    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
        label: Some(label),
        timestamp_writes: None,
    });
    pass.set_pipeline(pipeline);
    for (i, g) in groups.iter().enumerate() {
        pass.set_bind_group(i as u32, *g, &[]);
    }
    pass.dispatch_workgroups(workgroups, 1, 1);
}

/// Create a shader module and compute pipeline, catching wgpu's validation errors.
pub fn create_pipeline(
    ctx: &GpuContext,
    label: &str,
    source: &str,
    entry: &str,
    layout: &wgpu::PipelineLayout,
    trusted: bool,
) -> Result<wgpu::ComputePipeline, GpuError> {
    create_pipeline_with(ctx, label, source, entry, layout, trusted, true)
}

/// [`create_pipeline`], choosing whether workgroup memory is zero-initialised (kernels that
/// write every workgroup word before reading it may skip the clear).
pub fn create_pipeline_with(
    ctx: &GpuContext,
    label: &str,
    source: &str,
    entry: &str,
    layout: &wgpu::PipelineLayout,
    trusted: bool,
    zero_initialize_workgroup_memory: bool,
) -> Result<wgpu::ComputePipeline, GpuError> {
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let desc = wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    };
    let module = if trusted {
        // SAFETY: the WGSL was validated by naga above; the kernels index only within the
        // ranges the executor allocates (switch: GpuOptions::trusted_shaders).
        unsafe {
            ctx.device
                .create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked())
        }
    } else {
        ctx.device.create_shader_module(desc)
    };
    let pipeline = compute_pipeline(
        ctx,
        label,
        layout,
        &module,
        entry,
        zero_initialize_workgroup_memory,
    );
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(GpuError::Shader {
            stage: label.to_string(),
            msg: e.to_string(),
        });
    }
    ctx.check()?;
    Ok(pipeline)
}

/// The compute pipeline of `module`'s `entry` under `layout` (WGSL or SPIR-V modules alike).
pub(crate) fn compute_pipeline(
    ctx: &GpuContext,
    label: &str,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    entry: &str,
    zero_initialize_workgroup_memory: bool,
) -> wgpu::ComputePipeline {
    ctx.device
        .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(label),
            layout: Some(layout),
            module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                zero_initialize_workgroup_memory,
                ..Default::default()
            },
            cache: None,
        })
}

/// The complete WGSL of one stage: its constants, the generated slot accessors, the
/// resource prelude, its module (with imports and flags) and the generated entry point.
#[allow(clippy::too_many_arguments)]
pub fn compose_stage(
    layout: &ArenaLayout,
    k: &crate::stage::GpuKernel,
    name: &str,
    describe: &str,
    reads: &[crate::slot::SlotUse],
    writes: &[crate::slot::SlotUse],
    wg: u32,
    library: &ShaderLibrary,
    prelude: &str,
    dist: Distribution,
) -> Result<super::compose::Composed, GpuError> {
    let mut src = format!("// stage '{name}' ({describe})\n");
    for (c, v) in &k.consts {
        src.push_str(&format!("const {c} = {v};\n"));
    }
    src.push_str(&layout.stage_wgsl(reads, writes)?);
    src.push_str(&format!("// #import {prelude}\n// #import {}\n", k.module));
    let all: Vec<_> = reads.iter().chain(writes.iter()).copied().collect();
    src.push_str(&entry_wgsl(
        k.entry,
        k.domain,
        wg,
        &layout.queues_used(&all),
        dist,
    ));
    library
        .compose_source(&format!("<generated for {name}>"), &src, &k.flags)
        .map_err(|msg| GpuError::Shader {
            stage: name.to_string(),
            msg,
        })
}

/// Compose and validate (naga) the WGSL of every stage of `graph`, without a device:
/// (stage name, composed source) in execution order.
pub fn compose_graph<R>(
    graph: &StageGraph<R>,
    sizes: &Sizes,
    stats: &[&'static str],
    library: &ShaderLibrary,
    prelude: &str,
    opts: &GpuOptions,
) -> Result<Vec<(&'static str, super::compose::Composed)>, GpuError> {
    let layout = ArenaLayout::new(&graph.slots, sizes, stats, u32::MAX as u64)?;
    let mut out = Vec::new();
    for i in 0..graph.order.len() {
        let stage = graph.stage(i);
        let name = stage.name();
        let k = stage
            .gpu_kernel()
            .ok_or_else(|| GpuError::NoKernel(name.to_string()))?;
        let dist = stage_distribution(
            k.persistent,
            opts,
            k.workgroup_size,
            layout.counter_words() + i as u32,
        );
        let c = compose_stage(
            &layout,
            &k,
            name,
            &stage.describe(),
            &stage.reads(),
            &stage.writes(),
            k.workgroup_size,
            library,
            prelude,
            dist,
        )?;
        validate_wgsl(&c).map_err(|msg| GpuError::Shader {
            stage: name.to_string(),
            msg,
        })?;
        out.push((name, c));
    }
    Ok(out)
}

/// Whether stage `i + 1` also appends to `queue` in the same part of the graph (both in the
/// bounce loop or both outside it): then `queue` is flipped once, after the later one (the
/// split scheme's requeue appends to the live queue after material).
fn next_stage_appends<R>(graph: &StageGraph<R>, i: usize, queue: &str) -> bool {
    if i + 1 >= graph.order.len() {
        return false;
    }
    let in_loop = |k: usize| graph.bounce.is_some_and(|(f, l, _)| k >= f && k <= l);
    in_loop(i) == in_loop(i + 1)
        && graph
            .stage(i + 1)
            .writes()
            .iter()
            .any(|w| w.slot == queue && w.column == QUEUE_ITEMS)
}

/// Whether stage `i`'s flip of `queue` marks a bounce: every flip but one of the loop's
/// queue by a loop stage before the loop's last writer of it (the split scheme's intersect
/// hands the resolved rays on through the live queue mid-loop).
fn counts_iteration<R>(graph: &StageGraph<R>, i: usize, queue: &str) -> bool {
    let Some((f, l, q)) = graph.bounce else {
        return true;
    };
    if q != queue || i < f || i > l {
        return true;
    }
    !(i + 1..=l).any(|k| {
        graph
            .stage(k)
            .writes()
            .iter()
            .any(|w| w.slot == queue && w.column == QUEUE_ITEMS)
    })
}

impl<R> GpuExecutor<R> {
    /// Compile every stage of `graph` and allocate its slots for `sizes`. `stats` are the
    /// statistics the kernels may `count_add` to.
    pub fn new(
        ctx: Arc<GpuContext>,
        graph: StageGraph<R>,
        sizes: &Sizes,
        stats: &[&'static str],
        res: GpuResourceSet,
        opts: GpuOptions,
    ) -> Result<GpuExecutor<R>, GpuError> {
        let limits = &ctx.limits;
        let layout = ArenaLayout::new(
            &graph.slots,
            sizes,
            stats,
            limits.max_storage_buffer_binding_size,
        )?;
        let storage_needed = layout.arenas.len() as u32 + 1 + res.storage_buffers;
        if storage_needed > limits.max_storage_buffers_per_shader_stage {
            return Err(GpuError::TooManyBindings {
                stage: "every stage".into(),
                needed: storage_needed,
                max: limits.max_storage_buffers_per_shader_stage,
            });
        }
        let rw = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC;
        let mut arenas = Vec::new();
        for a in &layout.arenas {
            arenas.push(ctx.buffer(&a.name, a.bytes, rw)?);
        }
        // Counters: queues, statistics, then one work counter per stage (persistent-atomic).
        let counter_bytes = (layout.counter_words() as u64 + graph.order.len() as u64) * 4;
        let counters = ctx.buffer("counters", counter_bytes, rw)?;
        let counters_readback = ctx.buffer(
            "counters readback",
            counter_bytes,
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        )?;
        let batch = ctx.buffer(
            "batch params",
            64,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        )?;

        // Group 0: arenas, counters, batch params.
        let mut kinds = vec![BindKind::StorageReadWrite; layout.arenas.len() + 1];
        kinds.push(BindKind::Uniform);
        let bgl0 = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("slots"),
                entries: &layout_entries(&kinds),
            });
        let mut entries: Vec<wgpu::BindGroupEntry> = arenas
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        entries.push(wgpu::BindGroupEntry {
            binding: layout.counters_binding(),
            resource: counters.as_entire_binding(),
        });
        entries.push(wgpu::BindGroupEntry {
            binding: layout.batch_binding(),
            resource: batch.as_entire_binding(),
        });
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("slots"),
            layout: &bgl0,
            entries: &entries,
        });
        let pipeline_layout = ctx
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("stages"),
                bind_group_layouts: &[Some(&bgl0), Some(&res.layout)],
                immediate_size: 0,
            });

        // Stages.
        let max_groups = limits.max_compute_workgroups_per_dimension.max(1);
        let mut dispatch: Vec<(usize, u32, u32)> = Vec::new();
        let mut work_counters: Vec<(usize, u32)> = Vec::new();
        let mut stages = Vec::new();
        let mut flipped: Vec<(usize, bool)> = Vec::new();
        for i in 0..graph.order.len() {
            let stage = graph.stage(i).clone();
            let name = stage.name();
            let k = stage
                .gpu_kernel()
                .ok_or_else(|| GpuError::NoKernel(name.to_string()))?;
            let reads = stage.reads();
            let writes = stage.writes();
            let q = layout
                .queues
                .iter()
                .position(|q| q.name == k.domain)
                .ok_or_else(|| {
                    GpuError::Slot(format!(
                        "stage '{name}': domain '{}' is not a queue",
                        k.domain
                    ))
                })?;
            if !reads
                .iter()
                .chain(writes.iter())
                .any(|u| u.slot == k.domain && u.column == QUEUE_ITEMS)
            {
                return Err(GpuError::Slot(format!(
                    "stage '{name}' runs over queue '{}' but does not declare it",
                    k.domain
                )));
            }
            let wg = k.workgroup_size.clamp(
                1,
                limits
                    .max_compute_invocations_per_workgroup
                    .min(limits.max_compute_workgroup_size_x),
            );
            let work_counter = layout.counter_words() + i as u32;
            let dist = stage_distribution(k.persistent, &opts, wg, work_counter);
            let mut maxg =
                (layout.queues[q].capacity.div_ceil(wg as u64) as u32).clamp(1, max_groups);
            if dist != Distribution::Plain {
                maxg = maxg.min(opts.persistent_groups.max(1));
            }
            if let Distribution::PersistentAtomic { .. } = dist {
                work_counters.push((q, work_counter));
            }
            let dispatch_slot = match dispatch
                .iter()
                .position(|&(dq, dw, dm)| dq == q && dw == wg && dm == maxg)
            {
                Some(s) => s as u32,
                None => {
                    dispatch.push((q, wg, maxg));
                    dispatch.len() as u32 - 1
                }
            };
            let mut flips = Vec::new();
            for w in &writes {
                if w.column == QUEUE_ITEMS {
                    if let Some(qi) = layout.queues.iter().position(|q| q.name == w.slot) {
                        if !flips.iter().any(|&(f, _)| f == qi)
                            && !next_stage_appends(&graph, i, w.slot)
                        {
                            flips.push((qi, counts_iteration(&graph, i, w.slot)));
                        }
                    }
                }
            }
            flipped.extend(flips.iter().copied());
            let composed = compose_stage(
                &layout,
                &k,
                name,
                &stage.describe(),
                &reads,
                &writes,
                wg,
                &res.library,
                &res.prelude,
                dist,
            )?;
            validate_wgsl(&composed).map_err(|msg| GpuError::Shader {
                stage: name.to_string(),
                msg,
            })?;
            let pipeline = if opts.uninitialised_private.is_empty() {
                create_pipeline(
                    &ctx,
                    name,
                    &composed.source,
                    "rayflow_main",
                    &pipeline_layout,
                    opts.trusted_shaders,
                )?
            } else {
                super::spirv::create_pipeline_spirv(
                    &ctx,
                    name,
                    &composed.source,
                    "rayflow_main",
                    &pipeline_layout,
                    &super::spirv::SpirvOptions {
                        trusted: opts.trusted_shaders,
                        zero_initialize_workgroup_memory: true,
                        uninitialised: &opts.uninitialised_private,
                    },
                )?
            };
            stages.push(StagePipeline {
                name,
                pipeline,
                dispatch_slot,
                flips,
            });
        }

        // Flip kernels, one per queue some stage writes.
        let indirect = ctx.buffer(
            "indirect args",
            (dispatch.len().max(1) * 12) as u64,
            wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::INDIRECT
                | wgpu::BufferUsages::COPY_DST,
        )?;
        let flip_bgl = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("flip"),
                entries: &layout_entries(&[BindKind::StorageReadWrite, BindKind::StorageReadWrite]),
            });
        let flip_bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("flip"),
            layout: &flip_bgl,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: counters.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: indirect.as_entire_binding(),
                },
            ],
        });
        let flip_layout = ctx
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("flip"),
                bind_group_layouts: &[Some(&flip_bgl)],
                immediate_size: 0,
            });
        let mut flips = Vec::new();
        for (qi, q) in layout.queues.iter().enumerate() {
            let mut kernels: [Option<wgpu::ComputePipeline>; 2] = [None, None];
            for (v, counting) in [true, false].into_iter().enumerate() {
                if !flipped.contains(&(qi, counting)) {
                    continue;
                }
                let slots: Vec<(u32, u32, u32)> = dispatch
                    .iter()
                    .enumerate()
                    .filter(|(_, d)| d.0 == qi)
                    .map(|(s, d)| (s as u32, d.1, d.2))
                    .collect();
                let resets: Vec<u32> = work_counters
                    .iter()
                    .filter(|w| w.0 == qi)
                    .map(|w| w.1)
                    .collect();
                let src = layout.flip_wgsl(q, &slots, &resets, counting);
                let label = format!("flip {}", q.name);
                let composed = ShaderLibrary::new()
                    .compose_source(&label, &src, &[])
                    .map_err(|msg| GpuError::Shader {
                        stage: label.clone(),
                        msg,
                    })?;
                validate_wgsl(&composed).map_err(|msg| GpuError::Shader {
                    stage: label.clone(),
                    msg,
                })?;
                kernels[v] = Some(create_pipeline(
                    &ctx,
                    &label,
                    &src,
                    "flip",
                    &flip_layout,
                    false,
                )?);
            }
            flips.push(kernels);
        }

        let queries_per_sync = ((MAX_LEARNED_CHUNK + 2) * graph.order.len() as u32 * 2 + 8)
            .min(wgpu::QUERY_SET_MAX_QUERIES);
        let timestamps = if opts.timestamps {
            Timestamps::new(&ctx, queries_per_sync)?
        } else {
            None
        };
        let nstats = layout.stats.len();
        let nq = layout.queues.len();
        if opts.clear_slots {
            clear_at_setup(&ctx, &arenas);
        }
        ctx.check()?;
        Ok(GpuExecutor {
            graph,
            layout,
            ctx,
            timings: StageTimings::default(),
            opts,
            arenas,
            counters,
            counters_readback,
            indirect,
            batch,
            bind_group,
            flip_bind_group,
            res,
            stages,
            flips,
            dispatch,
            work_counters,
            timestamps,
            stats: vec![0; nstats],
            queue_lens: vec![0; nq],
            loop_iterations: 0,
            loop_iterations_needed: 0,
            nonempty_flips: vec![0; nq],
            learned_bounces: None,
            syncs: 0,
        })
    }

    /// Bytes of every buffer the executor holds on the GPU (slots, counters, resources).
    pub fn gpu_bytes(&self) -> u64 {
        let own: u64 = self.arenas.iter().map(|b| b.size()).sum::<u64>()
            + self.counters.size()
            + self.counters_readback.size()
            + self.indirect.size()
            + self.batch.size();
        own + self.res.bytes
    }

    /// Start the next batch's loop with `bounces` bounces before its first readback, as if
    /// the last batch had needed that many: for a loop whose length the caller knows (the
    /// cache gather's is its depth), so that the first batch does not pay for finding it
    /// out (on an H200 the teapot's first gather took 3 readbacks and 26 iterations, the
    /// next ones 1 and 14).
    pub fn expect_bounces(&mut self, bounces: u32) {
        self.learned_bounces = Some(bounces.max(1));
    }

    /// Bind group 1 (the resources' tables) as the executor binds it.
    pub fn resources(&self) -> &GpuResourceSet {
        &self.res
    }

    /// Bytes of the slot arenas alone.
    pub fn slot_bytes(&self) -> u64 {
        self.layout.bytes()
    }

    pub fn has_timestamps(&self) -> bool {
        self.timestamps.is_some()
    }

    /// Write `data` into column `slot.column` from element 0 (queue items: the in side).
    pub fn write_column<T: Elem>(
        &self,
        slot: &str,
        column: &str,
        data: &[T],
    ) -> Result<(), GpuError> {
        let c = self
            .layout
            .column(slot, column)
            .ok_or_else(|| GpuError::Slot(format!("no column {slot}.{column} is allocated")))?;
        if c.ty != T::TYPE {
            return Err(GpuError::Slot(format!(
                "column {slot}.{column} is {:?}, written as {:?}",
                c.ty,
                T::TYPE
            )));
        }
        if data.len() as u64 > c.len {
            return Err(GpuError::Slot(format!(
                "column {slot}.{column}: {} elements > capacity {}",
                data.len(),
                c.len
            )));
        }
        if data.is_empty() {
            return Ok(());
        }
        let side = match self.layout.queue(slot) {
            Some(q) if column == QUEUE_ITEMS => self.queue_parity(q.counter)?,
            _ => 0,
        };
        self.ctx.queue.write_buffer(
            &self.arenas[c.arena],
            c.byte_offset(side, 0),
            bytemuck::cast_slice(data),
        );
        Ok(())
    }

    fn queue_parity(&self, _counter: u32) -> Result<u64, GpuError> {
        // Queues the driver fills are never flipped by a stage, so their parity is 0.
        Ok(0)
    }

    /// Read a whole column (queue items: side 0) back to the CPU. Waits for the GPU.
    pub fn read_column<T: Elem>(&self, slot: &str, column: &str) -> Result<Vec<T>, GpuError> {
        let c = self
            .layout
            .column(slot, column)
            .ok_or_else(|| GpuError::Slot(format!("no column {slot}.{column} is allocated")))?;
        if c.ty != T::TYPE {
            return Err(GpuError::Slot(format!(
                "column {slot}.{column} is {:?}, read as {:?}",
                c.ty,
                T::TYPE
            )));
        }
        let bytes = self.ctx.read_buffer(
            &self.arenas[c.arena],
            c.byte_offset(0, 0),
            c.len * c.ty.size() as u64,
        )?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// Several whole columns read back in one round trip (see [`GpuContext::read_buffers`]),
    /// as raw bytes in the order asked; cast each with `bytemuck`. Waits for the GPU.
    pub fn read_columns_bytes(&self, columns: &[(&str, &str)]) -> Result<Vec<Vec<u8>>, GpuError> {
        self.read_columns_with(columns, |views| views.iter().map(|v| v.to_vec()).collect())
    }

    /// Several whole columns in one round trip, handed to `f` as their bytes in the mapped
    /// staging buffer (4-byte aligned), without copies. Waits for the GPU.
    pub fn read_columns_with<T>(
        &self,
        columns: &[(&str, &str)],
        f: impl FnOnce(&[&[u8]]) -> T,
    ) -> Result<T, GpuError> {
        let mut ranges = Vec::with_capacity(columns.len());
        for &(slot, column) in columns {
            let c = self
                .layout
                .column(slot, column)
                .ok_or_else(|| GpuError::Slot(format!("no column {slot}.{column} is allocated")))?;
            ranges.push((
                &self.arenas[c.arena],
                c.byte_offset(0, 0),
                c.len * c.ty.size() as u64,
            ));
        }
        self.ctx.read_buffers_with(&ranges, f)
    }

    /// [`Self::read_columns_with`] over each column's first `elements` elements only (one
    /// side): a gather batch of 5,760 records filled an eighth of its `gathered` columns,
    /// and reading their whole capacity (4.9 MB) took 1.6–2.6 ms a pass on an H100 host.
    pub fn read_column_prefixes_with<T>(
        &self,
        columns: &[(&str, &str)],
        elements: usize,
        f: impl FnOnce(&[&[u8]]) -> T,
    ) -> Result<T, GpuError> {
        let mut ranges = Vec::with_capacity(columns.len());
        for &(slot, column) in columns {
            let c = self
                .layout
                .column(slot, column)
                .ok_or_else(|| GpuError::Slot(format!("no column {slot}.{column} is allocated")))?;
            if elements as u64 > c.len {
                return Err(GpuError::Slot(format!(
                    "reading {elements} elements of {slot}.{column}, which holds {}",
                    c.len
                )));
            }
            ranges.push((
                &self.arenas[c.arena],
                c.byte_offset(0, 0),
                elements as u64 * c.ty.size() as u64,
            ));
        }
        self.ctx.read_buffers_with(&ranges, f)
    }

    /// Bytes of the columns' whole length (for [`GpuContext::reserve_readback`]).
    pub fn columns_bytes(&self, columns: &[(&str, &str)]) -> u64 {
        columns
            .iter()
            .filter_map(|&(slot, column)| self.layout.column(slot, column))
            .map(|c| (c.len * c.ty.size() as u64).next_multiple_of(4))
            .sum()
    }

    /// Zero a column (e.g. the film before a render).
    pub fn clear_column(&self, slot: &str, column: &str) -> Result<(), GpuError> {
        let c = self
            .layout
            .column(slot, column)
            .ok_or_else(|| GpuError::Slot(format!("no column {slot}.{column} is allocated")))?;
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("clear"),
            });
        let bytes = (c.len * c.sides * c.ty.size() as u64).next_multiple_of(4);
        enc.clear_buffer(&self.arenas[c.arena], c.byte_offset(0, 0), Some(bytes));
        self.ctx.queue.submit([enc.finish()]);
        Ok(())
    }

    /// Set a queue's length (its items written with [`write_column`](Self::write_column))
    /// and the indirect arguments of the stages that run over it.
    pub fn set_queue_len(&mut self, queue: &str, n: usize) -> Result<(), GpuError> {
        let qi = self
            .layout
            .queues
            .iter()
            .position(|q| q.name == queue)
            .ok_or_else(|| GpuError::Slot(format!("{queue} is not a queue")))?;
        let q = &self.layout.queues[qi];
        if n as u64 > q.capacity {
            return Err(GpuError::Slot(format!(
                "queue {queue} overflow: {n} > capacity {}",
                q.capacity
            )));
        }
        let n = n as u32;
        self.ctx.queue.write_buffer(
            &self.counters,
            q.counter as u64 * 4,
            bytemuck::cast_slice(&[n, 0u32]),
        );
        for (s, &(dq, wg, maxg)) in self.dispatch.iter().enumerate() {
            if dq == qi {
                let args = [n.div_ceil(wg).min(maxg), 1, 1];
                self.ctx.queue.write_buffer(
                    &self.indirect,
                    s as u64 * 12,
                    bytemuck::cast_slice(&args),
                );
            }
        }
        for &(wq, c) in &self.work_counters {
            if wq == qi {
                self.ctx.queue.write_buffer(
                    &self.counters,
                    c as u64 * 4,
                    bytemuck::bytes_of(&0u32),
                );
            }
        }
        self.queue_lens[qi] = n;
        Ok(())
    }

    /// The length of a queue as of the last counter readback.
    pub fn queue_len(&self, queue: &str) -> usize {
        self.layout
            .queues
            .iter()
            .position(|q| q.name == queue)
            .map(|i| self.queue_lens[i] as usize)
            .unwrap_or(0)
    }

    /// The 16 user words of the per-batch uniform (`batch_word(k)` in WGSL).
    pub fn set_batch_words(&self, words: &[u32]) -> Result<(), GpuError> {
        if words.len() > 16 {
            return Err(GpuError::Slot(format!(
                "{} batch words, at most 16",
                words.len()
            )));
        }
        let mut w = [0u32; 16];
        w[..words.len()].copy_from_slice(words);
        self.ctx
            .queue
            .write_buffer(&self.batch, 0, bytemuck::cast_slice(&w));
        Ok(())
    }

    /// A statistic summed over everything run so far.
    pub fn counter(&self, name: &str) -> u64 {
        self.layout
            .stats
            .iter()
            .position(|s| *s == name)
            .map(|i| self.stats[i])
            .unwrap_or(0)
    }

    pub fn counters(&self) -> Vec<(&'static str, u64)> {
        self.layout
            .stats
            .iter()
            .copied()
            .zip(self.stats.iter().copied())
            .collect()
    }

    /// Encode stages `range` in order: in one compute pass (timestamps between the
    /// dispatches) where the adapter writes timestamps inside passes or timing is off, else
    /// one pass per stage with timestamps at its ends.
    fn encode_stages(
        &mut self,
        enc: &mut wgpu::CommandEncoder,
        range: std::ops::RangeInclusive<usize>,
    ) {
        if range.is_empty() {
            return;
        }
        let one_pass = self.timestamps.is_none()
            || self
                .ctx
                .features
                .contains(wgpu::Features::TIMESTAMP_QUERY_INSIDE_PASSES);
        if !one_pass {
            for i in range {
                let name = self.stages[i].name;
                let tw = self.timestamps.as_mut().and_then(|t| t.pass_writes(name));
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some(name),
                    timestamp_writes: tw,
                });
                self.dispatch_stage(&mut pass, i);
            }
            return;
        }
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("stages"),
            timestamp_writes: None,
        });
        let mut prev = None;
        if let Some(t) = self.timestamps.as_mut() {
            if let Some(q) = t.alloc() {
                pass.write_timestamp(&t.set, q);
                prev = Some(q);
            }
        }
        for i in range {
            self.dispatch_stage(&mut pass, i);
            if let (Some(t), Some(a)) = (self.timestamps.as_mut(), prev) {
                prev = t.alloc();
                if let Some(b) = prev {
                    pass.write_timestamp(&t.set, b);
                    t.interval(a, b, self.stages[i].name);
                }
            }
        }
    }

    /// Stage `i`'s dispatch over its queue, then the flips of the queues it wrote.
    fn dispatch_stage(&self, pass: &mut wgpu::ComputePass<'_>, i: usize) {
        let st = &self.stages[i];
        pass.set_pipeline(&st.pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_bind_group(1, &self.res.bind_group, &[]);
        pass.dispatch_workgroups_indirect(&self.indirect, st.dispatch_slot as u64 * 12);
        for &(q, counting) in &st.flips {
            if let Some(f) = &self.flips[q][usize::from(!counting)] {
                pass.set_pipeline(f);
                pass.set_bind_group(0, &self.flip_bind_group, &[]);
                pass.dispatch_workgroups(1, 1, 1);
            }
        }
    }

    /// Submit `enc` with a counters readback, wait, and fold the counters and timestamps in.
    fn sync(&mut self, mut enc: wgpu::CommandEncoder) -> Result<(), GpuError> {
        let words = self.layout.counter_words() as u64;
        enc.copy_buffer_to_buffer(&self.counters, 0, &self.counters_readback, 0, words * 4);
        let nstats = self.layout.stats.len() as u64;
        if nstats > 0 {
            enc.clear_buffer(
                &self.counters,
                self.layout.stats_base() as u64 * 4,
                Some(nstats * 4),
            );
        }
        if let Some(t) = &self.timestamps {
            t.resolve(&mut enc);
        }
        self.ctx.queue.submit([enc.finish()]);
        self.syncs += 1;
        let bytes = map_read(&self.ctx, &self.counters_readback, words * 4)?;
        let c: Vec<u32> = bytemuck::pod_collect_to_vec(&bytes);
        for (qi, q) in self.layout.queues.iter().enumerate() {
            let base = q.counter as usize;
            self.queue_lens[qi] = c[base];
            self.nonempty_flips[qi] = c[base + QUEUE_NONEMPTY_FLIPS as usize];
            if c[base + 3] != 0 {
                return Err(GpuError::Slot(format!(
                    "queue {} overflow: {} items pushed > capacity {}",
                    q.name,
                    c[base + 3],
                    q.capacity
                )));
            }
        }
        let sb = self.layout.stats_base() as usize;
        for (i, s) in self.stats.iter_mut().enumerate() {
            *s += c[sb + i] as u64;
        }
        if let Some(t) = self.timestamps.as_mut() {
            let times = t.collect(&self.ctx)?;
            for (name, secs) in times {
                let d = Duration::from_secs_f64(secs);
                match self.timings.stages.iter_mut().find(|(n, _, _)| *n == name) {
                    Some(e) => {
                        e.1 += d;
                        e.2 += 1;
                    }
                    None => self.timings.stages.push((name, d, 1)),
                }
            }
        }
        Ok(())
    }

    fn encoder(&self) -> wgpu::CommandEncoder {
        self.ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("batch"),
            })
    }

    /// One batch: the stages before the loop, the loop until its queue empties, the rest.
    /// Call after filling the input queues. The loop queue's length is read back after a
    /// chunk of bounces. The first chunk is as long as the last batch's loop needed (a
    /// little more), so most batches take one readback; the first batch of a render starts
    /// with `bounces_per_sync` and later chunks are as long as the decay of the live count
    /// over the last chunk predicts is left (an empty bounce costs far less than a
    /// readback). The stages after the loop are submitted without a wait;
    /// [`finish`](Self::finish) collects what they counted.
    pub fn run_batch(&mut self) -> Result<(), GpuError> {
        let n = self.stages.len();
        let Some((first, last, queue)) = self.graph.bounce else {
            let mut enc = self.encoder();
            self.encode_stages(&mut enc, 0..=n - 1);
            return self.sync(enc);
        };
        let qi = self
            .layout
            .queues
            .iter()
            .position(|q| q.name == queue)
            .ok_or_else(|| GpuError::Slot(format!("bounce queue '{queue}' is not a queue")))?;
        let flips_word = (self.layout.queues[qi].counter + QUEUE_NONEMPTY_FLIPS) as u64 * 4;
        self.ctx
            .queue
            .write_buffer(&self.counters, flips_word, bytemuck::bytes_of(&0u32));
        let k0 = self.opts.bounces_per_sync.max(1);
        let max_chunk = self.max_chunk(last + 1 - first);
        let mut k = match self.learned_bounces {
            Some(l) => (l + l / 16 + 1).clamp(k0, max_chunk),
            None => k0.min(max_chunk),
        };
        let mut enc = self.encoder();
        if first > 0 {
            self.encode_stages(&mut enc, 0..=first - 1);
        }
        let mut iterations = 0u64;
        let mut prev_live: Option<u32> = None;
        loop {
            for _ in 0..k {
                self.encode_stages(&mut enc, first..=last);
            }
            iterations += k as u64;
            self.sync(enc)?;
            enc = self.encoder();
            let live = self.queue_lens[qi];
            if live == 0 {
                break;
            }
            if iterations > MAX_LOOP_ITERATIONS {
                return Err(GpuError::Other(format!(
                    "bounce loop ran {MAX_LOOP_ITERATIONS} times: queue '{queue}' never empties"
                )));
            }
            k = next_chunk(k, prev_live, live, k0).min(max_chunk);
            prev_live = Some(live);
        }
        // The loop's queue was flipped non-empty once per bounce that had paths: by the
        // stage before the loop and by every bounce but the last.
        let needed = self.nonempty_flips[qi];
        self.learned_bounces = Some(needed.max(1));
        self.loop_iterations += iterations;
        self.loop_iterations_needed += needed as u64;
        if last + 1 < n {
            self.encode_stages(&mut enc, last + 1..=n - 1);
            self.ctx.queue.submit([enc.finish()]);
        }
        Ok(())
    }

    /// Longest chunk of bounces of `stages` stages that one readback's timestamp queries
    /// can time (all of MAX_LEARNED_CHUNK without timestamps).
    fn max_chunk(&self, stages: usize) -> u32 {
        match &self.timestamps {
            None => MAX_LEARNED_CHUNK,
            Some(t) => {
                let per_bounce = 2 * stages as u32 + 1;
                (t.capacity()
                    .saturating_sub(8 + 4 * self.stages.len() as u32)
                    / per_bounce)
                    .clamp(1, MAX_LEARNED_CHUNK)
            }
        }
    }

    /// Wait for everything submitted and fold in the counters it left (call before reading
    /// statistics after the last batch).
    pub fn finish(&mut self) -> Result<(), GpuError> {
        let enc = self.encoder();
        self.sync(enc)
    }

    /// The buffer that holds column `slot.column` and the column's first element in the
    /// arena's units (words or vec4s), for kernels outside the graph that read the slots
    /// in place (the adaptive driver's tile statistics read the film).
    pub fn column_buffer(&self, slot: &str, column: &str) -> Option<(&wgpu::Buffer, u64)> {
        self.layout
            .column(slot, column)
            .map(|c| (&self.arenas[c.arena], c.base))
    }

    /// A column's arena buffer, the byte offset of its first element and its length in
    /// elements (one side), for copies into or out of it outside the stages.
    pub fn column_bytes_at(&self, slot: &str, column: &str) -> Option<(&wgpu::Buffer, u64, u64)> {
        self.layout
            .column(slot, column)
            .map(|c| (&self.arenas[c.arena], c.byte_offset(0, 0), c.len))
    }

    /// Arena kind of a column (for tests and reports).
    pub fn column_kind(&self, slot: &str, column: &str) -> Option<ArenaKind> {
        self.layout
            .column(slot, column)
            .map(|c| self.layout.arenas[c.arena].kind)
    }
}

#[cfg(test)]
mod tests {
    use super::next_chunk;

    #[test]
    fn chunks_grow_as_the_queue_drains() {
        assert_eq!(next_chunk(4, None, 1000, 4), 8);
        // Halving per bounce from 2^16: about 17 bounces left.
        let k = next_chunk(4, Some(1 << 20), 1 << 16, 4);
        assert!((17..=19).contains(&k), "{k}");
        // Barely draining: the longest chunk.
        assert_eq!(next_chunk(4, Some(1001), 1000, 4), super::MAX_CHUNK);
        // Never below the configured chunk.
        assert_eq!(next_chunk(4, Some(1 << 20), 1, 4), 4);
    }
}
