//! The irradiance cache's build: one backend-neutral driver ([`build_cache_with`]) over the
//! traced passes of either backend ([`CachePasses`]: [`cpu::CpuPasses`] on the CPU
//! executor, [`gpu::GpuPasses`] on the GPU executor).
//!
//! A G-buffer pass (camera rays through raygen/traverse/intersect, first hits kept per
//! pixel), screen-space quadtree placement, then cache passes: gather the new records
//! (sector rays through the ordinary stages), neighbour-clamp all radii, rebuild the lookup
//! structure, look up every usable G-buffer pixel, and turn the misses (thinned to a screen
//! grid) into the next pass's records, until the misses fall below `cache.miss_fraction`
//! or `cache.max_passes` ran. Every ray goes through the kernels; the passes' graphs are
//! declared in [`graphs`].

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use rayflow_gi::cache::{
    clamp::clamp_neighbours, place, thin_misses_z_order, GBufferView, IrradianceCache,
    PlacementParams, Record, RejectedRecords,
};
use rayflow_pipeline::Sizes;
use serde::Serialize;

use crate::config::{CacheSettings, Variant};
pub use crate::gbuffer::GBuffer;
use crate::slots;

pub mod cpu;
pub mod gpu;
pub mod graphs;
pub mod miss_passes;

/// Choices of the cache build that are not variant settings.
#[derive(Clone, Copy, Debug, Default)]
pub struct CacheBuildOptions {
    /// Count emission at the first gather hit: the records then hold the full incident
    /// irradiance (the furnace test), not the indirect part a renderer adds to its
    /// light-sampled direct light.
    pub include_emitted: bool,
    /// Most time the build may take from the start of its G-buffer pass (a hybrid's share
    /// of a time budget): gathering stops between batches once it is spent, keeping the
    /// records gathered so far, and no further pass starts. Pixels left without a record
    /// are path traced, so a short budget gets the records that fit, not a late image.
    pub time_limit: Option<Duration>,
}

/// One cache pass.
#[derive(Clone, Debug, Serialize)]
pub struct CachePass {
    /// Records this pass gathered and kept, and those it gathered but rejected as
    /// unreliable (`cache.max_rel_error`): their pixels stay misses.
    pub new_records: usize,
    pub rejected: usize,
    pub records: usize,
    /// Usable G-buffer pixels where the lookup found no valid record after this pass; None
    /// after the last pass `cache.max_passes` allows, whose misses no pass would place
    /// records at (a render's lookup that misses continues as a path), so they are not
    /// looked up: 1.5–2 ms of a 20-ms teapot build on an H200.
    pub misses: Option<usize>,
    pub miss_fraction: Option<f64>,
}

/// What building the cache did and how long each part took.
#[derive(Clone, Debug, Serialize)]
pub struct CacheReport {
    pub lookup: &'static str,
    pub records: usize,
    /// Gathered records rejected as unreliable over all passes, and their share of the
    /// gathered irradiance (luminance): what a render would have taken from them had they
    /// been kept. Their pixels are path traced where no later record covers them.
    pub rejected_records: usize,
    pub rejected_irradiance_share: f64,
    /// The build stopped at its time limit (a hybrid's share of a short time budget).
    pub time_limited: bool,
    pub passes: Vec<CachePass>,
    /// G-buffer pass, quadtree placement and miss thinning.
    pub placement_s: f64,
    /// The G-buffer pass alone (tracing and, on the GPU, reading it back): part of
    /// `placement_s`.
    pub gbuffer_s: f64,
    /// Gather passes (tracing and reduction).
    pub gathering_s: f64,
    /// Neighbour clamping and building the lookup structure.
    pub structure_s: f64,
    /// The lookup passes over the G-buffer that find the misses.
    pub miss_lookups_s: f64,
    pub total_s: f64,
    pub gather_rays: u64,
    pub structure_bytes: usize,
    pub usable_pixels: usize,
    pub structure: String,
}

