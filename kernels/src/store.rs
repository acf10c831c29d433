//! store: accumulate finished paths into the film: per-pixel sum, odd- and even-sample sums,
//! count. Non-finite samples are counted and dropped, never added.

use glam::Vec4;
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Stage};
use rayflow_scenes::SceneFeatures;

use crate::resources::SceneResources;
use crate::slots::*;

pub struct Store;

impl Stage<SceneResources> for Store {
    fn name(&self) -> &'static str {
        "store"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(WORK),
            u4(PATHS, "radiance"),
            u1(PATHS, "pixel"),
            u1(PATHS, "sample"),
        ]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            u4(FILM, "sum"),
            u4(FILM, "sum_odd"),
            u4(FILM, "sum_even"),
            u1(FILM, "count"),
        ]
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        "sum, odd/even sums, count; box filter of one pixel".into()
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(rayflow_pipeline::GpuKernel::new(
            "store",
            "store_kernel",
            WORK,
        ))
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let n = ctx.queue(WORK)?.len();
        let rad = ctx.read::<Vec4>(PATHS, "radiance")?;
        let pixel = ctx.read::<u32>(PATHS, "pixel")?;
        let sample = ctx.read::<u32>(PATHS, "sample")?;
        let mut sum = ctx.write::<Vec4>(FILM, "sum")?;
        let mut odd = ctx.write::<Vec4>(FILM, "sum_odd")?;
        let mut even = ctx.write::<Vec4>(FILM, "sum_even")?;
        let mut count = ctx.write::<u32>(FILM, "count")?;
        // Sequential in pool order: a pixel's samples are added in a fixed order, so the
        // image is bit-identical whatever the thread count.
        let mut bad = 0u64;
        for i in 0..n {
            let l = rad[i];
            if !l.is_finite() {
                bad += 1;
                continue;
            }
            let px = pixel[i] as usize;
            sum[px] += l;
            if sample[i] & 1 == 1 {
                odd[px] += l;
            } else {
                even[px] += l;
            }
            count[px] += 1;
        }
        ctx.count(COUNT_BAD_SAMPLES, bad);
        Ok(())
    }
}
