//! The irradiance-cache driver and the `direct+cache` render.
//!
//! Building the cache: a G-buffer pass (camera rays through raygen/traverse/intersect,
//! first hits kept per pixel), screen-space quadtree placement, then cache passes: gather
//! the new records (sector rays through the ordinary stages), neighbour-clamp all radii,
//! rebuild the lookup structure, look up every usable G-buffer pixel, and turn the misses
//! (thinned to a screen grid) into the next pass's records, until the misses fall below
//! `cache.miss_fraction` or `cache.max_passes` ran. Every ray goes through the kernels.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use glam::{Vec3, Vec4};
use rayflow_gi::cache::{
    clamp::clamp_neighbours, clamp_radius, place, thin_misses_z_order, GBufferView,
    IrradianceCache, PlacementParams, Record,
};
use rayflow_kernels::config::{Integrator, Variant};
use rayflow_kernels::{slots, slots::NO_MATERIAL, SceneResources};
use rayflow_pipeline::{CpuExecutor, Sizes};
use rayflow_scenes::{MaterialKind, SceneFeatures};
use rayon::prelude::*;
use serde::Serialize;

use crate::image_io::RgbImage;
use crate::integrators;
use crate::render::{CacheOutcome, RenderOptions, Target};

pub mod gpu;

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

/// The per-pixel first hits of the G-buffer pass. A cache built on the GPU leaves them
/// there ([`GBuffer::size_only`]; `gpu::GpuPasses::read_gbuffer` fetches them for tests
/// and the lookup-cost report), and `BuiltCache::gbuffer` is then empty but for its size.
pub struct GBuffer {
    pub width: u32,
    pub height: u32,
    pub position: Vec<Vec3>,
    pub footprint: Vec<f32>,
    pub shading_normal: Vec<Vec3>,
    pub geo_normal: Vec<Vec3>,
    /// Per pixel, the hit triangle's largest absolute vertex coordinate (the G-buffer's
    /// `geo_normal.w`): gather rays leaving the point offset by at least its ULPs.
    pub tri_scale: Vec<f32>,
    pub usable: Vec<bool>,
}

impl GBuffer {
    /// A G-buffer whose per-pixel columns stayed where its pass ran (on the GPU).
    pub fn size_only(width: u32, height: u32) -> GBuffer {
        GBuffer {
            width,
            height,
            position: Vec::new(),
            footprint: Vec::new(),
            shading_normal: Vec::new(),
            geo_normal: Vec::new(),
            tri_scale: Vec::new(),
            usable: Vec::new(),
        }
    }
}

pub struct BuiltCache {
    pub cache: Arc<IrradianceCache>,
    pub report: CacheReport,
    /// The pixel each record was placed at, and the pass that placed it.
    pub record_pixels: Vec<(u32, u32)>,
    pub gbuffer: GBuffer,
}

/// Sampler ids of gather paths: apart from camera pixels so their scrambles differ.
pub(crate) const GATHER_ID_BASE: u32 = 0x4000_0000;

fn sizes(variant: &Variant, pool: usize, pixels: usize) -> Sizes {
    Sizes {
        path_pool: pool,
        pixels,
        per_path: vec![(slots::SHADOW_PER_PATH, variant.shadow.rays as usize)],
    }
}

fn add_counters(exec: &mut CpuExecutor<SceneResources>) {
    for c in [
        slots::COUNT_RAYS,
        slots::COUNT_SHADOW_RAYS,
        slots::COUNT_BAD_SAMPLES,
        slots::COUNT_PATHS,
        slots::COUNT_CACHE_LOOKUPS,
        slots::COUNT_CACHE_MISSES,
    ] {
        exec.store.add_counter(c);
    }
}

