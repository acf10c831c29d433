//! miss_log: records where the cache lookup missed (position, normals, the pixel footprint
//! there) so the hybrid driver can turn the misses of a pass into the records of the next
//! cache pass (batched insertion). Runs after cache_lookup only in the hybrid's miss
//! passes; the final render does not log.

use std::sync::{Arc, Mutex};

use glam::{Vec3, Vec4};
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Stage};
use rayflow_scenes::SceneFeatures;
use rayon::prelude::*;

use crate::resources::SceneResources;
use crate::slots::*;

/// A hit where the lookup found no valid record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MissPoint {
    pub position: Vec3,
    /// Shading normal on the side the ray came from.
    pub shading_normal: Vec3,
    /// Geometric normal on the same side.
    pub geo_normal: Vec3,
    /// The hit triangle's largest absolute vertex coordinate (intersect's `tri_scale`), for
    /// the offset of the gather rays a record here spawns.
    pub tri_scale: f32,
    /// World size of a pixel at the point's distance from the eye (a lower bound of the
    /// footprint seen along a reflected path, which is longer).
    pub footprint: f32,
}

pub struct MissLog {
    pub log: Arc<Mutex<Vec<MissPoint>>>,
}

impl Stage<SceneResources> for MissLog {
    fn name(&self) -> &'static str {
        "miss_log"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(LIVE),
            u4(RAYS, "dir_tmax"),
            u4(SURFACE, "position"),
            u4(SURFACE, "geo_normal"),
            u4(SURFACE, "shading_normal"),
            u1(SURFACE, "material"),
            u1(CACHE_QUERIES, "miss"),
        ]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        Vec::new()
    }
    fn needed(&self, f: &SceneFeatures) -> Need {
        if f.has_diffuse || f.has_glossy {
            Need::Yes
        } else {
            Need::No("no material has a diffuse lobe: no lookups to miss".into())
        }
    }
    fn describe(&self) -> String {
        "logs cache misses for the next cache pass".into()
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let cam = &ctx.res.camera;
        let angular = 2.0 * cam.tan_half_y / cam.height as f32;
        let live = ctx.queue(LIVE)?;
        let dir = ctx.read::<Vec4>(RAYS, "dir_tmax")?;
        let pos = ctx.read::<Vec4>(SURFACE, "position")?;
        let ng = ctx.read::<Vec4>(SURFACE, "geo_normal")?;
        let ns = ctx.read::<Vec4>(SURFACE, "shading_normal")?;
        let mat = ctx.read::<u32>(SURFACE, "material")?;
        let miss = ctx.read::<u32>(CACHE_QUERIES, "miss")?;
        let (live, dir, pos, ng, ns, mat, miss) = (&*live, &*dir, &*pos, &*ng, &*ns, &*mat, &*miss);
        let found: Vec<MissPoint> = live
            .par_iter()
            .with_min_len(256)
            .filter_map(|&p| {
                let p = p as usize;
                if miss[p] != 1 || mat[p] == NO_MATERIAL {
                    return None;
                }
                let wo = -dir[p].truncate();
                let x = pos[p].truncate();
                let mut s = ns[p].truncate();
                let mut g = ng[p].truncate();
                if s.dot(wo) < 0.0 {
                    s = -s;
                }
                if g.dot(wo) < 0.0 {
                    g = -g;
                }
                let footprint = (x - cam.eye).length() * angular;
                (x.is_finite() && footprint > 0.0).then_some(MissPoint {
                    position: x,
                    shading_normal: s,
                    geo_normal: g,
                    tri_scale: ng[p].w,
                    footprint,
                })
            })
            .collect();
        if !found.is_empty() {
            let mut log = self.log.lock().map_err(|_| PipelineError::Kernel {
                stage: "miss_log".into(),
                msg: "the miss log's lock was poisoned by a panic".into(),
            })?;
            log.extend(found);
        }
        Ok(())
    }
}
