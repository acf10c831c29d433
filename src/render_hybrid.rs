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
//!    the lookups or that many passes ran.
//! 3. The render (`render::render_resources`): the hybrid graph through whole passes or the
//!    adaptive tile scheduler, on the CPU or the GPU. Misses left continue as path-traced
//!    paths, so they cost samples, never energy; on the GPU the samples from
//!    `cache.path_from` on go to path tracing's own graph.
//!
//! A time budget (`--time T`) covers all three: the render gets what the cache left.

use std::collections::HashSet;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Result;
use glam::Vec3;
use rayflow_gi::cache::{clamp::clamp_neighbours, IrradianceCache, Record};
use rayflow_kernels::config::Variant;
use rayflow_kernels::{miss_log::MissPoint, slots, SceneResources};
use rayflow_scenes::SceneFeatures;
use serde::Serialize;

use crate::cpu_session::CpuSession;
use crate::integrators;
use crate::render::{Budget, RenderOptions};
use crate::render_cache::{gather_at, BuiltCache, CacheBuildOptions, GBuffer};

/// One miss pass of the hybrid cache build.
#[derive(Clone, Debug, Serialize)]
pub struct MissPass {
    /// Lookups of the one-sample render and how many missed.
    pub lookups: u64,
    pub misses: u64,
    pub miss_fraction: f64,
    /// Records gathered from the thinned misses (0 on the last pass when it converged).
    pub new_records: usize,
    pub records: usize,
    pub seconds: f64,
}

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

/// Step 2: one-sample hybrid renders that log their misses, gathered as new records, on
/// a CPU session (`miss_log` has no GPU kernel), whichever backend built the cache.
pub(crate) fn miss_passes(
    res: SceneResources,
    features: &SceneFeatures,
    variant: &Variant,
    opts: &RenderOptions,
    built: &mut BuiltCache,
) -> Result<(SceneResources, Vec<MissPass>)> {
    let c = &variant.cache;
    if c.render_miss_passes == 0 {
        // The default: nothing to copy or rebuild.
        return Ok((res, Vec::new()));
    }
    let (w, h) = (opts.width, opts.height);
    let kind = variant.cache.lookup;
    let params = integrators::ward_params(variant);
    let mut records: Vec<Record> = built.cache.records.clone();
    // Gather numbers continue past every gather of the build, rejected ones included.
    let mut gathered = built.record_pixels.len() as u32 + built.report.rejected_records as u32;
    let mut rejected = crate::render_cache::RejectedRecords::default();
    let mut passes = Vec::new();
    let mut res = Some(res);
    for pass in 0..c.render_miss_passes {
        if let Budget::Seconds(s) = opts.budget {
            // Never let the cache take more than half a time budget.
            let spent =
                built.report.total_s + passes.iter().map(|m: &MissPass| m.seconds).sum::<f64>();
            if spent > 0.5 * s {
                break;
            }
        }
        let t = Instant::now();
        let log = Arc::new(Mutex::new(Vec::new()));
        let graph = integrators::build_hybrid_graph(
            features,
            variant,
            built.cache.clone(),
            Some(log.clone()),
        )?;
        let mut session = CpuSession::new(
            res.take().expect("resources"),
            (w, h),
            Duration::ZERO,
            graph,
            variant,
        );
        // Sample indices past any the render takes, so the pass does not correlate with it.
        let sample = 0x00F0_0000 + pass;
        let items: Vec<(u32, u32)> = (0..w * h).map(|p| (p, sample)).collect();
        session.trace(&items)?;
        let lookups = session.exec.store.counter(slots::COUNT_CACHE_LOOKUPS);
        let misses = session.exec.store.counter(slots::COUNT_CACHE_MISSES);
        res = Some(session.res);
        let miss_fraction = misses as f64 / lookups.max(1) as f64;
        let points = std::mem::take(&mut *log.lock().expect("miss log"));
        let mut mp = MissPass {
            lookups,
            misses,
            miss_fraction,
            new_records: 0,
            records: records.len(),
            seconds: 0.0,
        };
        if miss_fraction < c.miss_fraction as f64 || points.is_empty() {
            mp.seconds = t.elapsed().as_secs_f64();
            passes.push(mp);
            break;
        }
        let chosen = thin_miss_points(&points, c.rmin.max(1.0) * 2.0);
        let gbuf = GBuffer {
            width: chosen.len() as u32,
            height: 1,
            position: chosen.iter().map(|m| m.position).collect(),
            footprint: chosen.iter().map(|m| m.footprint).collect(),
            shading_normal: chosen.iter().map(|m| m.shading_normal).collect(),
            geo_normal: chosen.iter().map(|m| m.geo_normal).collect(),
            tri_scale: chosen.iter().map(|m| m.tri_scale).collect(),
            usable: vec![true; chosen.len()],
        };
        let new = gather_at(
            res.as_ref().expect("resources"),
            features,
            variant,
            &gbuf,
            gathered,
        )?;
        gathered += new.len() as u32;
        let all: Vec<u32> = (0..new.len() as u32).collect();
        let (new, _) = rejected.filter(new, &all, c.max_rel_error);
        mp.new_records = new.len();
        if crate::render_cache::profiling() {
            let footprints: Vec<f32> = chosen.iter().map(|m| m.footprint).collect();
            if let Some(line) = crate::render_cache::radius_profile(&new, &footprints, c) {
                eprintln!("hybrid miss pass {pass}: {line}");
            }
        }
        records.extend(new);
        clamp_neighbours(&mut records);
        built.cache = Arc::new(IrradianceCache::new(records.clone(), kind, params));
        mp.records = records.len();
        mp.seconds = t.elapsed().as_secs_f64();
        passes.push(mp);
    }
    Ok((res.expect("resources"), passes))
}

