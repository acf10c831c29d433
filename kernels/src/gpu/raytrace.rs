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
//!
//! The kernels (the tracing entry points over raytrace.wgsl, the flips of
//! raytrace_flip.wgsl) are the framework's compute passes ([`ComputePass`]): their group 0
//! is laid out from the bindings their WGSL declares and bound by those names, as the
//! render's kernels outside the stage graph are. Each submission records them into one
//! compute pass of its own, so that one pair of timestamps spans a split scheme's rounds.

use std::sync::Arc;
use std::time::Instant;

use rayflow_accel::{Hit, RaySet};
use rayflow_pipeline::gpu::arena::{entry_wgsl, Distribution};
use rayflow_pipeline::gpu::timestamps::Timestamps;
use rayflow_pipeline::gpu::{validate_wgsl, ComputePass, GpuContext, GpuError, PassOptions};
use rayflow_pipeline::gpu::{wgpu, GpuResourceSet, ShaderLibrary};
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
/// The split scheme's flip kernels.
pub const FLIP_WGSL: &str = include_str!("raytrace_flip.wgsl");

// Counter words (raytrace.wgsl's C_*); word 7 is the dummy statistics word.
const C_TRAV_IN: usize = 0;
const C_WORK: u32 = 4;
const COUNTER_WORDS: u64 = 8;

/// The tracing kernels of one query, compute passes of the framework over the tracer's
/// group 0 (raytrace.wgsl's bindings) and the scene's group 1.
struct Kernels {
    fused: Option<ComputePass>,
    trav: Option<ComputePass>,
    isect: Option<ComputePass>,
}

pub struct GpuTracer {
    ctx: Arc<GpuContext>,
    cfg: TraceConfig,
    res: GpuResourceSet,
    accel_bytes: u64,
    walk_size: u32,
    /// The walk_stack module the kernels compose (sized to the tree's depth).
    walk_stack: String,
    /// The flip kernels (raytrace_flip.wgsl) and their `shape` uniform.
    flip_to_isect: ComputePass,
    flip_to_trav: ComputePass,
    flip_shape: wgpu::Buffer,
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
        let max_groups = match cfg.distribution {
            WorkDistribution::Plain => ctx.limits.max_compute_workgroups_per_dimension,
            _ => cfg.groups(),
        };
        let shape = [cfg.workgroup_size, max_groups, 0, 0];
        let flip_shape = ctx.buffer_init(
            "raytrace flip shape",
            bytemuck::cast_slice(&shape),
            wgpu::BufferUsages::UNIFORM,
        )?;
        let flips = ShaderLibrary::new()
            .compose_source("raytrace_flip.wgsl", FLIP_WGSL, &[])
            .map_err(|msg| GpuError::Shader {
                stage: "raytrace flips".into(),
                msg,
            })?;
        let flip = |entry| ComputePass::new(ctx.clone(), "raytrace flip", &flips, entry, &[]);
        let (flip_to_isect, flip_to_trav) = (flip("to_isect")?, flip("to_trav")?);
        let mut t = GpuTracer {
            ctx,
            cfg,
            res: set,
            accel_bytes,
            walk_size: 0,
            walk_stack,
            flip_to_isect,
            flip_to_trav,
            flip_shape,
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

    /// A tracing kernel. It leaves workgroup memory uninitialised: it writes every
    /// workgroup word (the stack, the entry point's counters) before reading it; with
    /// `uninit_stack`, the private stack too (the walk_stack module's `walk_stack_mem`).
    fn pipeline(&self, q: RayQuery, entry: &str) -> Result<ComputePass, GpuError> {
        let src = self.source(q, entry)?;
        let uninitialised: &[&str] = match self.cfg.uninit_stack {
            true => &[super::WALK_STACK_VAR],
            false => &[],
        };
        let options = PassOptions {
            trusted: self.cfg.trusted_shaders,
            uninit_workgroup: true,
            uninitialised,
        };
        let label = format!("raytrace {entry}");
        let shared = [&self.res.layout];
        ComputePass::with_options(
            self.ctx.clone(),
            &label,
            &src,
            "rayflow_main",
            &shared,
            &options,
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
        let kernels = &self.kernels[&q];
        let buffers = [
            ("rays", &ray_buf),
            ("hits", &hit_buf),
            ("counters", &counters),
            ("params", &params),
            ("walks", &walks),
            ("leaf_lists", &leaves),
            ("queues", &queues),
        ];
        // Each kernel's group 0 over the same buffers.
        let bind = |k: &Option<ComputePass>| k.as_ref().map(|k| k.bind(&buffers)).transpose();
        let (bg_fused, bg_trav, bg_isect) = (
            bind(&kernels.fused)?,
            bind(&kernels.trav)?,
            bind(&kernels.isect)?,
        );
        let flip_buffers = [
            ("counters", &counters),
            ("indirect", &indirect),
            ("shape", &self.flip_shape),
        ];
        let flip_isect_bg = self.flip_to_isect.bind(&flip_buffers)?;
        let flip_trav_bg = self.flip_to_trav.bind(&flip_buffers)?;
        let scene = &self.res.bind_group;
        let mut ts = Timestamps::new(&ctx, 2)?;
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
                let bg = bg_fused.as_ref().expect("fused kernel's group");
                gpu += submit(&mut ts, &mut |pass| {
                    fused.set_on(pass, &[bg, scene]);
                    pass.dispatch_workgroups(groups, 1, 1);
                })?;
            } else {
                let trav = kernels.trav.as_ref().expect("traverse kernel");
                let isect = kernels.isect.as_ref().expect("intersect kernel");
                let trav_bg = bg_trav.as_ref().expect("traverse kernel's group");
                let isect_bg = bg_isect.as_ref().expect("intersect kernel's group");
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
                                trav.set_on(pass, &[trav_bg, scene]);
                                pass.dispatch_workgroups_indirect(&indirect, 0);
                                self.flip_to_isect.set_on(pass, &[&flip_isect_bg]);
                                pass.dispatch_workgroups(1, 1, 1);
                                isect.set_on(pass, &[isect_bg, scene]);
                                pass.dispatch_workgroups_indirect(&indirect, 12);
                                self.flip_to_trav.set_on(pass, &[&flip_trav_bg]);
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
