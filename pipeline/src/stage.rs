//! The `Stage` trait: what a pipeline stage declares and how it runs.

use rayflow_scenes::SceneFeatures;

use crate::slot::SlotUse;
use crate::store::CpuCtx;
use crate::variant::Variant;
use crate::PipelineError;

/// The eight stage kinds of the paper's renderer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum StageKind {
    Raygen,
    Traverse,
    Intersect,
    Shadow,
    Shade,
    Material,
    Store,
    CacheLookup,
}

impl StageKind {
    pub const ALL: [StageKind; 8] = [
        StageKind::Raygen,
        StageKind::Traverse,
        StageKind::Intersect,
        StageKind::Shadow,
        StageKind::Shade,
        StageKind::Material,
        StageKind::Store,
        StageKind::CacheLookup,
    ];

    pub fn name(self) -> &'static str {
        match self {
            StageKind::Raygen => "raygen",
            StageKind::Traverse => "traverse",
            StageKind::Intersect => "intersect",
            StageKind::Shadow => "shadow",
            StageKind::Shade => "shade",
            StageKind::Material => "material",
            StageKind::Store => "store",
            StageKind::CacheLookup => "cache_lookup",
        }
    }

    pub fn parse(s: &str) -> Option<StageKind> {
        StageKind::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// Whether a scene and variant need a stage, and why not when they don't.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Need {
    Yes,
    No(String),
}

/// A GPU kernel a stage provides: its WGSL entry point and workgroup size. The GPU
/// executor compiles it once and binds the stage's declared slots.
///
/// The module defines `fn ENTRY(i: u32)`, called once per item `i` of the `domain` queue
/// (a grid-stride loop over the queue's length, dispatched indirectly). `flags` switch
/// `// #if NAME` blocks of the module on; `consts` are prepended as `const NAME = VALUE;`
/// (the stage's specialisation: shadow rays per point, MIS on or off, ...).
#[derive(Clone, Debug)]
pub struct GpuKernel {
    pub module: &'static str,
    pub entry: &'static str,
    pub workgroup_size: u32,
    pub domain: &'static str,
    pub flags: Vec<&'static str>,
    pub consts: Vec<(&'static str, String)>,
}

impl GpuKernel {
    pub fn new(module: &'static str, entry: &'static str, domain: &'static str) -> GpuKernel {
        GpuKernel {
            module,
            entry,
            workgroup_size: 64,
            domain,
            flags: Vec::new(),
            consts: Vec::new(),
        }
    }

    pub fn workgroup(mut self, size: u32) -> GpuKernel {
        self.workgroup_size = size;
        self
    }

    /// Turn `// #if NAME` on when `on`; also defines `const NAME = on;`.
    pub fn flag(mut self, name: &'static str, on: bool) -> GpuKernel {
        if on {
            self.flags.push(name);
        }
        self.consts.push((name, on.to_string()));
        self
    }

    pub fn const_u32(mut self, name: &'static str, v: u32) -> GpuKernel {
        self.consts.push((name, format!("{v}u")));
        self
    }

    pub fn const_f32(mut self, name: &'static str, v: f32) -> GpuKernel {
        self.consts.push((name, format!("{v:?}f")));
        self
    }
}

/// One stage of the pipeline. `R` is the resources the kernels read besides slots (scene,
/// accel, lights, cache): the pipeline crate knows nothing concrete about them.
pub trait Stage<R>: Send + Sync {
    fn name(&self) -> &'static str;
    fn kind(&self) -> StageKind;
    /// Columns read. A stage in the bounce loop may read a column written later in the loop
    /// (carried round the back edge); elsewhere every read needs an upstream writer.
    fn reads(&self) -> Vec<SlotUse>;
    fn writes(&self) -> Vec<SlotUse>;
    /// Pruning: does this scene and variant need the stage?
    fn needed(&self, features: &SceneFeatures, variant: &Variant) -> Need;
    /// The specialisation this instance runs (e.g. "pinhole", "thin lens", "4 shadow rays").
    fn describe(&self) -> String {
        String::new()
    }
    /// The CPU kernel: the reference semantics.
    fn run_cpu(&self, ctx: &CpuCtx<'_, R>) -> Result<(), PipelineError>;
    /// The GPU kernel, where the stage has one.
    fn gpu_kernel(&self) -> Option<GpuKernel> {
        None
    }
}