/// One miss per cell of `spacing` footprints (cells sized by each point's own footprint,
/// quantised to powers of two so nearby points share a grid) and per normal octant, in a
/// deterministic order: the batch of new records covers the missed regions without
/// gathering thousands of near-duplicates.
pub fn thin_miss_points(points: &[MissPoint], spacing: f32) -> Vec<MissPoint> {
    let mut sorted: Vec<MissPoint> = points.to_vec();
    // The log's order depends on thread scheduling: sort first.
    sorted.sort_by(|a, b| {
        let ka = [a.position.x, a.position.y, a.position.z];
        let kb = [b.position.x, b.position.y, b.position.z];
        ka.partial_cmp(&kb).unwrap_or(std::cmp::Ordering::Equal)
    });
    let mut seen = HashSet::new();
    sorted
        .into_iter()
        .filter(|m| {
            let level = (m.footprint * spacing).max(1e-30).log2().ceil() as i32;
            let cell = 2f32.powi(level);
            let q = (m.position / cell).floor();
            let octant = normal_octant(m.shading_normal);
            seen.insert((level, q.x as i64, q.y as i64, q.z as i64, octant))
        })
        .collect()
}

fn normal_octant(n: Vec3) -> u8 {
    (n.x >= 0.0) as u8 | ((n.y >= 0.0) as u8) << 1 | ((n.z >= 0.0) as u8) << 2
}

#[cfg(test)]
mod tests {
    use super::*;

    fn miss(x: f32, fp: f32) -> MissPoint {
        MissPoint {
            position: Vec3::new(x, 0.0, 0.0),
            shading_normal: Vec3::Z,
            geo_normal: Vec3::Z,
            tri_scale: 0.0,
            footprint: fp,
        }
    }

    #[test]
    fn thinning_keeps_one_miss_per_cell_and_is_order_independent() {
        let pts: Vec<MissPoint> = (0..1000).map(|i| miss(i as f32 * 0.001, 0.01)).collect();
        // Cells of 0.01·4 → 0.0625 (next power of two): 1.0 / 0.0625 = 16 cells.
        let kept = thin_miss_points(&pts, 4.0);
        assert_eq!(kept.len(), 16);
        let mut rev = pts.clone();
        rev.reverse();
        assert_eq!(thin_miss_points(&rev, 4.0), kept);
    }
}