/// A built cache with the build's report, where its records were placed and its G-buffer.
pub struct BuiltCache {
    pub cache: Arc<IrradianceCache>,
    pub report: CacheReport,
    /// The pixel each record was placed at, and the pass that placed it.
    pub record_pixels: Vec<(u32, u32)>,
    pub gbuffer: GBuffer,
}

/// Sampler ids of gather paths: apart from camera pixels so their scrambles differ.
pub const GATHER_ID_BASE: u32 = 0x4000_0000;

/// The slot sizes of a cache pass: `pool` paths, `pixels` entries per pixel slot.
pub(crate) fn sizes(variant: &Variant, pool: usize, pixels: usize) -> Sizes {
    Sizes {
        path_pool: pool,
        pixels,
        per_path: vec![(slots::SHADOW_PER_PATH, variant.shadow.rays as usize)],
    }
}

/// The traced passes of a cache build, on the CPU or on the GPU (`gpu::GpuPasses`); the
/// rest of the build (placement, clamping, structure, miss lookups) is shared.
pub trait CachePasses {
    /// One camera ray per pixel, the first hits kept. Its per-pixel columns may stay
    /// where the pass ran (`GpuPasses`: the G-buffer has only its size on the host, and
    /// placement and gathers read it on the GPU).
    fn gbuffer(&mut self) -> Result<GBuffer>;
    /// The first pass's record candidates: the quadtree over the G-buffer, in pixel order.
    fn place(&mut self, g: &GBuffer, params: &PlacementParams) -> Result<Vec<u32>> {
        let view = GBufferView {
            width: g.width,
            height: g.height,
            position: &g.position,
            footprint: &g.footprint,
            normal: &g.shading_normal,
            usable: &g.usable,
        };
        Ok(place(&view, params))
    }
    /// Pixels of the G-buffer that may hold a record (after [`Self::place`]).
    fn usable_pixels(&self, g: &GBuffer) -> usize {
        g.usable.iter().filter(|&&u| u).count()
    }
    /// The records gathered at G-buffer pixels `pixels`, numbered from `first_id`; once
    /// past `deadline` no further batch starts, and the records are those of a prefix of
    /// `pixels`.
    fn gather(
        &mut self,
        g: &GBuffer,
        pixels: &[u32],
        first_id: u32,
        deadline: Option<Instant>,
    ) -> Result<Vec<Record>>;
    /// Rays the gathers traced so far.
    fn gather_rays(&self) -> u64;
    /// The usable G-buffer pixels where `cache` has no valid record, ascending.
    fn misses(&mut self, cache: &IrradianceCache, g: &GBuffer) -> Result<Vec<u32>> {
        Ok(cpu::cpu_misses(cache, g))
    }
}

/// The share of a build's time limit its first pass leaves for its tail (clamping, the
/// structure, the miss lookups), before a pass has measured it: about what the tail took on
/// an H100 (5.2 of 37 ms on the teapot at 1024x768).
const FIRST_TAIL_RESERVE: f64 = 0.15;

/// Whether `deadline` has passed.
pub fn past(deadline: Option<Instant>) -> bool {
    deadline.is_some_and(|d| Instant::now() >= d)
}

/// The tracing target whose debug level turns the cache profile on (`rayflow --log
/// rayflow::cache=debug`).
pub const PROFILE_LOG: &str = "rayflow::cache";

/// The cache profile: a line per cache pass and for the G-buffer (where a build's time
/// goes), on the CPU and the GPU, while [`PROFILE_LOG`] is enabled at debug level.
pub fn profiling() -> bool {
    tracing::enabled!(target: PROFILE_LOG, tracing::Level::DEBUG)
}