/// The G-buffer pass: one camera ray per pixel (sample 0 of its sequence).
fn gbuffer_pass(
    res: &SceneResources,
    features: &SceneFeatures,
    variant: &Variant,
) -> Result<GBuffer> {
    let (w, h) = (res.camera.width, res.camera.height);
    let pixels = (w * h) as usize;
    let graph = integrators::build_gbuffer_graph(features, variant)?;
    let pool = variant.pool.paths.min(pixels).max(64);
    let mut exec = CpuExecutor::new(graph, &sizes(variant, pool, pixels));
    add_counters(&mut exec);
    let mut next = 0usize;
    while next < pixels {
        let n = pool.min(pixels - next);
        {
            let mut items = exec.store.get_mut::<u32>(slots::WORK, "items")?;
            let mut samples = exec.store.get_mut::<u32>(slots::WORK, "sample")?;
            for k in 0..n {
                items[k] = (next + k) as u32;
                samples[k] = 0;
            }
        }
        exec.store.set_queue_len(slots::WORK, n)?;
        exec.run_batch(res)?;
        next += n;
    }
    let pos = exec.store.get::<Vec4>(slots::GBUFFER, "position")?;
    let ns = exec.store.get::<Vec4>(slots::GBUFFER, "shading_normal")?;
    let ng = exec.store.get::<Vec4>(slots::GBUFFER, "geo_normal")?;
    let mat = exec.store.get::<u32>(slots::GBUFFER, "material")?;
    let usable = mat
        .iter()
        .map(|&m| {
            m != NO_MATERIAL
                && matches!(
                    res.bsdfs[m as usize].kind,
                    MaterialKind::Diffuse | MaterialKind::Glossy
                )
        })
        .collect();
    Ok(GBuffer {
        width: w,
        height: h,
        position: pos.iter().map(|p| p.truncate()).collect(),
        footprint: pos.iter().map(|p| p.w).collect(),
        shading_normal: ns.iter().map(|n| n.truncate()).collect(),
        geo_normal: ng.iter().map(|n| n.truncate()).collect(),
        tri_scale: ng.iter().map(|n| n.w).collect(),
        usable,
    })
}

/// Runs the gather graph over record candidates (G-buffer pixels) in batches of whole
/// records and returns their records (radius clamped to the footprint bounds).
struct Gatherer {
    exec: CpuExecutor<SceneResources>,
    per_record: usize,
    records_per_batch: usize,
}

impl Gatherer {
    fn new(features: &SceneFeatures, variant: &Variant, opts: &CacheBuildOptions) -> Result<Self> {
        let graph = integrators::build_gather_graph(features, variant, opts.include_emitted)?;
        let per_record = integrators::sector_layout(variant).count();
        let records_per_batch = (variant.pool.paths / per_record).max(1);
        let pool = records_per_batch * per_record;
        // `pixels` = records per batch: the capacity of the `gathered` slot; shadow rays
        // per path are the gather's own (`cache.shadow_rays`).
        let gv = integrators::gather_variant(variant);
        let mut exec = CpuExecutor::new(graph, &sizes(&gv, pool, records_per_batch));
        add_counters(&mut exec);
        Ok(Gatherer {
            exec,
            per_record,
            records_per_batch,
        })
    }

    fn gather(
        &mut self,
        res: &SceneResources,
        g: &GBuffer,
        pixels: &[u32],
        first_id: u32,
        variant: &Variant,
        deadline: Option<Instant>,
    ) -> Result<Vec<Record>> {
        let mut out = Vec::with_capacity(pixels.len());
        self.exec.live_per_bounce.clear();
        for (b, chunk) in pixels.chunks(self.records_per_batch).enumerate() {
            if past(deadline) {
                break;
            }
            {
                let st = &self.exec.store;
                let mut gp = st.get_mut::<Vec4>(slots::GATHER_POINTS, "position")?;
                let mut gs = st.get_mut::<Vec4>(slots::GATHER_POINTS, "shading_normal")?;
                let mut gg = st.get_mut::<Vec4>(slots::GATHER_POINTS, "geo_normal")?;
                let mut gid = st.get_mut::<u32>(slots::GATHER_POINTS, "id")?;
                let mut items = st.get_mut::<u32>(slots::WORK, "items")?;
                let mut samples = st.get_mut::<u32>(slots::WORK, "sample")?;
                for (r, &px) in chunk.iter().enumerate() {
                    let px = px as usize;
                    gp[r] = g.position[px].extend(g.footprint[px]);
                    gs[r] = g.shading_normal[px].extend(0.0);
                    gg[r] = g.geo_normal[px].extend(g.tri_scale[px]);
                    gid[r] = GATHER_ID_BASE + first_id + (b * self.records_per_batch + r) as u32;
                    for s in 0..self.per_record {
                        items[r * self.per_record + s] = r as u32;
                        samples[r * self.per_record + s] = s as u32;
                    }
                }
            }
            self.exec
                .store
                .set_queue_len(slots::WORK, chunk.len() * self.per_record)?;
            self.exec.run_batch(res)?;
            let cols: Vec<_> = rayflow_kernels::gather::GATHERED_COLUMNS
                .iter()
                .map(|name| self.exec.store.get::<Vec4>(slots::GATHERED, name))
                .collect::<Result<_, _>>()?;
            let cols: Vec<&[Vec4]> = cols.iter().map(|c| &c[..]).collect();
            let at = |r: usize| {
                let px = chunk[r] as usize;
                (g.position[px], g.footprint[px], g.shading_normal[px])
            };
            assemble_records(&cols, at, chunk.len(), variant, &mut out);
        }
        if profiling() {
            eprintln!(
                "cache gather: {}",
                describe_decay(&self.exec.live_per_bounce)
            );
        }
        Ok(out)
    }
}

