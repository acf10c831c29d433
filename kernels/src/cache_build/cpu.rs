//! The cache build's traced passes on the CPU executor: the G-buffer pass, the gathers
//! ([`Gatherer`], also the hybrid's gathers at its misses, [`gather_at`]) and the miss
//! lookups over the host's G-buffer.

use std::time::Instant;

use anyhow::Result;
use glam::Vec4;
use rayflow_gi::cache::{IrradianceCache, Record};
use rayflow_pipeline::CpuExecutor;
use rayflow_scenes::SceneFeatures;
use rayon::prelude::*;

use super::{
    build_cache_with, graphs, past, profiling, sizes, BuiltCache, CacheBuildOptions, CachePasses,
    GBuffer, GATHER_ID_BASE,
};
use crate::config::Variant;
use crate::gather::{assemble_records, GATHERED_COLUMNS};
use crate::gbuffer::usable_material;
use crate::slots::{self, NO_MATERIAL};
use crate::SceneResources;

pub(crate) fn add_counters(exec: &mut CpuExecutor<SceneResources>) {
    for c in slots::CACHE_COUNTERS {
        exec.store.add_counter(c);
    }
}

/// The G-buffer pass: one camera ray per pixel (sample 0 of its sequence).
pub fn gbuffer_pass(
    res: &SceneResources,
    features: &SceneFeatures,
    variant: &Variant,
) -> Result<GBuffer> {
    let (w, h) = (res.camera.width, res.camera.height);
    let pixels = (w * h) as usize;
    let graph = graphs::build_gbuffer_graph(features, variant)?;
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
        .map(|&m| m != NO_MATERIAL && usable_material(res.bsdfs[m as usize].kind))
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
pub struct Gatherer {
    exec: CpuExecutor<SceneResources>,
    per_record: usize,
    records_per_batch: usize,
}

impl Gatherer {
    pub fn new(
        features: &SceneFeatures,
        variant: &Variant,
        opts: &CacheBuildOptions,
    ) -> Result<Self> {
        let graph = graphs::build_gather_graph(features, variant, opts.include_emitted)?;
        let per_record = graphs::sector_layout(variant).count();
        let records_per_batch = (variant.pool.paths / per_record).max(1);
        let pool = records_per_batch * per_record;
        // `pixels` = records per batch: the capacity of the `gathered` slot; shadow rays
        // per path are the gather's own (`cache.shadow_rays`).
        let gv = graphs::gather_variant(variant);
        let mut exec = CpuExecutor::new(graph, &sizes(&gv, pool, records_per_batch));
        add_counters(&mut exec);
        Ok(Gatherer {
            exec,
            per_record,
            records_per_batch,
        })
    }

    pub fn gather(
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
                    [gp[r], gs[r], gg[r]] = g.gather_point(px as usize);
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
            let cols: Vec<_> = GATHERED_COLUMNS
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

/// The cache build's traced passes on the CPU.
pub struct CpuPasses<'a> {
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
