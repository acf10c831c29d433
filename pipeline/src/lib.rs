//! rayflow's pipeline framework: slots (SoA streams), the `Stage` trait, the stage graph
//! (validation, pruning, DOT), variant configuration and the executors. It knows no
//! concrete stage: kernels implement stages, the root crate assembles graphs.

pub mod cpu;
pub mod gpu;
pub mod graph;
pub mod scatter;
pub mod slot;
pub mod stage;
pub mod store;
pub mod variant;

pub use cpu::{CpuExecutor, StageTimings};
pub use gpu::{AdapterPolicy, GpuContext, GpuError, GpuExecutor, GpuOptions, GpuResourceSet};
pub use graph::{BounceLoop, GraphSpec, Pruned, StageGraph};
pub use scatter::Scatter;
pub use slot::{
    col, uses, Capacity, ColumnDecl, Elem, ElemType, Sizes, SlotDecl, SlotKind, SlotUse,
};
pub use stage::{GpuKernel, Need, Stage};
pub use store::{CpuCtx, SlotStore};
pub use variant::{
    AdaptiveSettings, Backend, ConvergenceCriterion, SamplerKind, TraversalLayout, TraversalScheme,
    Variant, WorkDistribution,
};

#[derive(thiserror::Error, Debug)]
pub enum PipelineError {
    #[error("stage '{stage}', slot {slot}: {msg}")]
    Validation {
        stage: String,
        slot: String,
        msg: String,
    },
    #[error("stage '{stage}' tried to {access} {slot}, which it does not declare")]
    Undeclared {
        stage: String,
        access: String,
        slot: String,
    },
    #[error("{file}: {}{msg}", if key.is_empty() { String::new() } else { format!("key '{key}': ") })]
    Variant {
        file: String,
        key: String,
        msg: String,
    },
    #[error("graph: {0}")]
    Graph(String),
    #[error("slot: {0}")]
    Slot(String),
    #[error("stage '{stage}': {msg}")]
    Kernel { stage: String, msg: String },
}
