//! Global illumination data structures: the adaptive tile scheduler's tiles and the
//! irradiance cache. Rays are traced by kernels; this crate holds the algorithms and data.

pub mod adaptive;
pub mod cache;
pub mod tiles;
