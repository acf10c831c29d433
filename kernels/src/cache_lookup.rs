//! cache_lookup: indirect diffuse light from the irradiance cache at each live hit with a
//! diffuse lobe: radiance += throughput · (Kd/π) · E(p, n), E interpolated from the valid
//! records (Ward's weights, gradients). A hit where no record is valid is a miss: it adds
//! nothing, is flagged in `cache_queries.miss` and counted, so the driver can turn misses
//! into records of the next cache pass.
//!
//! The [`LookupSchedule`] makes the hybrid consistent: a pixel's first samples look the
//! cache up at the first diffuse hit (the paper's renderer: smooth indirect light from the
//! first sample), later ones one diffuse bounce deeper (final gathering: the first bounce
//! is sampled, so a record's error is averaged over the many records a hemisphere sees and
//! attenuated by the albedo), and the last ones not at all (path tracing). The film
//! averages every sample, so what the early samples' cache got wrong is diluted as 1/n
//! while the noise falls as 1/√n: the image converges to the unbiased answer. A hit whose
//! lookup the schedule skips is flagged [`NOT_LOOKED_UP`] and continues as a miss does.

use std::f32::consts::FRAC_1_PI;
use std::sync::Arc;

use glam::Vec4;
use rayflow_gi::cache::IrradianceCache;
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Scatter, Stage};
use rayflow_scenes::{MaterialKind, SceneFeatures};
use rayon::prelude::*;

use crate::resources::SceneResources;
use crate::slots::*;

/// `cache_queries.miss` of a hit the schedule did not look up: it continues as a miss
/// (all lobes) but is neither counted nor logged as one.
pub const NOT_LOOKED_UP: u32 = 2;

/// Which bounce a sample looks the cache up at, by its sample index within its pixel.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LookupSchedule {
    /// From this sample on, no lookup at the first hit (depth 0): final gathering. 0: never.
    pub deeper_from: u32,
    /// From this sample on, no lookup at all: path tracing. 0: never.
    pub path_from: u32,
}

impl LookupSchedule {
    /// Whether sample `sample`'s hit at `depth` looks the cache up.
    #[inline]
    pub fn looks_up(&self, sample: u32, depth: u32) -> bool {
        if self.path_from > 0 && sample >= self.path_from {
            return false;
        }
        !(self.deeper_from > 0 && sample >= self.deeper_from && depth == 0)
    }
}

pub struct CacheLookup {
    pub cache: Arc<IrradianceCache>,
    pub schedule: LookupSchedule,
}

