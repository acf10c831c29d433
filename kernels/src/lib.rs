//! The stages of rayflow's pipelines: raygen, traverse, intersect, shadow, shade, material,
//! store (and, later, cache_lookup). Each module holds a stage's CPU kernel; its WGSL twin
//! lives beside it.

pub mod accels;
pub mod bsdf;
pub mod cache_build;
pub mod cache_lookup;
pub mod camera;
pub mod config;
pub mod cutout;
pub mod environment;
pub mod frame;
pub mod gather;
pub mod gbuffer;
pub mod gpu;
pub mod hybrid;
pub mod intersect;
pub mod light_bvh;
pub mod lights;
pub mod lookups;
pub mod material;
pub mod miss_log;
pub mod motion;
pub mod raygen;
pub mod resources;
pub mod sampler;
pub mod scheme;
pub mod shade;
pub mod shadow;
pub mod slots;
pub mod store;
pub mod surface;
pub mod texture;
pub mod traverse;

pub use resources::{KernelSettings, SceneResources};
