//! The irradiance-cache driver of a render: the variant's cache build on the render's target
//! (`kernels::cache_build`, the backend-neutral build over the CPU's or the GPU's passes),
//! the hybrid's miss passes after it, the instruments of `--cache-builds` and
//! `--lookup-cost`, and the records overlay of `--records`.
//!
//! The hybrid renderer (the paper's complete method) takes the irradiance cache for the
//! indirect light of diffuse lobes, (adaptive) path tracing for everything else:
//! 1. The cache from the camera's G-buffer (screen-space placement, cache passes until the
//!    G-buffer's misses fall below `cache.miss_fraction`).
//! 2. Miss passes (`cache.render_miss_passes`, default 0): one sample per pixel with the
//!    hybrid graph, logging where the lookup missed (points seen through mirrors, glass and
//!    glossy reflections, which the G-buffer never saw), thinned to one per few footprints
//!    and gathered as the next batch of records (batched insertion, neighbour clamping,
//!    lookup structure rebuilt), until misses fall below `cache.miss_fraction` of the
//!    lookups or that many passes ran (`kernels::cache_build::miss_passes`).
//! 3. The render (`render::render_resources`): the hybrid graph through whole passes or the
//!    adaptive tile scheduler, on the CPU or the GPU. Misses left continue as path-traced
//!    paths, so they cost samples, never energy; on the GPU the samples from
//!    `cache.path_from` on go to path tracing's own graph.
//!
//! A time budget (`--time T`) covers all three: the build may take `cache.budget_share` of
//! it, and the render gets what the cache left.

use std::time::Duration;

use anyhow::{Context, Result};
pub use rayflow_kernels::cache_build::cpu::{build_cache, cpu_misses};
pub use rayflow_kernels::cache_build::miss_passes::MissPass;
pub use rayflow_kernels::cache_build::{
    placement_params, BuiltCache, CacheBuildOptions, CachePasses,
};
use rayflow_kernels::config::{Integrator, Variant};
use rayflow_kernels::SceneResources;

use crate::image_io::RgbImage;
use crate::integrators;
use crate::render::{Budget, CacheOutcome, RenderOptions, Target};

/// The cache's passes on the GPU executor.
pub mod gpu {
    pub use rayflow_kernels::cache_build::gpu::{build_cache_gpu, GpuPasses, CACHE_STATS};
}

pub use crate::cpu_session::scene_resources;

/// The cache of a `direct+cache` or `hybrid` render over `res` on `target` (the GPU's
/// first device builds it): the G-buffer passes, then the hybrid's miss passes. Its
/// `seconds` are the build's and the miss passes' own, not the compilation of their
/// shaders (a render's time leaves out its pipeline set-up too). With `--lookup-cost`,
/// the lookup structures' costs go to stderr.
pub fn build_on(
    target: &Target,
    res: SceneResources,
    variant: &Variant,
    opts: &RenderOptions,
) -> Result<(SceneResources, CacheOutcome)> {
    let features = res.scene.features();
    let hybrid = variant.integrator == Integrator::Hybrid;
    let budget_seconds = match opts.budget {
        Budget::Seconds(s) => Some(s),
        Budget::Spp(_) => None,
    };
    let build_opts = match hybrid {
        true => CacheBuildOptions {
            include_emitted: false,
            time_limit: budget_seconds
                .map(|s| Duration::from_secs_f64(s * variant.cache.budget_share as f64)),
        },
        false => CacheBuildOptions::default(),
    };
    let lookup_cost = crate::setup::current().lookup_cost;
    let (mut built, costs) = match target {
        Target::Cpu => {
            let built = build_cache(&res, &features, variant, &build_opts)?;
            let costs = lookup_cost.then(|| crate::study::lookup_cost::cpu(&built));
            (built, costs)
        }
        Target::Gpu { ctxs, options } => {
            let ctx = ctxs.first().context("a GPU render over no devices")?;
            crate::render_gpu::warm_clocks_before_timing(ctx)?;
            let builds = crate::setup::current().cache_builds.max(1);
            let building = "building the irradiance cache on the GPU";
            let mut passes = gpu::GpuPasses::new(ctx.clone(), &res, variant, &build_opts, options)
                .context(building)?;
            let mut built = passes.build(&build_opts, builds).context(building)?;
            let costs = match lookup_cost {
                // The lookup-cost report queries at every usable pixel, on the host too.
                true => {
                    built.gbuffer = passes.read_gbuffer()?;
                    Some(crate::study::lookup_cost::gpu(ctx, &built)?)
                }
                false => None,
            };
            (built, costs)
        }
    };
    costs.iter().flatten().for_each(|l| eprintln!("{l}"));
    let miss_passes = match hybrid {
        true => rayflow_kernels::cache_build::miss_passes::miss_passes(
            &res,
            &features,
            variant,
            (opts.width, opts.height),
            crate::cpu_session::pool_size(variant, (opts.width * opts.height) as usize),
            budget_seconds,
            &|cache, log| integrators::build_hybrid_graph(&features, variant, cache, Some(log)),
            &mut built,
        )?,
        false => Vec::new(),
    };
    let seconds = built.report.total_s + miss_passes.iter().map(|m| m.seconds).sum::<f64>();
    if opts.progress {
        eprintln!(
            "cache: {} records ({} lookup) in {seconds:.4} s ({} G-buffer passes, {} miss passes: {})",
            built.cache.records.len(),
            built.report.lookup,
            built.report.passes.len(),
            miss_passes.len(),
            miss_passes
                .iter()
                .map(|m| format!("{:.4} missed, +{}", m.miss_fraction, m.new_records))
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    Ok((
        res,
        CacheOutcome {
            built,
            miss_passes,
            seconds,
        },
    ))
}

/// The image with each record drawn as a dot at the pixel it was placed at, coloured by
/// the pass that placed it (placement: red; miss passes: yellow, green, cyan, blue, ...).
pub fn records_overlay(image: &RgbImage, built: &BuiltCache, exposure: f32) -> Vec<u8> {
    const COLOURS: [[u8; 3]; 6] = [
        [255, 40, 40],
        [255, 220, 0],
        [40, 230, 40],
        [0, 220, 255],
        [60, 90, 255],
        [230, 60, 255],
    ];
    let mut rgb = crate::image_io::tonemap_srgb8(image, exposure);
    // Darken the image so the dots stand out.
    for v in rgb.iter_mut() {
        *v = (*v as u32 * 3 / 5) as u8;
    }
    let (w, h) = (image.width as i64, image.height as i64);
    for &(px, pass) in &built.record_pixels {
        let (x, y) = ((px % image.width) as i64, (px / image.width) as i64);
        let c = COLOURS[(pass as usize).min(COLOURS.len() - 1)];
        for (dx, dy) in [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)] {
            let (xx, yy) = (x + dx, y + dy);
            if xx >= 0 && yy >= 0 && xx < w && yy < h {
                let i = ((yy * w + xx) * 3) as usize;
                rgb[i..i + 3].copy_from_slice(&c);
            }
        }
    }
    rgb
}