/// The live-path count per bounce of a gather, and the roulette tail: the bounces that start
/// with under 1 % of the first bounce's paths, and their share of all path segments (on a
/// GPU each bounce costs a few dispatches however few paths it holds).
fn describe_decay(live: &[u64]) -> String {
    let first = live.first().copied().unwrap_or(0);
    let total: u64 = live.iter().sum();
    let tail: Vec<u64> = live.iter().copied().filter(|&n| n * 100 < first).collect();
    let counts: Vec<String> = live.iter().map(|n| n.to_string()).collect();
    format!(
        "live paths per bounce [{}]; {} bounces, the last {} with < 1 % of the first bounce's paths, carrying {:.2} % of the {total} path segments",
        counts.join(" "),
        live.len(),
        tail.len(),
        100.0 * tail.iter().sum::<u64>() as f64 / total.max(1) as f64
    )
}

/// Records from a gather batch's `gathered` columns: record r of the batch sits at
/// `at(r)` = (position, footprint, shading normal), its radius clamped to [rmin, rmax]
/// footprints, its estimated relative error kept for [`reliable`].
fn assemble_records(
    cols: &[&[Vec4]],
    at: impl Fn(usize) -> (Vec3, f32, Vec3),
    n: usize,
    variant: &Variant,
    out: &mut Vec<Record>,
) {
    let c = &variant.cache;
    for (r, &e) in cols[0][..n].iter().enumerate() {
        let (position, fp, normal) = at(r);
        let radius = clamp_radius(e.w, fp, c.rmin, c.rmax);
        let v = |k: usize| cols[k][r].truncate();
        let irradiance = e.truncate();
        let trans =
            limit_translation_gradients([v(4), v(5), v(6)], irradiance, e.w, radius, c.accuracy);
        let mut record = Record::new(position, normal, fp, irradiance, e.w, radius)
            .with_gradients([v(1), v(2), v(3)], trans);
        record.set_rel_error(cols[1][r].w);
        out.push(record);
    }
}

/// The translation gradients a record may extrapolate with. The gradient is measured at the
/// scale of the gather's hit distances (their harmonic mean `harmonic`): a record whose
/// radius the footprint bounds raised above that scale would carry it over distances it
/// says nothing about, so it is scaled by harmonic / radius. A gather ray that grazes an
/// adjacent facet at a crease hits at nearly zero distance and makes the gradient
/// thousands of times the irradiance over the record's radius: extrapolated to a
/// neighbouring pixel, that is a speck hundreds of times too bright that no sample count
/// averages away. Then each channel's gradient is capped at Eᶜ / (a·R), so that within the
/// record's influence sphere (radius a·R) the extrapolation stays within [0, 2E].
pub fn limit_translation_gradients(
    grad: [Vec3; 3],
    irradiance: Vec3,
    harmonic: f32,
    radius: f32,
    accuracy: f32,
) -> [Vec3; 3] {
    let scale = if harmonic < radius && radius > 0.0 {
        (harmonic / radius).max(0.0)
    } else {
        1.0
    };
    let reach = accuracy * radius;
    let mut out = grad;
    for (c, g) in out.iter_mut().enumerate() {
        let g2 = *g * scale;
        let cap = irradiance[c].max(0.0) / reach;
        let len = g2.length();
        *g = if len > cap && len > 0.0 {
            g2 * (cap / len)
        } else if len.is_finite() {
            g2
        } else {
            Vec3::ZERO
        };
    }
    out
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
        Ok(cpu_misses(cache, g))
    }
}

/// [`CachePasses::misses`] on the CPU threads.
pub fn cpu_misses(cache: &IrradianceCache, g: &GBuffer) -> Vec<u32> {
    (0..g.usable.len() as u32)
        .into_par_iter()
        .filter(|&i| {
            let i = i as usize;
            g.usable[i] && cache.lookup(g.position[i], g.shading_normal[i]).is_none()
        })
        .collect()
}

struct CpuPasses<'a> {
    res: &'a SceneResources,
    features: &'a SceneFeatures,
    variant: &'a Variant,
    gatherer: Gatherer,
}

