//! The GPU ray-set tracer: closest or any hit for every ray of an [`accel::RaySet`], with
//! the accel contract the render stages call (accel.wgsl over the accel's GPU walk), under
//! a chosen accel, traversal scheme and work distribution, timed with timestamp queries.
//!
//! * `fused`: one kernel, walk and triangle tests (accel.wgsl's `accel_trace`).
//! * `split`: the walk stops after handing out up to `leaf_list` leaves per ray (saved walk
//!   state, leaf list), an intersect kernel tests them and lowers tmax, and rays with an
//!   unfinished walk go back to traverse. The loop runs on the GPU: one-thread flip kernels
//!   turn the queue counters into the next indirect dispatch; the CPU reads the traverse
//!   queue's length only every `rounds_per_sync` rounds. Rays go in chunks that bound the
//!   saved walks' memory.
//! * distributions (pipeline's [`Distribution`] and its generated entry points): one thread
//!   per ray, persistent threads with a static share per workgroup, persistent threads
//!   fetching batches from an atomic counter (Aila & Laine 2009).
//!
//! `gpu_seconds` is the summed GPU time of the tracing passes (timestamps at each pass;
//! the CPU waits between split submissions do not count), the best of `repetitions`.

use std::sync::Arc;
use std::time::Instant;

use rayflow_accel::{Hit, RaySet};
use rayflow_pipeline::gpu::arena::{entry_wgsl, Distribution};
use rayflow_pipeline::gpu::executor::{create_pipeline, create_pipeline_with};
use rayflow_pipeline::gpu::spirv::{create_pipeline_spirv, SpirvOptions};
use rayflow_pipeline::gpu::timestamps::Timestamps;
use rayflow_pipeline::gpu::{layout_entries, validate_wgsl, BindKind, GpuContext, GpuError};
use rayflow_pipeline::gpu::{wgpu, GpuResourceSet};
use rayflow_pipeline::WorkDistribution;

use crate::config::{Accel, TraversalScheme, Variant};

use super::{walk_stack_wgsl, SceneTables, StackMemory};
use crate::resources::SceneResources;

/// How the tracer runs.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceConfig {
    /// The accel whose GPU walk traces ([`crate::accels`]).
    pub accel: Accel,
    pub scheme: TraversalScheme,
    pub distribution: WorkDistribution,
    /// Leaves per ray per traverse pass (split), 1..=64.
    pub leaf_list: u32,
    pub workgroup_size: u32,
    /// Runs of each trace; `gpu_seconds` is the best.
    pub repetitions: u32,
    /// Shader modules without runtime bounds checks.
    pub trusted_shaders: bool,
    /// Workgroups of a persistent dispatch (0: 4096 * 64 / workgroup_size).
    pub persistent_groups: u32,
    /// Rays a persistent-atomic workgroup fetches at once (rounded up to the workgroup size).
    pub atomic_batch: u32,
    /// Split: traverse/intersect rounds submitted between two reads of the queue length.
    pub rounds_per_sync: u32,
    /// Untimed repetitions run first for this long (seconds), so that timings are taken at
    /// the clocks the GPU reaches under load.
    pub warmup_seconds: f64,
    /// Split: most rays per chunk (0: as many as the adapter's binding size allows).
    pub max_chunk: u32,
    /// The walk's stack in workgroup memory (not zero-initialised) instead of private
    /// memory (zero-initialised when the invocation starts, as WGSL initialises every
    /// `var`). Either way it holds as many entries as the tree is deep. Ignored (turned
    /// off) for a walk without a stack (the stackless BVH2).
    pub workgroup_stack: bool,
    /// The walk's private stack without WGSL's zero-fill at the start of each invocation:
    /// the module goes to the driver as SPIR-V with that initialiser removed
    /// (rayflow_pipeline's spirv.rs; needs `Features::PASSTHROUGH_SHADERS`). The walk writes
    /// every entry before it reads it. Ignored with `workgroup_stack` or without a stack.
    pub uninit_stack: bool,
}

impl Default for TraceConfig {
    fn default() -> Self {
        TraceConfig {
            accel: Accel::default(),
            scheme: TraversalScheme::Fused,
            distribution: WorkDistribution::Plain,
            leaf_list: 8,
            workgroup_size: 64,
            repetitions: 1,
            trusted_shaders: false,
            persistent_groups: 0,
            atomic_batch: 256,
            rounds_per_sync: 8,
            max_chunk: 0,
            workgroup_stack: false,
            uninit_stack: false,
            warmup_seconds: 0.0,
        }
    }
}

