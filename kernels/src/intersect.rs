//! intersect: resolve hits into surface records (position from barycentrics, geometric and
//! shading normals, material). In the fused scheme ([`Intersect`]) the triangle tests ran
//! inside traverse and only the hit attributes are computed here, once, for all later
//! stages; in the split scheme ([`IntersectSplit`]) this stage tests the leaf list first.

use glam::{Vec2, Vec4};
use rayflow_accel::Hit;
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Scatter, Stage};
use rayflow_scenes::SceneFeatures;
use rayon::prelude::*;

use crate::resources::SceneResources;
use crate::slots::*;
use crate::surface::tri_scale;

pub struct Intersect;

impl Stage<SceneResources> for Intersect {
    fn name(&self) -> &'static str {
        "intersect"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(LIVE),
            f1(HITS, "t"),
            u1(HITS, "prim"),
            f2(HITS, "bary"),
            f1(PATHS, "time"),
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
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        "hit attributes (triangle tests fused into traverse)".into()
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(rayflow_pipeline::GpuKernel::new("intersect", "intersect_kernel", LIVE).persistent())
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let live = ctx.queue(LIVE)?.to_vec();
        surfaces(ctx, &live)
    }
}

/// Surface records of the hits of the rays `items` names (the CPU body of both schemes).
fn surfaces(ctx: &CpuCtx<'_, SceneResources>, items: &[u32]) -> Result<(), PipelineError> {
    let scene = ctx.res.scene.as_ref();
    let t = ctx.read::<f32>(HITS, "t")?;
    let prim = ctx.read::<u32>(HITS, "prim")?;
    let bary = ctx.read::<Vec2>(HITS, "bary")?;
    let time = ctx.read::<f32>(PATHS, "time")?;
    let (t, prim, bary, time) = (&*t, &*prim, &*bary, &*time);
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
    items.par_iter().with_min_len(256).for_each(|&p| {
        let p = p as usize;
        // SAFETY: queue indices are unique.
        unsafe {
            if prim[p] == Hit::MISS_PRIM {
                mat.set(p, NO_MATERIAL);
                return;
            }
            // A moving instance's triangle at the path's time (motion.rs); every other
            // triangle exactly as surface_at gives it.
            let (x, g, s, m) =
                crate::motion::surface_at_time(scene, prim[p], bary[p].x, bary[p].y, time[p]);
            let s = crate::texture::normal_mapped(scene, m, prim[p], bary[p], s);
            pos.set(p, x.extend(t[p]));
            ng.set(p, g.extend(tri_scale(scene, prim[p])));
            ns.set(p, s.extend(0.0));
            mat.set(p, m);
        }
    });
    Ok(())
}

/// intersect, `split` scheme: test the leaf list traverse wrote against the ray, lower its
/// tmax; a ray whose walk has ended is resolved (surface record, into the live queue for
/// shadow, shade and material), the others go to `trav_pending` and back to traverse. On
/// the CPU traverse resolved every ray already (see
/// [`TraverseSplit`](crate::traverse::TraverseSplit)): only the surface records are left.
pub struct IntersectSplit {
    pub leaf_list: u32,
}

impl Stage<SceneResources> for IntersectSplit {
    fn name(&self) -> &'static str {
        "intersect"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(LEAF_QUEUE),
            u4(RAYS, "origin_tmin"),
            u4(RAYS, "dir_tmax"),
            f1(HITS, "t"),
            u1(HITS, "prim"),
            f2(HITS, "bary"),
            f1(PATHS, "time"),
            u1(LEAVES, "words"),
            u1(TRAV, "leaf_count"),
        ]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            f1(HITS, "t"),
            u1(HITS, "prim"),
            f2(HITS, "bary"),
            u4(SURFACE, "position"),
            u4(SURFACE, "geo_normal"),
            u4(SURFACE, "shading_normal"),
            u1(SURFACE, "material"),
            queue(LIVE),
            queue(TRAV_PENDING),
        ]
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        "split: watertight tests over the leaf list; resolved rays get hit attributes".into()
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(
            rayflow_pipeline::GpuKernel::new("intersect", "intersect_split_kernel", LEAF_QUEUE)
                .flag("SPLIT", true)
                .const_u32("LEAF_K", self.leaf_list)
                .persistent(),
        )
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let rays = ctx.queue(LEAF_QUEUE)?.to_vec();
        surfaces(ctx, &rays)?;
        ctx.set_queue(LIVE, &rays)?;
        ctx.set_queue(TRAV_PENDING, &[])
    }
}
