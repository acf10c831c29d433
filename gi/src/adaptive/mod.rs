//! Adaptive path tracing: the tile scheduler and the convergence criteria (DESIGN §5).

pub mod convergence;
pub mod scheduler;

pub use convergence::{luminance, tile_error, Criterion, PixelSums};
pub use scheduler::{tmax_from_budget, Pass, SchedulerSettings, TileEnd, TileScheduler, TileState};
