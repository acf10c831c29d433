//! traverse: walk the accel structure for every live ray. `fused` (the paper's uber-kernel,
//! [`Traverse`]): the walk runs the watertight triangle tests itself and returns the closest
//! hit. `split` ([`TraverseSplit`], [`Requeue`], applied to a graph by [`crate::scheme::apply_scheme`]): traverse writes up to K
//! candidate leaves per ray into a leaf list, intersect tests them, unresolved rays return
//! to traverse.

use glam::{Vec2, Vec4};
use rayflow_accel::Ray;

use rayflow_pipeline::{CpuCtx, Need, PipelineError, Scatter, Stage};
use rayflow_scenes::SceneFeatures;
use rayon::prelude::*;

use crate::resources::SceneResources;
use crate::slots::*;

pub struct Traverse;

impl Stage<SceneResources> for Traverse {
    fn name(&self) -> &'static str {
        "traverse"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(LIVE),
            u4(RAYS, "origin_tmin"),
            u4(RAYS, "dir_tmax"),
            f1(PATHS, "time"),
        ]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![f1(HITS, "t"), u1(HITS, "prim"), f2(HITS, "bary")]
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        "fused: closest hit with watertight triangle tests".into()
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(rayflow_pipeline::GpuKernel::new("traverse", "traverse_kernel", LIVE).persistent())
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let live = ctx.queue(LIVE)?.to_vec();
        closest_hits(ctx, &live)?;
        ctx.count(COUNT_RAYS, live.len() as u64);
        Ok(())
    }
}

/// The closest hit of every ray `items` names (the CPU body of both schemes).
fn closest_hits(ctx: &CpuCtx<'_, SceneResources>, items: &[u32]) -> Result<(), PipelineError> {
    let accel = ctx.res.accel.as_ref();
    let scene = ctx.res.scene.as_ref();
    let cutouts = crate::cutout::scene_has_cutouts(scene);
    let org = ctx.read::<Vec4>(RAYS, "origin_tmin")?;
    let dir = ctx.read::<Vec4>(RAYS, "dir_tmax")?;
    let time = ctx.read::<f32>(PATHS, "time")?;
    let (org, dir, time) = (&*org, &*dir, &*time);
    let mut t = ctx.write::<f32>(HITS, "t")?;
    let mut prim = ctx.write::<u32>(HITS, "prim")?;
    let mut bary = ctx.write::<Vec2>(HITS, "bary")?;
    let (t, prim, bary) = (
        Scatter::new(&mut t),
        Scatter::new(&mut prim),
        Scatter::new(&mut bary),
    );
    items.par_iter().with_min_len(64).for_each(|&p| {
        let p = p as usize;
        let (o, d) = (org[p], dir[p]);
        let ray = Ray {
            origin: o.truncate(),
            tmin: o.w,
            dir: d.truncate(),
            tmax: d.w,
        };
        // The path's shutter time; a static accel ignores it (motion.rs).
        let h = if cutouts {
            crate::cutout::closest_opaque(accel, scene, &ray, time[p])
        } else {
            accel.intersect_at(&ray, time[p])
        };
        // SAFETY: queue indices are unique.
        unsafe {
            t.set(p, h.t);
            prim.set(p, h.prim);
            bary.set(p, Vec2::new(h.u, h.v));
        }
    });
    Ok(())
}

/// traverse, `split` scheme: walk the accel until up to `leaf_list` candidate leaves are
/// collected, save the walk, hand the leaf list to intersect (queue `leaf_queue`); a ray
/// whose walk is unfinished comes back through requeue with its walk restored. On the GPU
/// a round is one traverse/intersect pass of the bounce loop, so an unresolved ray costs
/// loop iterations, not a loop of its own. On the CPU the accel's walk cannot be saved, so
/// one round walks to the end (the list is unbounded) and every ray resolves at once: the
/// same closest hit, the same queues downstream.
pub struct TraverseSplit {
    pub leaf_list: u32,
}

impl Stage<SceneResources> for TraverseSplit {
    fn name(&self) -> &'static str {
        "traverse"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(LIVE),
            u4(RAYS, "origin_tmin"),
            u4(RAYS, "dir_tmax"),
            f1(PATHS, "time"),
            f1(HITS, "t"),
            u1(HITS, "prim"),
        ]
    }
    /// The saved walk is read back by traverse itself on the ray's next round: declared as
    /// written only (a write declares read access too), as no other stage touches it.
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            f1(HITS, "t"),
            u1(HITS, "prim"),
            f2(HITS, "bary"),
            u1(WALKS, "words"),
            u1(LEAVES, "words"),
            u1(TRAV, "leaf_count"),
            queue(LEAF_QUEUE),
        ]
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        format!(
            "split: up to K={} candidate leaves per ray into the leaf list, walk saved",
            self.leaf_list
        )
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(
            rayflow_pipeline::GpuKernel::new("traverse", "traverse_split_kernel", LIVE)
                .flag("SPLIT", true)
                .const_u32("LEAF_K", self.leaf_list)
                .persistent(),
        )
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let live: Vec<u32> = ctx
            .queue(LIVE)?
            .iter()
            .map(|&i| i & !split::CONTINUE)
            .collect();
        closest_hits(ctx, &live)?;
        {
            let mut lc = ctx.write::<u32>(TRAV, "leaf_count")?;
            for &p in &live {
                lc[p as usize] = split::WALK_DONE;
            }
        }
        ctx.set_queue(LEAF_QUEUE, &live)?;
        ctx.count(COUNT_RAYS, live.len() as u64);
        Ok(())
    }
}

/// requeue (split scheme): the rays whose walk is unfinished join the next bounce's rays in
/// the live queue, marked to restore their walk. It runs right after material, which also
/// appends to the live queue; the executor flips the queue once, after requeue.
pub struct Requeue;

impl Stage<SceneResources> for Requeue {
    fn name(&self) -> &'static str {
        "requeue"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![queue(TRAV_PENDING)]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![queue(LIVE)]
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        "split: unresolved rays back to traverse".into()
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(
            rayflow_pipeline::GpuKernel::new("traverse", "requeue_kernel", TRAV_PENDING)
                .flag("REQUEUE", true)
                // With the walk it hands rays back to.
                .persistent(),
        )
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let pending = ctx.queue(TRAV_PENDING)?;
        if pending.is_empty() {
            return Ok(());
        }
        let mut live: Vec<u32> = ctx.queue(LIVE)?.to_vec();
        live.extend(pending.iter().map(|&p| p | split::CONTINUE));
        drop(pending);
        ctx.set_queue(LIVE, &live)?;
        ctx.set_queue(TRAV_PENDING, &[])
    }
}
