//! The lookup structures' cost per query over a built cache (`rayflow render --lookup-cost`):
//! every structure (`cache.lookup`) built over the same records and queried at the usable
//! G-buffer pixels, on the GPU and on one CPU thread. Lines for stderr.

use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use glam::Vec3;
use rayflow_gi::cache::{IrradianceCache, LookupKind};
use rayflow_kernels::gpu::cache::CacheTables;
use rayflow_pipeline::gpu::GpuContext;

use crate::render_cache::BuiltCache;

/// The best of `repetitions` timings of `queries` looked up one after another on this thread
/// (the lookup cost without thread scheduling), and how many found a valid record.
pub fn time_cpu_lookups(
    cache: &IrradianceCache,
    queries: &[(Vec3, Vec3)],
    repetitions: usize,
) -> (f64, usize) {
    let mut best = f64::INFINITY;
    let mut hits = 0usize;
    for _ in 0..repetitions {
        let t0 = Instant::now();
        hits = queries
            .iter()
            .filter(|&&(p, n)| cache.lookup(p, n).is_some())
            .count();
        best = best.min(t0.elapsed().as_secs_f64());
    }
    (best, hits)
}

/// Lookup cost per query of each structure over the cache's records on one CPU thread,
/// queried at the usable G-buffer pixels in pixel order (every k-th, at most 65536;
/// `rayflow render --lookup-cost`; best of 3 rounds). Lines for stderr.
pub fn cpu(built: &BuiltCache) -> Vec<String> {
    let g = &built.gbuffer;
    let queries: Vec<(Vec3, Vec3)> = (0..g.usable.len())
        .filter(|&i| g.usable[i])
        .map(|i| (g.position[i], g.shading_normal[i]))
        .collect();
    // Every k-th query, at most 65536 (the brute-force scan over a big cache is slow).
    let stride = queries.len().div_ceil(65536).max(1);
    let queries: Vec<(Vec3, Vec3)> = queries.into_iter().step_by(stride).collect();
    let mut lines = Vec::new();
    for kind in LookupKind::ALL {
        let cache = IrradianceCache::new(built.cache.records.clone(), kind, built.cache.params);
        let (best, hits) = time_cpu_lookups(&cache, &queries, 3);
        lines.push(format!(
            "lookup cost {:>8}: cpu one thread {:.0} ns/query ({} queries, {} hits); {} records, structure {:.1} KiB",
            kind.name(),
            best * 1e9 / queries.len().max(1) as f64,
            queries.len(),
            hits,
            cache.records.len(),
            cache.index.bytes() as f64 / 1024.0
        ));
    }
    lines
}

/// Lookup cost per query of each structure over the cache's records, at the usable
/// G-buffer pixels: GPU (best of 5 dispatches over all of them, wall time from submit to
/// completion; the brute-force scan over at most 65536 of them) and CPU (one thread, best of
/// 2 rounds over at most 65536 of them). Lines for stderr.
pub fn gpu(ctx: &Arc<GpuContext>, built: &BuiltCache) -> Result<Vec<String>> {
    let g = &built.gbuffer;
    let queries: Vec<(Vec3, Vec3)> = (0..g.usable.len())
        .filter(|&i| g.usable[i])
        .map(|i| (g.position[i], g.shading_normal[i]))
        .collect();
    let flat: Vec<([f32; 3], [f32; 3])> = queries
        .iter()
        .map(|(p, n)| (p.to_array(), n.to_array()))
        .collect();
    // The CPU (and the brute-force scan on the GPU) take every k-th query, at most 65536.
    let stride = queries.len().div_ceil(65536).max(1);
    let sub: Vec<(Vec3, Vec3)> = queries.iter().copied().step_by(stride).collect();
    let sub_flat: Vec<([f32; 3], [f32; 3])> = flat.iter().copied().step_by(stride).collect();
    let mut lines = Vec::new();
    for kind in LookupKind::ALL {
        let cache = IrradianceCache::new(built.cache.records.clone(), kind, built.cache.params);
        let tables = CacheTables::build(&cache);
        let k = rayflow_kernels::gpu::cache::CacheQueryKernel::new(ctx.clone(), &tables)?;
        let gq = if kind == LookupKind::Brute {
            &sub_flat
        } else {
            &flat
        };
        let t = k.lookup_timed(gq, 5)?;
        let gpu_hits = t.results.iter().filter(|r| r.records > 0).count();
        let (cpu_s, cpu_hits) = time_cpu_lookups(&cache, &sub, 2);
        lines.push(format!(
            "lookup cost {:>8}: gpu {:.2} ns/query ({:.3} ms for {} queries, {} hits), cpu one thread {:.0} ns/query ({} queries, {} hits); {} records, structure {:.1} KiB",
            kind.name(),
            t.best_seconds * 1e9 / gq.len().max(1) as f64,
            t.best_seconds * 1e3,
            gq.len(),
            gpu_hits,
            cpu_s * 1e9 / sub.len().max(1) as f64,
            sub.len(),
            cpu_hits,
            cache.records.len(),
            cache.index.bytes() as f64 / 1024.0
        ));
    }
    Ok(lines)
}
