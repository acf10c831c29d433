//! intersect: resolve hits into surface records (position from barycentrics, geometric and
//! shading normals, material). In the fused scheme the triangle tests ran inside traverse;
//! here only the hit attributes are computed, once, for all later stages.

use glam::{Vec2, Vec3, Vec4};
use rayflow_accel::Hit;
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Scatter, Stage, StageKind, Variant};
use rayflow_scenes::{Scene, SceneFeatures};
use rayon::prelude::*;

use crate::resources::SceneResources;
use crate::slots::*;

pub struct Intersect;

/// Material id written for a ray that hit nothing.
pub const NO_MATERIAL: u32 = u32::MAX;

/// Surface attributes of triangle `prim` at barycentrics (u, v).
#[inline]
pub fn surface_at(scene: &Scene, prim: u32, u: f32, v: f32) -> (Vec3, Vec3, Vec3, u32) {
    let g = &scene.geometry;
    let tri = g.triangles[prim as usize];
    let [a, b, c] = [tri[0], tri[1], tri[2]].map(|k| g.positions[k as usize]);
    let w = 1.0 - u - v;
    let p = a * w + b * u + c * v;
    let ng = (b - a).cross(c - a).normalize_or_zero();
    let ns = if g.normals.is_empty() {
        ng
    } else {
        let [na, nb, nc] = [tri[0], tri[1], tri[2]].map(|k| g.normals[k as usize]);
        let n = (na * w + nb * u + nc * v).normalize_or_zero();
        if n == Vec3::ZERO {
            ng
        } else {
            n
        }
    };
    (p, ng, ns, g.tri_material[prim as usize])
}

impl Stage<SceneResources> for Intersect {
    fn name(&self) -> &'static str {
        "intersect"
    }
    fn kind(&self) -> StageKind {
        StageKind::Intersect
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(LIVE),
            f1(HITS, "t"),
            u1(HITS, "prim"),
            f2(HITS, "bary"),
        ]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            u4(SURFACE, "position"),
            u4(SURFACE, "geo_normal"),
            u4(SURFACE, "shading_normal"),
            u1(SURFACE, "material"),
        ]
    }
    fn needed(&self, _: &SceneFeatures, _: &Variant) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        "hit attributes (triangle tests fused into traverse)".into()
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(rayflow_pipeline::GpuKernel::new(
            "intersect",
            "intersect_kernel",
            LIVE,
        ))
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let scene = ctx.res.scene.as_ref();
        let live = ctx.queue(LIVE)?;
        let t = ctx.read::<f32>(HITS, "t")?;
        let prim = ctx.read::<u32>(HITS, "prim")?;
        let bary = ctx.read::<Vec2>(HITS, "bary")?;
        let (live, t, prim, bary) = (&*live, &*t, &*prim, &*bary);
        let mut pos = ctx.write::<Vec4>(SURFACE, "position")?;
        let mut ng = ctx.write::<Vec4>(SURFACE, "geo_normal")?;
        let mut ns = ctx.write::<Vec4>(SURFACE, "shading_normal")?;
        let mut mat = ctx.write::<u32>(SURFACE, "material")?;
        let (pos, ng, ns, mat) = (
            Scatter::new(&mut pos),
            Scatter::new(&mut ng),
            Scatter::new(&mut ns),
            Scatter::new(&mut mat),
        );
        live.par_iter().with_min_len(256).for_each(|&p| {
            let p = p as usize;
            // SAFETY: live queue indices are unique.
            unsafe {
                if prim[p] == Hit::MISS_PRIM {
                    mat.set(p, NO_MATERIAL);
                    return;
                }
                let (x, g, s, m) = surface_at(scene, prim[p], bary[p].x, bary[p].y);
                pos.set(p, x.extend(t[p]));
                ng.set(p, g.extend(0.0));
                ns.set(p, s.extend(0.0));
                mat.set(p, m);
            }
        });
        Ok(())
    }
}
