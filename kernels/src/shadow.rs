//! shadow: light samples at every live non-specular hit (several per shading point for soft
//! shadows) and their occlusion by any-hit rays.

use glam::{Vec3, Vec4};
use rayflow_accel::{offset_ray_origin_tri, Ray};
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Stage};
use rayflow_scenes::SceneFeatures;
use rayon::prelude::*;

use crate::frame::selection_normal;
use crate::resources::SceneResources;
use crate::sampler::{light_set, Sampler};
use crate::slots::*;

pub struct Shadow {
    pub rays_per_point: u32,
}

/// Fraction of the light distance a shadow ray stops short by, so that it does not find the
/// emitter it aims at (relative, so independent of scene scale).
pub const SHADOW_TMAX_SCALE: f32 = 1.0 - 1e-4;

impl Stage<SceneResources> for Shadow {
    fn name(&self) -> &'static str {
        "shadow"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(LIVE),
            u4(RAYS, "dir_tmax"),
            u4(SURFACE, "position"),
            u4(SURFACE, "geo_normal"),
            u4(SURFACE, "shading_normal"),
            u1(SURFACE, "material"),
            u1(PATHS, "pixel"),
            u1(PATHS, "sample"),
            u1(PATHS, "depth"),
            f1(PATHS, "time"),
        ]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            u4(SHADOW_RAYS, "origin_tmin"),
            u4(SHADOW_RAYS, "dir_tmax"),
            u4(SHADOW_RAYS, "light"),
            u1(SHADOW_RAYS, "occluded"),
        ]
    }
    fn needed(&self, f: &SceneFeatures) -> Need {
        if f.emissive_triangles == 0 && f.delta_lights() == 0 && !f.has_environment {
            Need::No(
                "the scene has no emitters, no point, spot or directional lights and no \
                 environment: nothing to sample"
                    .into(),
            )
        } else {
            Need::Yes
        }
    }
    fn describe(&self) -> String {
        format!(
            "{} shadow ray{} per shading point, any-hit",
            self.rays_per_point,
            if self.rays_per_point == 1 { "" } else { "s" }
        )
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(
            rayflow_pipeline::GpuKernel::new("shadow", "shadow_kernel", LIVE)
                .const_u32("SHADOW_RAYS", self.rays_per_point)
                .persistent(),
        )
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let res = ctx.res;
        let scene = res.scene.as_ref();
        let s_count = self.rays_per_point as usize;
        let cutouts = crate::cutout::scene_has_cutouts(scene);
        let live = ctx.queue(LIVE)?;
        let rdir = ctx.read::<Vec4>(RAYS, "dir_tmax")?;
        let pos = ctx.read::<Vec4>(SURFACE, "position")?;
        let ng = ctx.read::<Vec4>(SURFACE, "geo_normal")?;
        let ns = ctx.read::<Vec4>(SURFACE, "shading_normal")?;
        let mat = ctx.read::<u32>(SURFACE, "material")?;
        let pixel = ctx.read::<u32>(PATHS, "pixel")?;
        let sample = ctx.read::<u32>(PATHS, "sample")?;
        let depth = ctx.read::<u32>(PATHS, "depth")?;
        let time = ctx.read::<f32>(PATHS, "time")?;
        let (live, rdir, pos, ng, ns, mat, pixel, sample, depth, time) = (
            &*live, &*rdir, &*pos, &*ng, &*ns, &*mat, &*pixel, &*sample, &*depth, &*time,
        );
        let mut so = ctx.write::<Vec4>(SHADOW_RAYS, "origin_tmin")?;
        let mut sd = ctx.write::<Vec4>(SHADOW_RAYS, "dir_tmax")?;
        let mut sl = ctx.write::<Vec4>(SHADOW_RAYS, "light")?;
        let mut socc = ctx.write::<u32>(SHADOW_RAYS, "occluded")?;
        let (so, sd, sl, socc) = (
            rayflow_pipeline::Scatter::new(&mut so),
            rayflow_pipeline::Scatter::new(&mut sd),
            rayflow_pipeline::Scatter::new(&mut sl),
            rayflow_pipeline::Scatter::new(&mut socc),
        );
        let traced: u64 = live
            .par_iter()
            .with_min_len(64)
            .map(|&p| {
                let p = p as usize;
                let m = mat[p];
                let usable = m != NO_MATERIAL && !res.bsdfs[m as usize].is_delta();
                let mut traced = 0u64;
                let x = pos[p].truncate();
                let wo = -rdir[p].truncate();
                let n = ng[p].truncate();
                let n_front = if n.dot(wo) < 0.0 { -n } else { n };
                // The receiver normal of light selection: the shading normal as material
                // packs it into the path's prev_normal, so that the MIS pmf at an emitter
                // hit of the next bounce is the one drawn with here.
                let n_sel = if usable {
                    selection_normal(ns[p].truncate())
                } else {
                    Vec3::ZERO
                };
                let sampler = Sampler::new(res.settings.sampler, pixel[p], res.settings.seed);
                for s in 0..s_count {
                    let k = p * s_count + s;
                    let index = sample[p]
                        .wrapping_mul(s_count as u32)
                        .wrapping_add(s as u32);
                    let mut occluded = 1u32;
                    let mut light = Vec4::ZERO;
                    let mut origin = Vec4::ZERO;
                    let mut dir = Vec4::ZERO;
                    if usable {
                        let u = sampler.get4(index, light_set(depth[p]));
                        if let Some(ls) = res.lights.sample(scene, x, n_sel, u[0], [u[1], u[2]]) {
                            // Reflection only: the light must be on wo's side of the surface.
                            if ls.wi.dot(n_front) > 0.0 {
                                let o = offset_ray_origin_tri(x, n_front, ng[p].w);
                                // The environment and directional lights lie beyond
                                // everything: their rays are unbounded.
                                let (wi, dist, tmax) = if ls.dist.is_infinite() {
                                    (ls.wi, 1.0, f32::INFINITY)
                                } else {
                                    let d: Vec3 = ls.point - o;
                                    let dist = d.length();
                                    (d / dist, dist, dist * SHADOW_TMAX_SCALE)
                                };
                                if dist > 0.0 && dist.is_finite() {
                                    let ray = Ray {
                                        origin: o,
                                        tmin: 0.0,
                                        dir: wi,
                                        tmax,
                                    };
                                    // At the path's time; a static accel ignores it.
                                    occluded = if cutouts {
                                        crate::cutout::occluded_opaque(
                                            res.accel.as_ref(),
                                            scene,
                                            &ray,
                                            time[p],
                                        )
                                    } else {
                                        res.accel.occluded_at(&ray, time[p])
                                    } as u32;
                                    traced += 1;
                                    origin = o.extend(0.0);
                                    dir = wi.extend(ray.tmax);
                                    light = ls.radiance.extend(if ls.delta { 0.0 } else { ls.pdf });
                                }
                            }
                        }
                    }
                    // SAFETY: k = p*S + s is unique for unique p.
                    unsafe {
                        so.set(k, origin);
                        sd.set(k, dir);
                        sl.set(k, light);
                        socc.set(k, occluded);
                    }
                }
                traced
            })
            .sum();
        ctx.count(COUNT_RAYS, traced);
        ctx.count(COUNT_SHADOW_RAYS, traced);
        Ok(())
    }
}
