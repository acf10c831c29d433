//! Adaptive path tracing: the tile scheduler and the convergence criteria (DESIGN §5).

pub mod convergence;
pub mod scheduler;

pub use convergence::{
    criterion_word, luminance, tile_error, Criterion, PixelSums, TileJob, TileStatsParams,
};
pub use scheduler::{
    layer_batches, pass_batches, tile_batches, tile_job, tmax_from_budget, Batch, Pass,
    SchedulerSettings, TileEnd, TileScheduler, TileState,
};

/// The GPU kernel of [`convergence::tile_error`] (both criteria; bindings and layout in its
/// header), for drivers that keep the film on the device.
pub const TILE_STATS_WGSL: &str = include_str!("convergence.wgsl");