impl TraceConfig {
    /// Accel, scheme, distribution and leaf list from a variant.
    pub fn from_variant(v: &Variant) -> Result<TraceConfig, String> {
        v.accel.gpu_walk()?;
        Ok(TraceConfig {
            accel: v.accel,
            scheme: v.traversal.scheme,
            distribution: v.traversal.distribution,
            leaf_list: v.traversal.leaf_list,
            ..TraceConfig::default()
        })
    }

    /// "accel/scheme/distribution" (with K for split).
    pub fn label(&self) -> String {
        let scheme = match self.scheme {
            TraversalScheme::Fused => "fused".to_string(),
            TraversalScheme::Split => format!("split(K={})", self.leaf_list),
        };
        let dist = match self.distribution {
            WorkDistribution::Plain => "plain",
            WorkDistribution::PersistentStatic => "persistent-static",
            WorkDistribution::PersistentAtomic => "persistent-atomic",
        };
        let stack = if self.workgroup_stack {
            "/wg-stack"
        } else if self.uninit_stack {
            "/uninit-stack"
        } else {
            ""
        };
        let wg = if self.workgroup_size == TraceConfig::default().workgroup_size {
            String::new()
        } else {
            format!("/wg{}", self.workgroup_size)
        };
        let checks = if self.trusted_shaders {
            "/unchecked"
        } else {
            ""
        };
        format!("{}/{scheme}/{dist}{stack}{wg}{checks}", self.accel.name())
    }

    fn groups(&self) -> u32 {
        if self.persistent_groups > 0 {
            self.persistent_groups
        } else {
            (4096 * 64 / self.workgroup_size).max(1)
        }
    }

