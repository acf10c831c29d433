//! miss_log: records where the cache lookup missed (position, normals, the pixel footprint
//! there) so the hybrid driver can turn the misses of a pass into the records of the next
//! cache pass (batched insertion). Runs after cache_lookup only in the hybrid's miss
//! passes; the final render does not log.

use std::collections::HashSet;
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
