//! The hybrid renderer (the paper's complete method): the irradiance cache for the
//! indirect light of diffuse lobes, (adaptive) path tracing for everything else.
//!
//! 1. Build the cache from the camera's G-buffer (screen-space placement, cache passes
//!    until the G-buffer's misses fall below `cache.miss_fraction`): `render_cache`.
//! 2. Miss passes (`cache.render_miss_passes`, default 0): render one sample per pixel with
//!    the hybrid graph, logging where the lookup missed (points seen through mirrors, glass
//!    and glossy reflections, which the G-buffer never saw); thin them to one per few
//!    footprints and gather them as the next batch of records (batched insertion, neighbour
//!    clamping, lookup structure rebuilt), until misses fall below `cache.miss_fraction` of
//!    the lookups or that many passes ran: `kernels::cache_build::miss_passes`.
//! 3. The render (`render::render_resources`): the hybrid graph through whole passes or the
//!    adaptive tile scheduler, on the CPU or the GPU. Misses left continue as path-traced
//!    paths, so they cost samples, never energy; on the GPU the samples from
//!    `cache.path_from` on go to path tracing's own graph.
//!
//! A time budget (`--time T`) covers all three: the render gets what the cache left.

use std::time::Duration;

use anyhow::Result;
pub use rayflow_kernels::cache_build::miss_passes::MissPass;
use rayflow_kernels::config::Variant;
pub use rayflow_kernels::miss_log::thin_miss_points;
use rayflow_kernels::SceneResources;
use rayflow_scenes::SceneFeatures;

use crate::integrators;
use crate::render::{Budget, RenderOptions};
use crate::render_cache::{BuiltCache, CacheBuildOptions};

/// The cache build's options for a hybrid render: under a time budget, the build may take
/// `cache.budget_share` of it.
pub fn cache_options(variant: &Variant, opts: &RenderOptions) -> CacheBuildOptions {
    CacheBuildOptions {
        include_emitted: false,
        time_limit: match opts.budget {
            Budget::Seconds(s) => Some(Duration::from_secs_f64(
                s * variant.cache.budget_share as f64,
            )),
            Budget::Spp(_) => None,
        },
    }
}

/// Step 2 on the render's film and budget, with the hybrid graph of `integrators`.
pub(crate) fn miss_passes(
    res: SceneResources,
    features: &SceneFeatures,
    variant: &Variant,
    opts: &RenderOptions,
    built: &mut BuiltCache,
) -> Result<(SceneResources, Vec<MissPass>)> {
    let (w, h) = (opts.width, opts.height);
    let budget_seconds = match opts.budget {
        Budget::Seconds(s) => Some(s),
        Budget::Spp(_) => None,
    };
    let graph = |cache, log| integrators::build_hybrid_graph(features, variant, cache, Some(log));
    let passes = rayflow_kernels::cache_build::miss_passes::miss_passes(
        &res,
        features,
        variant,
        (w, h),
        crate::cpu_session::pool_size(variant, (w * h) as usize),
        budget_seconds,
        &graph,
        built,
    )?;
    Ok((res, passes))
}
