//! traverse: walk the accel structure for every live ray. On the CPU this is the fused
//! scheme (the paper's uber-kernel): the accel's traversal runs the watertight triangle
//! tests itself and returns the closest hit.

use glam::{Vec2, Vec4};
use rayflow_accel::Ray;
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Scatter, Stage, StageKind, Variant};
use rayflow_scenes::SceneFeatures;
use rayon::prelude::*;

use crate::resources::SceneResources;
use crate::slots::*;

pub struct Traverse;

impl Stage<SceneResources> for Traverse {
    fn name(&self) -> &'static str {
        "traverse"
    }
    fn kind(&self) -> StageKind {
        StageKind::Traverse
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![queue(LIVE), u4(RAYS, "origin_tmin"), u4(RAYS, "dir_tmax")]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![f1(HITS, "t"), u1(HITS, "prim"), f2(HITS, "bary")]
    }
    fn needed(&self, _: &SceneFeatures, _: &Variant) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        "fused: closest hit with watertight triangle tests".into()
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(rayflow_pipeline::GpuKernel::new(
            "traverse",
            "traverse_kernel",
            LIVE,
        ))
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let accel = ctx.res.accel.as_ref();
        let live = ctx.queue(LIVE)?;
        let org = ctx.read::<Vec4>(RAYS, "origin_tmin")?;
        let dir = ctx.read::<Vec4>(RAYS, "dir_tmax")?;
        let (live, org, dir) = (&*live, &*org, &*dir);
        let mut t = ctx.write::<f32>(HITS, "t")?;
        let mut prim = ctx.write::<u32>(HITS, "prim")?;
        let mut bary = ctx.write::<Vec2>(HITS, "bary")?;
        let (t, prim, bary) = (
            Scatter::new(&mut t),
            Scatter::new(&mut prim),
            Scatter::new(&mut bary),
        );
        live.par_iter().with_min_len(64).for_each(|&p| {
            let p = p as usize;
            let (o, d) = (org[p], dir[p]);
            let ray = Ray {
                origin: o.truncate(),
                tmin: o.w,
                dir: d.truncate(),
                tmax: d.w,
            };
            let h = accel.intersect(&ray);
            // SAFETY: live queue indices are unique.
            unsafe {
                t.set(p, h.t);
                prim.set(p, h.prim);
                bary.set(p, Vec2::new(h.u, h.v));
            }
        });
        ctx.count(COUNT_RAYS, live.len() as u64);
        Ok(())
    }
}