impl CachePasses for CpuPasses<'_> {
    fn gbuffer(&mut self) -> Result<GBuffer> {
        gbuffer_pass(self.res, self.features, self.variant)
    }
    fn gather(
        &mut self,
        g: &GBuffer,
        pixels: &[u32],
        first_id: u32,
        deadline: Option<Instant>,
    ) -> Result<Vec<Record>> {
        self.gatherer
            .gather(self.res, g, pixels, first_id, self.variant, deadline)
    }
    fn gather_rays(&self) -> u64 {
        self.gatherer.exec.store.counter(slots::COUNT_RAYS)
    }
}

/// Build the irradiance cache for the camera of `res` (its film size), on the CPU.
pub fn build_cache(
    res: &SceneResources,
    features: &SceneFeatures,
    variant: &Variant,
    opts: &CacheBuildOptions,
) -> Result<BuiltCache> {
    let mut tracer = CpuPasses {
        res,
        features,
        variant,
        gatherer: Gatherer::new(features, variant, opts)?,
    };
    build_cache_with(&mut tracer, variant, opts.time_limit)
}

/// The share of a build's time limit its first pass leaves for its tail (clamping, the
/// structure, the miss lookups), before a pass has measured it: about what the tail took on
/// an H100 (5.2 of 37 ms on the teapot at 1024x768).
const FIRST_TAIL_RESERVE: f64 = 0.15;

/// Whether `deadline` has passed.
pub(crate) fn past(deadline: Option<Instant>) -> bool {
    deadline.is_some_and(|d| Instant::now() >= d)
}

/// The tracing target whose debug level turns the cache profile on (`rayflow --log
/// rayflow::cache=debug`).
pub const PROFILE_LOG: &str = "rayflow::cache";

/// The cache profile: a line per cache pass and for the G-buffer (where a build's time
/// goes), on the CPU and the GPU, while [`PROFILE_LOG`] is enabled at debug level.
pub(crate) fn profiling() -> bool {
    tracing::enabled!(target: PROFILE_LOG, tracing::Level::DEBUG)
}

