//! The hybrid's miss passes after the cache build: one-sample renders with the hybrid graph
//! that log where the lookup missed (points seen through mirrors, glass and glossy
//! reflections, which the G-buffer never saw), thinned to one per few footprints
//! (`miss_log::thin_miss_points`) and gathered as the next batch of records (batched
//! insertion, neighbour clamping, lookup structure rebuilt), until the misses fall below
//! `cache.miss_fraction` of the lookups or `cache.render_miss_passes` ran.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::Result;
use rayflow_gi::cache::{clamp::clamp_neighbours, IrradianceCache, Record, RejectedRecords};
use rayflow_pipeline::CpuExecutor;
use rayflow_scenes::SceneFeatures;
use serde::Serialize;

use super::cpu::{add_counters, gather_at};
use super::graphs::{self, GraphResult};
use super::{profiling, radius_profile, sizes, BuiltCache, GBuffer};
use crate::config::Variant;
use crate::miss_log::{thin_miss_points, MissPoint};
use crate::{slots, SceneResources};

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

/// The hybrid graph a miss pass renders with: over `cache`, logging its misses into `log`.
pub type MissGraph<'a> =
    dyn Fn(Arc<IrradianceCache>, Arc<Mutex<Vec<MissPoint>>>) -> GraphResult + 'a;

/// The miss passes after `built` (`cache.render_miss_passes` of them at most): one-sample
/// renders of the `width`×`height` film through `graph` in batches of `pool` paths, on the
/// CPU executor (`miss_log` has no GPU kernel) whichever backend built the cache, their
/// misses gathered as new records into `built.cache`. Under a time budget of
/// `budget_seconds` they stop once the cache has taken half of it.
#[allow(clippy::too_many_arguments)]
pub fn miss_passes(
    res: &SceneResources,
    features: &SceneFeatures,
    variant: &Variant,
    (w, h): (u32, u32),
    pool: usize,
    budget_seconds: Option<f64>,
    graph: &MissGraph<'_>,
    built: &mut BuiltCache,
) -> Result<Vec<MissPass>> {
    let c = &variant.cache;
    if c.render_miss_passes == 0 {
        // The default: nothing to copy or rebuild.
        return Ok(Vec::new());
    }
    let kind = variant.cache.lookup;
    let params = graphs::ward_params(variant);
    let mut records: Vec<Record> = built.cache.records.clone();
    // Gather numbers continue past every gather of the build, rejected ones included.
    let mut gathered = built.record_pixels.len() as u32 + built.report.rejected_records as u32;
    let mut rejected = RejectedRecords::default();
    let mut passes = Vec::new();
    for pass in 0..c.render_miss_passes {
        if let Some(s) = budget_seconds {
            // Never let the cache take more than half a time budget.
            let spent =
                built.report.total_s + passes.iter().map(|m: &MissPass| m.seconds).sum::<f64>();
            if spent > 0.5 * s {
                break;
            }
        }
        let t = Instant::now();
        let log = Arc::new(Mutex::new(Vec::new()));
        let mut exec = CpuExecutor::new(
            graph(built.cache.clone(), log.clone())?,
            &sizes(variant, pool, (w * h) as usize),
        );
        add_counters(&mut exec);
        // Sample indices past any the render takes, so the pass does not correlate with it.
        let sample = 0x00F0_0000 + pass;
        let pixels: Vec<u32> = (0..w * h).collect();
        for chunk in pixels.chunks(pool) {
            {
                let mut items = exec.store.get_mut::<u32>(slots::WORK, "items")?;
                let mut samples = exec.store.get_mut::<u32>(slots::WORK, "sample")?;
                items[..chunk.len()].copy_from_slice(chunk);
                samples[..chunk.len()].fill(sample);
            }
            exec.store.set_queue_len(slots::WORK, chunk.len())?;
            exec.run_batch(res)?;
        }
        let lookups = exec.store.counter(slots::COUNT_CACHE_LOOKUPS);
        let misses = exec.store.counter(slots::COUNT_CACHE_MISSES);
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
        let new = gather_at(res, features, variant, &gbuf, gathered)?;
        gathered += new.len() as u32;
        let all: Vec<u32> = (0..new.len() as u32).collect();
        let (new, _) = rejected.filter(new, &all, c.max_rel_error);
        mp.new_records = new.len();
        if profiling() {
            let footprints: Vec<f32> = chosen.iter().map(|m| m.footprint).collect();
            if let Some(line) = radius_profile(&new, &footprints, c) {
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
    Ok(passes)
}
