//! raygen: camera rays for the work items of a batch (pinhole or thin lens), and each
//! path's shutter time.

use glam::Vec4;
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Stage};
use rayflow_scenes::SceneFeatures;
use rayon::prelude::*;

use crate::frame::NO_NORMAL;
use crate::motion::shutter_time;
use crate::resources::SceneResources;
use crate::sampler::{Sampler, DIM_TIME, SET_CAMERA};
use crate::slots::*;

pub struct Raygen {
    pub thin_lens: bool,
    /// Moving instances under an open shutter: each path draws its time (dimension
    /// `DIM_TIME`, so a static scene's sample sequences stay as they were); otherwise every
    /// path gets the shutter-open time without a draw.
    pub motion: bool,
    /// Instances in the scene: the accel is two-level (for `describe`).
    pub instances: usize,
}

impl Raygen {
    pub fn for_scene(features: &SceneFeatures) -> Raygen {
        Raygen {
            thin_lens: features.has_aperture,
            motion: features.has_motion,
            instances: features.instances,
        }
    }
}

impl Stage<SceneResources> for Raygen {
    fn name(&self) -> &'static str {
        "raygen"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![queue(WORK), u1(WORK, "sample")]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        path_start_writes()
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        let lens = if self.thin_lens {
            "thin lens"
        } else {
            "pinhole (aperture 0)"
        };
        let time = match (self.motion, self.instances) {
            (true, n) => format!("shutter time per path, two-level accel over {n} instances"),
            (false, 0) => "no motion: no time sampling, flat accel".into(),
            (false, n) => {
                format!("no motion: no time sampling, two-level accel over {n} static instances")
            }
        };
        format!("{lens}; {time}")
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(
            rayflow_pipeline::GpuKernel::new("raygen", "raygen_kernel", WORK)
                .flag("THIN_LENS", self.thin_lens)
                .flag("MOTION", self.motion),
        )
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let res = ctx.res;
        let cam = &res.camera;
        let n = {
            let work = ctx.queue(WORK)?;
            let samples = ctx.read::<u32>(WORK, "sample")?;
            let (work, samples) = (&*work, &*samples);
            let mut org = ctx.write::<Vec4>(RAYS, "origin_tmin")?;
            let mut dir = ctx.write::<Vec4>(RAYS, "dir_tmax")?;
            let mut thr = ctx.write::<Vec4>(PATHS, "throughput")?;
            let mut eta = ctx.write::<f32>(PATHS, "eta_scale")?;
            let mut rad = ctx.write::<Vec4>(PATHS, "radiance")?;
            let mut pix = ctx.write::<u32>(PATHS, "pixel")?;
            let mut smp = ctx.write::<u32>(PATHS, "sample")?;
            let mut depth = ctx.write::<u32>(PATHS, "depth")?;
            let mut fl = ctx.write::<u32>(PATHS, "flags")?;
            let mut pdf = ctx.write::<f32>(PATHS, "bsdf_pdf")?;
            let mut time = ctx.write::<f32>(PATHS, "time")?;
            let mut prev_n = ctx.write::<u32>(PATHS, "prev_normal")?;
            let n = work.len();
            let thin = self.thin_lens;
            let (motion, shutter) = (self.motion, res.scene.camera.shutter);
            (
                &mut org[..n],
                &mut dir[..n],
                &mut thr[..n],
                &mut eta[..n],
                &mut rad[..n],
                &mut pix[..n],
                &mut smp[..n],
                &mut depth[..n],
                &mut fl[..n],
                &mut pdf[..n],
                &mut time[..n],
                &mut prev_n[..n],
            )
                .into_par_iter()
                .with_min_len(256)
                .enumerate()
                .for_each(|(i, (o, d, t, es, r, p, s, dp, f, pd, tm, pn))| {
                    let pixel = work[i];
                    let sample = samples[i];
                    let (px, py) = (pixel % cam.width, pixel / cam.width);
                    let sampler = Sampler::new(res.settings.sampler, pixel, res.settings.seed);
                    let u = sampler.get4(sample, SET_CAMERA);
                    let jitter = [u[0], u[1]];
                    let (origin, direction) = if thin {
                        cam.thin_lens_ray(px, py, jitter, [u[2], u[3]])
                    } else {
                        cam.pinhole_ray(px, py, jitter)
                    };
                    *o = origin.extend(0.0);
                    *d = direction.extend(f32::INFINITY);
                    *t = Vec4::ONE;
                    *es = 1.0;
                    *r = Vec4::ZERO;
                    *p = pixel;
                    *s = sample;
                    *dp = 0;
                    *f = 0;
                    *pd = 0.0;
                    // A camera ray leaves no surface: light selection had no normal.
                    *pn = NO_NORMAL;
                    *tm = if motion {
                        shutter_time(shutter, sampler.get(sample, DIM_TIME))
                    } else {
                        shutter[0]
                    };
                });
            n
        };
        let live: Vec<u32> = (0..n as u32).collect();
        ctx.set_queue(LIVE, &live)?;
        ctx.count(COUNT_PATHS, n as u64);
        Ok(())
    }
}
