//! The GPU executor (wgpu): context and adapter selection, slot arenas generated from the
//! slot declarations, a small WGSL composer, timestamp queries, SPIR-V from naga for kernels
//! that leave a variable uninitialised, the executor that runs a stage graph with the
//! bounce loop on the GPU, and the compute passes outside a graph that are declared by
//! their WGSL ([`pass`]). Generic over the resources type: the
//! caller provides bind group 1 ([`GpuResourceSet`]).

pub mod arena;
pub mod clock_warmup;
pub mod compose;
pub mod context;
pub mod error;
pub mod executor;
pub mod pass;
pub mod probe;
pub mod spirv;
pub mod timestamps;

pub use arena::{ArenaKind, ArenaLayout};
pub use bytemuck;
pub use clock_warmup::{ClockWarmupReport, WarmClocks};
pub use compose::{validate_wgsl, Composed, ShaderLibrary};
pub use context::{AdapterOffer, AdapterPolicy, ContextOptions, GpuContext};
pub use error::GpuError;
pub use executor::{
    compose_graph, compose_stage, encode_dispatch, layout_entries, BindKind, GpuExecutor,
    GpuOptions, GpuResourceSet, WorkDistribution,
};
pub use pass::{ComputePass, PassBinding, PassOptions};
pub use probe::{run_probe, Probe};
pub use wgpu;