    fn check(&self) -> Result<(), GpuError> {
        let bad = |m: String| Err(GpuError::Other(format!("trace config: {m}")));
        if !(1..=64).contains(&self.leaf_list) {
            return bad(format!(
                "leaf_list {} is out of range 1..=64",
                self.leaf_list
            ));
        }
        if !self.workgroup_size.is_power_of_two() || !(8..=1024).contains(&self.workgroup_size) {
            return bad(format!(
                "workgroup_size {} is not a power of two in 8..=1024",
                self.workgroup_size
            ));
        }
        if self.repetitions == 0 || self.rounds_per_sync == 0 {
            return bad("repetitions and rounds_per_sync must be at least 1".into());
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RayQuery {
    /// Closest hit, ties to the smallest prim.
    Closest,
    /// Any hit in [tmin, tmax] (shadow rays).
    Any,
}

#[derive(Clone, Debug)]
pub struct TraceOutput {
    /// Closest hits (RayQuery::Closest), else empty.
    pub hits: Vec<Hit>,
    /// Occlusion (RayQuery::Any), else empty.
    pub occluded: Vec<bool>,
    /// GPU time of the best repetition (timestamps; the wall time where there are none).
    pub gpu_seconds: f64,
    /// Wall time of the best repetition, submit to results on the GPU.
    pub wall_seconds: f64,
    /// Bytes of the accel layout on the GPU.
    pub accel_bytes: u64,
    /// Split: traverse/intersect rounds of the last repetition (summed over chunks).
    pub rounds: u32,
    /// Whether `gpu_seconds` came from timestamps.
    pub timestamps: bool,
}

impl TraceOutput {
    /// Rays per second from `gpu_seconds`, in millions.
    pub fn mrays_per_s(&self, rays: usize) -> f64 {
        rays as f64 / self.gpu_seconds.max(1e-12) * 1e-6
    }
}

/// raytrace.wgsl's `TraceParams` uniform.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TraceParams {
    /// First ray of the chunk (split) and its length; fused: 0 and all rays.
    pub ray_base: u32,
    pub ray_count: u32,
    /// Queue capacity per side (= chunk length).
    pub chunk: u32,
    pub _pad: u32,
}

/// The tracer's WGSL module (imports the accel contract from [`super::library_for`]).
pub const WGSL: &str = include_str!("raytrace.wgsl");

// Counter words (raytrace.wgsl's C_*); word 7 is the dummy statistics word.
const C_TRAV_IN: usize = 0;
const C_WORK: u32 = 4;
const COUNTER_WORDS: u64 = 8;

struct Kernels {
    fused: Option<wgpu::ComputePipeline>,
    trav: Option<wgpu::ComputePipeline>,
    isect: Option<wgpu::ComputePipeline>,
}

pub struct GpuTracer {
    ctx: Arc<GpuContext>,
    cfg: TraceConfig,
    res: GpuResourceSet,
    accel_bytes: u64,
    walk_size: u32,
    /// The walk_stack module the kernels compose (sized to the tree's depth).
    walk_stack: String,
    layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    flip_layout: wgpu::BindGroupLayout,
    flip_to_isect: wgpu::ComputePipeline,
    flip_to_trav: wgpu::ComputePipeline,
    kernels: std::collections::HashMap<RayQuery, Kernels>,
}

fn distribution(cfg: &TraceConfig) -> Distribution {
    match cfg.distribution {
        WorkDistribution::Plain => Distribution::Plain,
        WorkDistribution::PersistentStatic => Distribution::PersistentStatic,
        WorkDistribution::PersistentAtomic => Distribution::PersistentAtomic {
            counter: C_WORK,
            batch: cfg
                .atomic_batch
                .max(cfg.workgroup_size)
                .next_multiple_of(cfg.workgroup_size),
        },
    }
}

/// The flip kernels: after traverse, the intersect list's dispatch; after intersect, the
/// next traverse queue (out side becomes in side) and its dispatch. Both zero the
/// persistent-atomic work counter.
fn flip_wgsl(wg: u32, max_groups: u32) -> String {
    format!(
        r#"// raytrace flips (generated by kernels/src/gpu/raytrace.rs)
@group(0) @binding(0) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(1) var<storage, read_write> indirect: array<u32>;
fn groups(n: u32) -> u32 {{ return min((n + {wm1}u) / {wg}u, {max_groups}u); }}
@compute @workgroup_size(1)
fn to_isect() {{
    indirect[3] = groups(atomicLoad(&counters[2]));
    indirect[4] = 1u;
    indirect[5] = 1u;
    atomicStore(&counters[4], 0u);
}}
@compute @workgroup_size(1)
fn to_trav() {{
    let n = atomicLoad(&counters[1]);
    atomicStore(&counters[0], n);
    atomicStore(&counters[1], 0u);
    atomicStore(&counters[2], 0u);
    atomicStore(&counters[3], 1u - atomicLoad(&counters[3]));
    atomicStore(&counters[4], 0u);
    indirect[0] = groups(n);
    indirect[1] = 1u;
    indirect[2] = 1u;
}}
"#,
        wm1 = wg - 1
    )
}

/// A `u32` constant of a validated module (naga folds `1u + BVH_MAX_DEPTH`).
fn module_const(m: &wgpu::naga::Module, name: &str) -> Option<u32> {
    use wgpu::naga;
    m.constants.iter().find_map(|(_, c)| {
        if c.name.as_deref() != Some(name) {
            return None;
        }
        match m.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::U32(v)) => Some(v),
            _ => None,
        }
    })
}

/// Tracing kernels leave workgroup memory uninitialised: they write every workgroup word
/// (the stack, the entry point's counters) before reading it; with `uninit_stack`, the
/// private stack too (the walk_stack module's `walk_stack_mem`).
fn tracing_pipeline(
    ctx: &GpuContext,
    label: &str,
    source: &str,
    layout: &wgpu::PipelineLayout,
    trusted: bool,
    uninit_stack: bool,
) -> Result<wgpu::ComputePipeline, GpuError> {
    if uninit_stack {
        return create_pipeline_spirv(
            ctx,
            label,
            source,
            "rayflow_main",
            layout,
            &SpirvOptions {
                trusted,
                zero_initialize_workgroup_memory: false,
                uninitialised: &[super::WALK_STACK_VAR],
            },
        );
    }
    create_pipeline_with(ctx, label, source, "rayflow_main", layout, trusted, false)
}

