//! rayflow: hybrid irradiance-cache + adaptive path tracing as a staged SoA pipeline.
//! The facade re-exports the workspace crates and assembles integrators from kernels.
pub use rayflow_accel as accel;
pub use rayflow_gi as gi;
pub use rayflow_kernels as kernels;
pub use rayflow_kernels::config;
pub use rayflow_pipeline as pipeline;
pub use rayflow_pipeline::batch_cost;
pub use rayflow_scenes as scenes;
pub mod bench;
pub mod cli;
pub mod commands;
pub mod cpu_session;
pub mod film;
pub mod image_io;
pub mod integrators;
pub mod memory;
pub mod metrics;
pub mod parts;
pub mod plot;
pub mod reference;
pub mod render;
pub mod render_adaptive;
pub mod render_cache;
pub mod render_gpu;
pub mod session;
pub mod setup;
pub mod stress;
pub mod study;
