//! rayflow's pipeline framework: slots (SoA streams), the `Stage` trait, the stage graph
//! (validation, pruning, DOT) and the executors. It knows no concrete stage and no
//! renderer setting: kernels implement stages (and hold the renderer's configuration),
//! the root crate assembles graphs.

pub mod batch_cost;
pub mod cpu;
pub mod gpu;
pub mod graph;
pub mod scatter;
pub mod slot;
pub mod stage;
pub mod store;
pub mod timed_batches;

pub use cpu::{CpuExecutor, StageTimings};
pub use gpu::{
    AdapterPolicy, GpuContext, GpuError, GpuExecutor, GpuOptions, GpuResourceSet, WorkDistribution,
};
pub use graph::{BounceLoop, GraphSpec, Pruned, StageGraph};
pub use scatter::Scatter;
pub use slot::{
    col, uses, Capacity, ColumnDecl, Elem, ElemType, Sizes, SlotDecl, SlotKind, SlotUse,
};
pub use stage::{GpuKernel, Need, Stage};
pub use store::{CpuCtx, SlotStore};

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
    /// A stage the caller asked to remove (`GraphSpec::build`) that the graph lacks.
    #[error("unknown stage '{stage}' (this graph's stages: {})", known.join(", "))]
    UnknownStage { stage: String, known: Vec<String> },
    #[error("graph: {0}")]
    Graph(String),
    #[error("slot: {0}")]
    Slot(String),
    #[error("stage '{stage}': {msg}")]
    Kernel { stage: String, msg: String },
}