/// The records' validity radii in pixel footprints at their points (`footprints`, one per
/// record) against the [rmin, rmax] bounds, as one profile line; None when they do not pair.
pub(crate) fn radius_profile(
    records: &[Record],
    footprints: &[f32],
    c: &rayflow_kernels::config::CacheSettings,
) -> Option<String> {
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
pub(crate) fn rel_error_profile(records: &[Record]) -> String {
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
    let params = integrators::ward_params(variant);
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

/// Whether a gathered record's irradiance is trustworthy enough to interpolate: its
/// estimated relative standard error at most `max_rel_error` (0: every finite record).
pub fn reliable(r: &Record, max_rel_error: f32) -> bool {
    r.irradiance().is_finite() && (max_rel_error <= 0.0 || r.rel_error() <= max_rel_error)
}

/// The records a cache build rejected as unreliable, and the irradiance they carried
/// against all gathered (luminance sums).
#[derive(Default)]
pub struct RejectedRecords {
    pub count: usize,
    pub luminance: f64,
    pub gathered_luminance: f64,
}

impl RejectedRecords {
    /// The reliable ones of `records` (gathered at `pixels`, one each) and their pixels.
    pub fn filter(
        &mut self,
        records: Vec<Record>,
        pixels: &[u32],
        max_rel_error: f32,
    ) -> (Vec<Record>, Vec<u32>) {
        let mut kept = Vec::with_capacity(records.len());
        let mut kept_pixels = Vec::with_capacity(records.len());
        for (r, &px) in records.into_iter().zip(pixels) {
            let y = r.irradiance().dot(rayflow_gi::cache::LUMINANCE) as f64;
            let y = if y.is_finite() { y } else { 0.0 };
            self.gathered_luminance += y;
            if reliable(&r, max_rel_error) {
                kept.push(r);
                kept_pixels.push(px);
            } else {
                self.count += 1;
                self.luminance += y;
            }
        }
        (kept, kept_pixels)
    }

    /// Share of the gathered irradiance the rejected records held.
    pub fn share(&self) -> f64 {
        if self.gathered_luminance > 0.0 {
            self.luminance / self.gathered_luminance
        } else {
            0.0
        }
    }
}

/// Records gathered at arbitrary points (the hybrid integrator's cache misses): each
/// "pixel" of `points` (any width × height) is one point; `first_id` continues the record
/// numbering of the cache they join (it picks their gather sample sequences).
pub fn gather_at(
    res: &SceneResources,
    features: &SceneFeatures,
    variant: &Variant,
    points: &GBuffer,
    first_id: u32,
) -> Result<Vec<Record>> {
    let mut gatherer = Gatherer::new(features, variant, &CacheBuildOptions::default())?;
    let pixels: Vec<u32> = (0..points.position.len() as u32).collect();
    gatherer.gather(res, points, &pixels, first_id, variant, None)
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
    let build_opts = match variant.integrator {
        Integrator::Hybrid => crate::render_hybrid::cache_options(variant, opts),
        _ => CacheBuildOptions::default(),
    };
    let lookup_cost = crate::setup::current().lookup_cost;
    let mut built = match target {
        Target::Cpu => {
            let built = build_cache(&res, &features, variant, &build_opts)?;
            if lookup_cost {
                crate::study::lookup_cost::cpu(&built)
                    .iter()
                    .for_each(|l| eprintln!("{l}"));
            }
            built
        }
        Target::Gpu { ctxs, options } => {
            let ctx = ctxs.first().context("a GPU render over no devices")?;
            crate::render_gpu::warm_clocks_before_timing(&[ctx.as_ref()])?;
            let builds = crate::setup::current().cache_builds.max(1);
            let built =
                gpu::build_cache_gpu(ctx.clone(), &res, variant, &build_opts, options, builds)
                    .context("building the irradiance cache on the GPU")?;
            if lookup_cost {
                crate::study::lookup_cost::gpu(ctx, &built)?
                    .iter()
                    .for_each(|l| eprintln!("{l}"));
            }
            built
        }
    };
    let (res, miss_passes) = match variant.integrator {
        Integrator::Hybrid => {
            crate::render_hybrid::miss_passes(res, &features, variant, opts, &mut built)?
        }
        _ => (res, Vec::new()),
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

#[cfg(test)]
mod tests {

    use super::*;

    /// A grazing gather hit's gradient (the flat Conference room's chair leg: 4760 per
    /// metre on an irradiance of 0.044, radius raised to 0.0079 over a harmonic distance of
    /// 3e-5) comes out scaled to the gather's scale and capped so that the extrapolation
    /// over the influence sphere stays within [0, 2E]; a gradient at the gather's own scale
    /// and within the cap is kept as it is.
    #[test]
    fn translation_gradients_are_limited_to_the_gathers_scale_and_the_cap() {
        let e = Vec3::new(0.074, 0.044, 0.036);
        let steep = [Vec3::new(4760.0, 0.0, 0.0); 3];
        let g = limit_translation_gradients(steep, e, 3e-5, 0.0079, 0.4);
        for c in 0..3 {
            let reach = g[c].length() * 0.4 * 0.0079;
            assert!(
                reach <= e[c] * (1.0 + 1e-5),
                "channel {c}: {reach} vs {}",
                e[c]
            );
            assert!(g[c].x > 0.0, "the direction is kept");
        }
        let mild = [Vec3::new(0.5, -0.2, 0.1); 3];
        assert_eq!(
            limit_translation_gradients(mild, Vec3::ONE, 0.3, 0.2, 0.4),
            mild
        );
        // Scaled by harmonic / radius where the footprint bounds raised the radius.
        let g = limit_translation_gradients(mild, Vec3::ONE, 0.1, 0.2, 0.4);
        assert!((g[0] - mild[0] * 0.5).length() < 1e-6);
        let bad = [Vec3::splat(f32::NAN); 3];
        assert_eq!(
            limit_translation_gradients(bad, Vec3::ONE, 0.1, 0.2, 0.4),
            [Vec3::ZERO; 3]
        );
    }

    #[test]
    fn unreliable_records_are_rejected_and_counted() {
        let rec = |e: f32, err: f32| {
            let mut r = Record::new(Vec3::ZERO, Vec3::Z, 0.01, Vec3::splat(e), 1.0, 1.0);
            r.set_rel_error(err);
            r
        };
        let mut rej = RejectedRecords::default();
        let records = vec![
            rec(1.0, 0.05),
            rec(3.0, 0.9),
            rec(1.0, 0.25),
            rec(f32::NAN, 0.0),
        ];
        let (kept, pixels) = rej.filter(records, &[10, 11, 12, 13], 0.25);
        assert_eq!(pixels, vec![10, 12]);
        assert_eq!(kept.len(), 2);
        assert_eq!(rej.count, 2);
        assert!((rej.share() - 3.0 / 5.0).abs() < 1e-9, "{}", rej.share());
        // 0 keeps every finite record.
        let mut all = RejectedRecords::default();
        let (kept, _) = all.filter(vec![rec(1.0, 0.9)], &[0], 0.0);
        assert_eq!(kept.len(), 1);
    }
}
