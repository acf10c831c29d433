//! The `Stage` trait: what a pipeline stage declares and how it runs.

use rayflow_scenes::SceneFeatures;

use crate::slot::SlotUse;
use crate::store::CpuCtx;
use crate::PipelineError;

/// Whether a scene needs a stage, and why not when it doesn't.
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
/// (the stage's specialisation: shadow rays per point, MIS on or off, ...). `persistent`
/// says the items are long and uneven (ray tracing), so the executor runs the kernel with
/// the persistent-thread distribution its options ask for; other kernels run one thread
/// per item.
#[derive(Clone, Debug)]
pub struct GpuKernel {
    pub module: &'static str,
    pub entry: &'static str,
    pub workgroup_size: u32,
    pub domain: &'static str,
    pub flags: Vec<&'static str>,
    pub consts: Vec<(&'static str, String)>,
    pub persistent: bool,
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
            persistent: false,
        }
    }

    /// Long, uneven items (ray tracing): the kernel may run with persistent threads
    /// ([`GpuOptions::distribution`](crate::gpu::GpuOptions)).
    pub fn persistent(mut self) -> GpuKernel {
        self.persistent = true;
        self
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
    /// Columns read. A stage in the bounce loop may read a column written later in the loop
    /// (carried round the back edge); elsewhere every read needs an upstream writer.
    fn reads(&self) -> Vec<SlotUse>;
    fn writes(&self) -> Vec<SlotUse>;
    /// Pruning: does this scene need the stage? (What the renderer's settings decide, the
    /// stage was told when it was made.)
    fn needed(&self, features: &SceneFeatures) -> Need;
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