impl GpuTracer {
    /// Upload `res`'s scene for `cfg.accel`'s walk and compile the flip kernels; the tracing
    /// kernels are compiled on the first trace of each query.
    pub fn new(
        ctx: Arc<GpuContext>,
        res: &SceneResources,
        cfg: TraceConfig,
    ) -> Result<GpuTracer, GpuError> {
        cfg.check()?;
        let mut cfg = cfg;
        let tables = SceneTables::build_with(res, cfg.accel).map_err(GpuError::Other)?;
        let tables_walk = tables.walk;
        cfg.workgroup_stack &= tables.walk.max_stack > 0;
        cfg.uninit_stack &= tables.walk.max_stack > 0 && !cfg.workgroup_stack;
        if tables.two_level_layout.is_some() {
            // Its kernels walk a flat accel; the two-level walk is the render stages' only.
            return Err(GpuError::Other(format!(
                "scene '{}' has instances: the GPU ray tracer walks a flat accel only \
                 (render it with --backend gpu, or place the meshes without [[instance]])",
                res.scene.name
            )));
        }
        let accel_bytes = tables.accel_bytes();
        let memory = if cfg.workgroup_stack {
            let bytes = tables.walk_stack as u64 * cfg.workgroup_size as u64 * 8;
            let max = ctx.limits.max_compute_workgroup_storage_size as u64;
            // The generated entry point's own workgroup words take under 64 bytes.
            if bytes + 64 > max {
                return Err(GpuError::Other(format!(
                    "trace config: a workgroup stack of {} entries x {} lanes needs {bytes} bytes, more than the adapter's max_compute_workgroup_storage_size of {max}",
                    tables.walk_stack, cfg.workgroup_size
                )));
            }
            StackMemory::Workgroup {
                lanes: cfg.workgroup_size,
            }
        } else {
            StackMemory::Private
        };
        let walk_stack = walk_stack_wgsl(tables.walk_stack, memory);
        let set = tables.upload(&ctx)?;
        let needed = set.storage_buffers + 6;
        let max = ctx.limits.max_storage_buffers_per_shader_stage;
        if needed > max {
            return Err(GpuError::TooManyBindings {
                stage: "raytrace".into(),
                needed,
                max,
            });
        }
        use BindKind::*;
        let layout = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("raytrace"),
                entries: &layout_entries(&[
                    StorageRead,
                    StorageReadWrite,
                    StorageReadWrite,
                    Uniform,
                    StorageReadWrite,
                    StorageReadWrite,
                    StorageReadWrite,
                ]),
            });
        let pipeline_layout = ctx
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("raytrace"),
                bind_group_layouts: &[Some(&layout), Some(&set.layout)],
                immediate_size: 0,
            });
        let flip_layout = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("raytrace flips"),
                entries: &layout_entries(&[StorageReadWrite, StorageReadWrite]),
            });
        let flip_pl = ctx
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("raytrace flips"),
                bind_group_layouts: &[Some(&flip_layout)],
                immediate_size: 0,
            });
        let max_groups = match cfg.distribution {
            WorkDistribution::Plain => ctx.limits.max_compute_workgroups_per_dimension,
            _ => cfg.groups(),
        };
        let flip_src = flip_wgsl(cfg.workgroup_size, max_groups);
        let flip_to_isect = create_pipeline(
            &ctx,
            "raytrace flip",
            &flip_src,
            "to_isect",
            &flip_pl,
            false,
        )?;
        let flip_to_trav =
            create_pipeline(&ctx, "raytrace flip", &flip_src, "to_trav", &flip_pl, false)?;
        let mut t = GpuTracer {
            ctx,
            cfg,
            res: set,
            accel_bytes,
            walk_size: 0,
            walk_stack,
            layout,
            pipeline_layout,
            flip_layout,
            flip_to_isect,
            flip_to_trav,
            kernels: Default::default(),
        };
        // The walk's saved size, from the WGSL itself.
        let probe = t.source(RayQuery::Closest, "fused_one")?;
        let module = validate_wgsl(&probe).map_err(|msg| GpuError::Shader {
            stage: "raytrace".into(),
            msg,
        })?;
        t.walk_size = module_const(&module, "WALK_SIZE").ok_or_else(|| {
            GpuError::Other(format!(
                "walk module {}.wgsl declares no WALK_SIZE",
                tables_walk.module
            ))
        })?;
        Ok(t)
    }

    pub fn config(&self) -> &TraceConfig {
        &self.cfg
    }

    pub fn accel_bytes(&self) -> u64 {
        self.accel_bytes
    }

    fn source(
        &self,
        q: RayQuery,
        entry: &str,
    ) -> Result<rayflow_pipeline::gpu::Composed, GpuError> {
        let mut lib = self.res.library.clone();
        lib.add("raytrace", WGSL);
        lib.add("walk_stack", self.walk_stack.clone());
        let header = format!(
            "// raytrace {label}, {q:?} (generated by kernels/src/gpu/raytrace.rs)\n\
             const ANY_HIT: bool = {any};\nconst LEAF_K: u32 = {k}u;\n\
             const NUM_STATS: u32 = 1u;\nconst STATS_BASE: u32 = 7u;\n\
             var<workgroup> wg_stats: array<atomic<u32>, NUM_STATS>;\n// #import raytrace\n",
            label = self.cfg.label(),
            any = q == RayQuery::Any,
            k = self.cfg.leaf_list,
        );
        let domain = match entry {
            "fused_one" => "rays",
            "trav_one" => "trav",
            _ => "isect",
        };
        let mut entry_text = entry_wgsl(
            entry,
            domain,
            self.cfg.workgroup_size,
            &[],
            distribution(&self.cfg),
        );
        if self.cfg.workgroup_stack {
            // The workgroup stack's lane: set first thing in the generated entry point.
            let open = entry_text
                .find(") {\n")
                .ok_or_else(|| GpuError::Other("generated entry point has no body".into()))?;
            entry_text.insert_str(open + 4, "    walk_lane = lid;\n");
        }
        let text = header + &entry_text;
        lib.compose_source("raytrace kernel", &text, &[])
            .map_err(|msg| GpuError::Shader {
                stage: "raytrace".into(),
                msg,
            })
    }

    fn pipeline(&self, q: RayQuery, entry: &str) -> Result<wgpu::ComputePipeline, GpuError> {
        let src = self.source(q, entry)?;
        validate_wgsl(&src).map_err(|msg| GpuError::Shader {
            stage: format!("raytrace {entry}"),
            msg,
        })?;
        tracing_pipeline(
            &self.ctx,
            &format!("raytrace {entry}"),
            &src.source,
            &self.pipeline_layout,
            self.cfg.trusted_shaders,
            self.cfg.uninit_stack,
        )
    }

    fn ensure_kernels(&mut self, q: RayQuery) -> Result<(), GpuError> {
        if self.kernels.contains_key(&q) {
            return Ok(());
        }
        let k = match self.cfg.scheme {
            TraversalScheme::Fused => Kernels {
                fused: Some(self.pipeline(q, "fused_one")?),
                trav: None,
                isect: None,
            },
            TraversalScheme::Split => Kernels {
                fused: None,
                trav: Some(self.pipeline(q, "trav_one")?),
                isect: Some(self.pipeline(q, "isect_one")?),
            },
        };
        self.kernels.insert(q, k);
        Ok(())
    }

    fn direct_groups(&self, n: u32) -> u32 {
        match self.cfg.distribution {
            WorkDistribution::Plain => n
                .div_ceil(self.cfg.workgroup_size)
                .clamp(1, self.ctx.limits.max_compute_workgroups_per_dimension),
            _ => self.cfg.groups(),
        }
    }

    /// Rays of one split chunk: the saved walks fit one binding (and ids 24 bits).
    fn chunk_len(&self, n: usize) -> usize {
        let per_ray = self.walk_size as u64 * 8;
        let binding = self.ctx.limits.max_storage_buffer_binding_size.min(1 << 30);
        let by_walks = (binding / per_ray.max(1)) as usize;
        let by_leaves = (binding / (self.cfg.leaf_list as u64 * 8)) as usize;
        let cap = if self.cfg.max_chunk > 0 {
            self.cfg.max_chunk as usize
        } else {
            usize::MAX
        };
        n.min(by_walks).min(by_leaves).min(1 << 24).min(cap).max(1)
    }

    /// Trace every ray of `rays`.
    pub fn trace(&mut self, rays: &RaySet, q: RayQuery) -> Result<TraceOutput, GpuError> {
        self.ensure_kernels(q)?;
        let n = rays.len();
        let mut out = TraceOutput {
            hits: Vec::new(),
            occluded: Vec::new(),
            gpu_seconds: 0.0,
            wall_seconds: 0.0,
            accel_bytes: self.accel_bytes,
            rounds: 0,
            timestamps: self.ctx.has_timestamps(),
        };
        if n == 0 {
            return Ok(out);
        }
        let ctx = self.ctx.clone();
        use wgpu::BufferUsages as U;
        let ray_buf = ctx.buffer_init(
            "trace rays",
            bytemuck::cast_slice(rays.as_vec4s()),
            U::STORAGE,
        )?;
        let hit_buf = ctx.buffer("trace hits", n as u64 * 16, U::STORAGE | U::COPY_SRC)?;
        let counters = ctx.buffer(
            "trace counters",
            COUNTER_WORDS * 4,
            U::STORAGE | U::COPY_SRC | U::COPY_DST,
        )?;
        let split = self.cfg.scheme == TraversalScheme::Split;
        let chunk = if split { self.chunk_len(n) } else { n };
        let k = self.cfg.leaf_list as u64;
        let (walk_bytes, leaf_bytes, queue_bytes) = if split {
            (
                chunk as u64 * self.walk_size as u64 * 8,
                chunk as u64 * k * 8,
                chunk as u64 * 3 * 4,
            )
        } else {
            (16, 16, 16)
        };
        let walks = ctx.buffer("trace walks", walk_bytes, U::STORAGE)?;
        let leaves = ctx.buffer("trace leaf lists", leaf_bytes, U::STORAGE)?;
        let queues = ctx.buffer("trace queues", queue_bytes, U::STORAGE | U::COPY_DST)?;
        let indirect = ctx.buffer(
            "trace indirect",
            6 * 4,
            U::STORAGE | U::INDIRECT | U::COPY_DST,
        )?;
        let params = ctx.buffer("trace params", 16, U::UNIFORM | U::COPY_DST)?;
        fn bind(b: &wgpu::Buffer, i: u32) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding: i,
                resource: b.as_entire_binding(),
            }
        }
        let bg = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("raytrace"),
            layout: &self.layout,
            entries: &[
                bind(&ray_buf, 0),
                bind(&hit_buf, 1),
                bind(&counters, 2),
                bind(&params, 3),
                bind(&walks, 4),
                bind(&leaves, 5),
                bind(&queues, 6),
            ],
        });
        let flip_bg = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("raytrace flips"),
            layout: &self.flip_layout,
            entries: &[bind(&counters, 0), bind(&indirect, 1)],
        });
        let mut ts = Timestamps::new(&ctx, 2)?;
        let kernels = &self.kernels[&q];
        let mut best: Option<(f64, f64)> = None;
        // Untimed repetitions until the warm-up time has passed (the GPU's clocks ramp up
        // under load; a trace of a few ms otherwise runs at idle clocks), then the timed ones.
        let warm_start = Instant::now();
        let mut timed = 0;
        while timed < self.cfg.repetitions {
            let warming = warm_start.elapsed().as_secs_f64() < self.cfg.warmup_seconds;
            let wall = Instant::now();
            let mut gpu = 0.0;
            let mut rounds = 0;
            // One submission: `encode` fills one timed compute pass.
            let submit = |ts: &mut Option<Timestamps>,
                          encode: &mut dyn FnMut(&mut wgpu::ComputePass<'_>)|
             -> Result<f64, GpuError> {
                let mut enc = ctx
                    .device
                    .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("raytrace"),
                    });
                {
                    let tw = ts.as_mut().and_then(|t| t.pass_writes("raytrace"));
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some("raytrace"),
                        timestamp_writes: tw,
                    });
                    encode(&mut pass);
                }
                if let Some(t) = ts.as_ref() {
                    t.resolve(&mut enc);
                }
                let t0 = Instant::now();
                ctx.queue.submit([enc.finish()]);
                ctx.wait()?;
                let wall = t0.elapsed().as_secs_f64();
                Ok(match ts.as_mut() {
                    Some(t) => t.collect(&ctx)?.iter().map(|(_, s)| s).sum(),
                    None => wall,
                })
            };
            if !split {
                let p = TraceParams {
                    ray_base: 0,
                    ray_count: n as u32,
                    chunk: n as u32,
                    _pad: 0,
                };
                ctx.queue.write_buffer(&params, 0, bytemuck::bytes_of(&p));
                ctx.queue
                    .write_buffer(&counters, 0, &[0u8; COUNTER_WORDS as usize * 4]);
                let groups = self.direct_groups(n as u32);
                let fused = kernels.fused.as_ref().expect("fused kernel");
                gpu += submit(&mut ts, &mut |pass| {
                    pass.set_pipeline(fused);
                    pass.set_bind_group(0, &bg, &[]);
                    pass.set_bind_group(1, &self.res.bind_group, &[]);
                    pass.dispatch_workgroups(groups, 1, 1);
                })?;
            } else {
                let trav = kernels.trav.as_ref().expect("traverse kernel");
                let isect = kernels.isect.as_ref().expect("intersect kernel");
                for base in (0..n).step_by(chunk) {
                    let len = chunk.min(n - base);
                    let p = TraceParams {
                        ray_base: base as u32,
                        ray_count: len as u32,
                        chunk: chunk as u32,
                        _pad: 0,
                    };
                    ctx.queue.write_buffer(&params, 0, bytemuck::bytes_of(&p));
                    let mut c = [0u32; COUNTER_WORDS as usize];
                    c[C_TRAV_IN] = len as u32;
                    ctx.queue
                        .write_buffer(&counters, 0, bytemuck::cast_slice(&c));
                    let items: Vec<u32> = (0..len as u32).map(|i| i | 0x8000_0000).collect();
                    ctx.queue
                        .write_buffer(&queues, 0, bytemuck::cast_slice(&items));
                    let g = self.direct_groups(len as u32);
                    ctx.queue
                        .write_buffer(&indirect, 0, bytemuck::cast_slice(&[g, 1, 1, 0, 1, 1]));
                    loop {
                        let per = self.cfg.rounds_per_sync;
                        gpu += submit(&mut ts, &mut |pass| {
                            for _ in 0..per {
                                pass.set_pipeline(trav);
                                pass.set_bind_group(0, &bg, &[]);
                                pass.set_bind_group(1, &self.res.bind_group, &[]);
                                pass.dispatch_workgroups_indirect(&indirect, 0);
                                pass.set_pipeline(&self.flip_to_isect);
                                pass.set_bind_group(0, &flip_bg, &[]);
                                pass.dispatch_workgroups(1, 1, 1);
                                pass.set_pipeline(isect);
                                pass.set_bind_group(0, &bg, &[]);
                                pass.set_bind_group(1, &self.res.bind_group, &[]);
                                pass.dispatch_workgroups_indirect(&indirect, 12);
                                pass.set_pipeline(&self.flip_to_trav);
                                pass.set_bind_group(0, &flip_bg, &[]);
                                pass.dispatch_workgroups(1, 1, 1);
                            }
                        })?;
                        rounds += per;
                        let left = ctx.read_buffer(&counters, 0, 4)?;
                        if u32::from_le_bytes([left[0], left[1], left[2], left[3]]) == 0 {
                            break;
                        }
                    }
                }
            }
            let wall = wall.elapsed().as_secs_f64();
            if warming {
                continue;
            }
            timed += 1;
            out.rounds = rounds;
            if best.is_none_or(|(g, _)| gpu < g) {
                best = Some((gpu, wall));
            }
        }
        let (gpu, wall) = best.expect("at least one repetition");
        out.gpu_seconds = gpu;
        out.wall_seconds = wall;
        let raw: Vec<[u32; 4]> =
            bytemuck::pod_collect_to_vec(&ctx.read_buffer(&hit_buf, 0, n as u64 * 16)?);
        match q {
            RayQuery::Closest => {
                out.hits = raw
                    .iter()
                    .map(|w| Hit {
                        t: f32::from_bits(w[0]),
                        prim: w[1],
                        u: f32::from_bits(w[2]),
                        v: f32::from_bits(w[3]),
                    })
                    .collect()
            }
            RayQuery::Any => out.occluded = raw.iter().map(|w| w[1] != Hit::MISS_PRIM).collect(),
        }
        Ok(out)
    }
}

/// WALK_SIZE (vec2 words of a saved walk) of the accel layout a resource set's library
/// composes, read from the validated WGSL: the split scheme of the render graph sizes its
/// `walks` slot with it.
pub fn walk_size(set: &GpuResourceSet) -> Result<u32, GpuError> {
    let src = set
        .library
        .compose_source(
            "walk size probe",
            &format!("// #import {}\n// #import accel\n", set.prelude),
            &[],
        )
        .map_err(|msg| GpuError::Shader {
            stage: "walk size probe".into(),
            msg,
        })?;
    let module = validate_wgsl(&src).map_err(|msg| GpuError::Shader {
        stage: "walk size probe".into(),
        msg,
    })?;
    module_const(&module, "WALK_SIZE")
        .ok_or_else(|| GpuError::Other("the accel layout module declares no WALK_SIZE".into()))
}