impl Stage<SceneResources> for CacheLookup {
    fn name(&self) -> &'static str {
        "cache_lookup"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(LIVE),
            u4(RAYS, "dir_tmax"),
            u4(SURFACE, "position"),
            u4(SURFACE, "shading_normal"),
            u1(SURFACE, "material"),
            u4(PATHS, "throughput"),
            u1(PATHS, "sample"),
            u1(PATHS, "depth"),
            // Texture coordinates of a textured material's hit.
            u1(HITS, "prim"),
            f2(HITS, "bary"),
        ]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![u4(PATHS, "radiance"), u1(CACHE_QUERIES, "miss")]
    }
    fn needed(&self, f: &SceneFeatures) -> Need {
        if f.has_diffuse || f.has_glossy {
            Need::Yes
        } else {
            Need::No("no material has a diffuse lobe: nothing to look up".into())
        }
    }
    fn describe(&self) -> String {
        let sch = self.schedule;
        let schedule = match (sch.deeper_from, sch.path_from) {
            (0, 0) => String::new(),
            (d, 0) => format!("; one bounce deeper from sample {d}"),
            (0, p) => format!("; path tracing from sample {p}"),
            (d, p) => format!("; one bounce deeper from sample {d}, path tracing from {p}"),
        };
        format!(
            "{}, {} records, a = {}{schedule}",
            self.cache.index.describe(),
            self.cache.records.len(),
            self.cache.params.accuracy
        )
    }

    /// cache_lookup.wgsl; the cache's tables are bound in group 1 after the scene's
    /// (kernels/src/gpu/cache.rs), so the driver uploads them with the scene.
    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(
            rayflow_pipeline::GpuKernel::new("cache_lookup", "cache_lookup_kernel", LIVE)
                .flag("CACHE_STAGE", true)
                .const_u32("DEEPER_FROM", self.schedule.deeper_from)
                .const_u32("PATH_FROM", self.schedule.path_from),
        )
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let res = ctx.res;
        let live = ctx.queue(LIVE)?;
        let dir = ctx.read::<Vec4>(RAYS, "dir_tmax")?;
        let pos = ctx.read::<Vec4>(SURFACE, "position")?;
        let ns = ctx.read::<Vec4>(SURFACE, "shading_normal")?;
        let mat = ctx.read::<u32>(SURFACE, "material")?;
        let thr = ctx.read::<Vec4>(PATHS, "throughput")?;
        let sample = ctx.read::<u32>(PATHS, "sample")?;
        let depth = ctx.read::<u32>(PATHS, "depth")?;
        let (live, dir, pos, ns, mat, thr) = (&*live, &*dir, &*pos, &*ns, &*mat, &*thr);
        let (sample, depth) = (&*sample, &*depth);
        let prim = ctx.read::<u32>(HITS, "prim")?;
        let bary = ctx.read::<glam::Vec2>(HITS, "bary")?;
        let (prim, bary) = (&*prim, &*bary);
        let scene = res.scene.as_ref();
        let schedule = self.schedule;
        let spread = res.pixel_spread();
        let mut rad = ctx.write::<Vec4>(PATHS, "radiance")?;
        let mut miss = ctx.write::<u32>(CACHE_QUERIES, "miss")?;
        let (rad, miss) = (Scatter::new(&mut rad), Scatter::new(&mut miss));
        let cache = self.cache.as_ref();
        let (lookups, misses) = live
            .par_iter()
            .with_min_len(64)
            .map(|&p| {
                let p = p as usize;
                let m = mat[p];
                // SAFETY: live queue indices are unique.
                unsafe { miss.set(p, 0) };
                if m == NO_MATERIAL {
                    return (0u64, 0u64);
                }
                let bsdf = &res.bsdfs[m as usize];
                if !matches!(bsdf.kind, MaterialKind::Diffuse | MaterialKind::Glossy) {
                    return (0, 0);
                }
                if !schedule.looks_up(sample[p], depth[p]) {
                    // SAFETY: as above.
                    unsafe { miss.set(p, NOT_LOOKED_UP) };
                    return (0, 0);
                }
                let wo = -dir[p].truncate();
                let mut n = ns[p].truncate();
                if n.dot(wo) < 0.0 {
                    n = -n;
                }
                match cache.lookup(pos[p].truncate(), n) {
                    Some(e) => {
                        // As shade reads it: a camera ray's footprint, level 0 after a bounce.
                        let lod = if depth[p] == 0 {
                            let t = pos[p].w;
                            crate::texture::lod_base(scene, prim[p], t, -wo, spread)
                        } else {
                            crate::texture::NO_FOOTPRINT
                        };
                        let kd = crate::texture::hit_kd(scene, bsdf, m, prim[p], bary[p], lod);
                        let l = thr[p].truncate() * kd * FRAC_1_PI * e.irradiance;
                        // SAFETY: as above.
                        unsafe { *rad.get_mut(p) += l.extend(0.0) };
                        (1, 0)
                    }
                    None => {
                        // SAFETY: as above.
                        unsafe { miss.set(p, 1) };
                        (1, 1)
                    }
                }
            })
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        ctx.count(COUNT_CACHE_LOOKUPS, lookups);
        ctx.count(COUNT_CACHE_MISSES, misses);
        Ok(())
    }
}