/// The records' validity radii in pixel footprints at their points (`footprints`, one per
/// record) against the [rmin, rmax] bounds, as one profile line; None when they do not pair.
pub fn radius_profile(records: &[Record], footprints: &[f32], c: &CacheSettings) -> Option<String> {
    if records.is_empty() || records.len() != footprints.len() {
        return None;
    }
    let mut r: Vec<f32> = records
        .iter()
        .zip(footprints)
        .map(|(rec, fp)| rec.radius() / fp)
        .collect();
    r.sort_by(f32::total_cmp);
    let at = |q: f64| r[((r.len() - 1) as f64 * q) as usize];
    let at_max = r.iter().filter(|&&x| x >= c.rmax * 0.999).count();
    let at_min = r.iter().filter(|&&x| x <= c.rmin * 1.001).count();
    Some(format!(
        "{} new records, radius in footprints p10 {:.1} median {:.1} p90 {:.1} max {:.1}; {at_min} at rmin, {at_max} at rmax",
        r.len(),
        at(0.1),
        at(0.5),
        at(0.9),
        at(1.0)
    ))
}

/// Quantiles of the gathered records' estimated relative errors, as one profile line.
pub fn rel_error_profile(records: &[Record]) -> String {
    let mut e: Vec<f32> = records.iter().map(Record::rel_error).collect();
    e.sort_by(f32::total_cmp);
    let at = |q: f64| e.get(((e.len().max(1) - 1) as f64 * q) as usize).copied();
    let over = |x: f32| e.iter().filter(|&&v| v > x).count();
    format!(
        "relative error of {} gathered records: median {:.3?} p90 {:.3?} p99 {:.3?} max {:.3?}; above 0.1 / 0.25 / 0.5: {} / {} / {}",
        e.len(),
        at(0.5),
        at(0.9),
        at(0.99),
        e.last(),
        over(0.1),
        over(0.25),
        over(0.5)
    )
}

/// The placement quadtree's settings for a `width`×`height` film.
pub fn placement_params(variant: &Variant, width: u32, height: u32) -> PlacementParams {
    let c = &variant.cache;
    PlacementParams {
        quad_size: c.top_quad(width, height),
        min_size: c.min_quad(width, height),
        position_threshold: c.position_threshold,
        normal_threshold: c.normal_threshold,
    }
}

/// Build the cache with `passes` tracing the G-buffer and the gathers, within `time_limit`
/// when one is given ([`CacheBuildOptions::time_limit`]).
pub fn build_cache_with(
    tracer: &mut dyn CachePasses,
    variant: &Variant,
    time_limit: Option<Duration>,
) -> Result<BuiltCache> {
    let c = &variant.cache;
    let kind = variant.cache.lookup;
    let params = graphs::ward_params(variant);
    let profile = profiling();
    let t_all = Instant::now();
    let mut placement = Duration::ZERO;
    let mut gathering = Duration::ZERO;
    let mut structure = Duration::ZERO;
    let mut miss_lookups = Duration::ZERO;

    let deadline = time_limit.map(|l| t_all + l);
    let t = Instant::now();
    let g = tracer.gbuffer()?;
    let gbuffer_s = t.elapsed().as_secs_f64();
    let pp = placement_params(variant, g.width, g.height);
    let mut candidates = tracer.place(&g, &pp)?;
    placement += t.elapsed();
    if profile {
        eprintln!(
            "cache G-buffer {gbuffer_s:.4} s, quadtree placement {:.4} s ({} candidates)",
            t.elapsed().as_secs_f64() - gbuffer_s,
            candidates.len()
        );
    }
    let usable_pixels = tracer.usable_pixels(&g);

    let mut records: Vec<Record> = Vec::new();
    let mut record_pixels: Vec<(u32, u32)> = Vec::new();
    let mut passes = Vec::new();
    let mut cache = Arc::new(IrradianceCache::empty(kind, params));
    // Gathers so far, rejected ones included: a gather's sample sequences follow its
    // number, so a record re-placed where one was rejected gets fresh paths.
    let mut gathered = 0u32;
    let mut rejected = RejectedRecords::default();
    // Under a time limit a pass's gathers end early enough to leave its tail (clamping,
    // the structure, the miss lookups) inside the limit: the last pass's tail, or before
    // any pass a share of the limit. Without the reserve a short budget's build ran half
    // over its share on the GPU (teapot 1024x768: 37 ms for a 25-ms share).
    let mut tail_reserve = time_limit.map(|l| l.mul_f64(FIRST_TAIL_RESERVE));
    let mut time_limited = false;
    for pass in 0..c.max_passes {
        let gather_deadline = deadline
            .zip(tail_reserve)
            .map(|(d, r)| d.checked_sub(r).unwrap_or(d));
        if candidates.is_empty() {
            break;
        }
        if past(gather_deadline) {
            time_limited = true;
            break;
        }
        let t = Instant::now();
        let new = tracer.gather(&g, &candidates, gathered, gather_deadline)?;
        // A pass the deadline cut short gathered a prefix of its candidates.
        let done = new.len();
        let cut_short = done < candidates.len();
        time_limited |= cut_short;
        candidates.truncate(done);
        gathered += done as u32;
        let gather_s = t.elapsed().as_secs_f64();
        gathering += t.elapsed();
        if profile {
            eprintln!("cache pass {pass}: {}", rel_error_profile(&new));
        }
        let (new, kept_pixels) = rejected.filter(new, &candidates, c.max_rel_error);
        record_pixels.extend(kept_pixels.into_iter().map(|p| (p, pass)));
        let new_records = new.len();
        // Radii as gathered (before this pass's neighbour clamping shrinks them).
        let radius_line = if profile {
            let fp: Vec<f32> = new.iter().map(Record::footprint).collect();
            radius_profile(&new, &fp, c)
        } else {
            None
        };
        records.extend(new);

        let t = Instant::now();
        clamp_neighbours(&mut records);
        let clamp_s = t.elapsed().as_secs_f64();
        cache = Arc::new(IrradianceCache::new(records.clone(), kind, params));
        structure += t.elapsed();

        let t1 = Instant::now();
        let last = pass + 1 >= c.max_passes;
        let misses = if last || cut_short {
            None
        } else {
            Some(tracer.misses(&cache, &g)?)
        };
        miss_lookups += t1.elapsed();
        if tail_reserve.is_some() {
            tail_reserve = Some(t.elapsed());
        }
        if profile {
            if let Some(line) = &radius_line {
                eprintln!("cache pass {pass}: {line}");
            }
            eprintln!(
                "cache pass {pass}: {new_records} records gathered ({} rejected) in {:.4} s, clamp {clamp_s:.4} s, structure {:.4} s, miss lookups {:.4} s",
                candidates.len() - new_records,
                gather_s,
                (t1 - t).as_secs_f64() - clamp_s,
                t1.elapsed().as_secs_f64()
            );
        }
        let miss_fraction = misses
            .as_ref()
            .map(|m| m.len() as f64 / usable_pixels.max(1) as f64);
        passes.push(CachePass {
            new_records,
            rejected: candidates.len() - new_records,
            records: records.len(),
            misses: misses.as_ref().map(Vec::len),
            miss_fraction,
        });
        let Some(misses) = misses else { break };
        if miss_fraction.is_some_and(|f| f < c.miss_fraction as f64) {
            break;
        }
        let t = Instant::now();
        // Coarse first, then finer: one new record per spacing² pixels of misses.
        let spacing = c.miss_spacing(pass, g.width, g.height);
        candidates = thin_misses_z_order(g.width, g.height, &misses, spacing);
        placement += t.elapsed();
    }
    let report = CacheReport {
        time_limited,
        lookup: kind.name(),
        records: records.len(),
        rejected_records: rejected.count,
        rejected_irradiance_share: rejected.share(),
        passes,
        placement_s: placement.as_secs_f64(),
        gbuffer_s,
        gathering_s: gathering.as_secs_f64(),
        structure_s: structure.as_secs_f64(),
        miss_lookups_s: miss_lookups.as_secs_f64(),
        total_s: t_all.elapsed().as_secs_f64(),
        gather_rays: tracer.gather_rays(),
        structure_bytes: cache.index.bytes(),
        usable_pixels,
        structure: cache.index.describe(),
    };
    Ok(BuiltCache {
        cache,
        report,
        record_pixels,
        gbuffer: g,
    })
}
