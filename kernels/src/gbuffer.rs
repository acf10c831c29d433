//! gbuffer: the first hit of each pixel's camera ray, kept for cache placement and the
//! cache's lookup passes: position and the pixel's world-space footprint, shading and
//! geometric normals turned to face the camera, material.

use glam::{Vec3, Vec4};
use rayflow_accel::Hit;
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Scatter, Stage};
use rayflow_scenes::{MaterialKind, SceneFeatures};
use rayon::prelude::*;

use crate::resources::SceneResources;
use crate::slots::*;

/// Whether a G-buffer pixel of a material of `kind` may hold a cache record: the CPU twin of
/// gbuffer_usable.wgsl (diffuse and glossy surfaces; a mirror or glass takes no irradiance
/// from the cache).
pub fn usable_material(kind: MaterialKind) -> bool {
    matches!(kind, MaterialKind::Diffuse | MaterialKind::Glossy)
}

/// The per-pixel first hits of the G-buffer pass. A cache built on the GPU leaves them
/// there ([`GBuffer::size_only`]; `cache_build::gpu::GpuPasses::read_gbuffer` fetches them for tests
/// and the lookup-cost report), and `BuiltCache::gbuffer` is then empty but for its size.
pub struct GBuffer {
    pub width: u32,
    pub height: u32,
    pub position: Vec<Vec3>,
    pub footprint: Vec<f32>,
    pub shading_normal: Vec<Vec3>,
    pub geo_normal: Vec<Vec3>,
    /// Per pixel, the hit triangle's largest absolute vertex coordinate (the G-buffer's
    /// `geo_normal.w`): gather rays leaving the point offset by at least its ULPs.
    pub tri_scale: Vec<f32>,
    pub usable: Vec<bool>,
}

impl GBuffer {
    /// The gather point of pixel `px`: position (w: footprint), shading normal, geometric
    /// normal (w: the triangle's scale). The CPU twin of gather_points.wgsl.
    pub fn gather_point(&self, px: usize) -> [Vec4; 3] {
        [
            self.position[px].extend(self.footprint[px]),
            self.shading_normal[px].extend(0.0),
            self.geo_normal[px].extend(self.tri_scale[px]),
        ]
    }

    /// A G-buffer whose per-pixel columns stayed where its pass ran (on the GPU).
    pub fn size_only(width: u32, height: u32) -> GBuffer {
        GBuffer {
            width,
            height,
            position: Vec::new(),
            footprint: Vec::new(),
            shading_normal: Vec::new(),
            geo_normal: Vec::new(),
            tri_scale: Vec::new(),
            usable: Vec::new(),
        }
    }
}

pub struct GBufferStore;

impl Stage<SceneResources> for GBufferStore {
    fn name(&self) -> &'static str {
        "gbuffer"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(WORK),
            u4(RAYS, "dir_tmax"),
            f1(HITS, "t"),
            u1(HITS, "prim"),
            u4(SURFACE, "position"),
            u4(SURFACE, "geo_normal"),
            u4(SURFACE, "shading_normal"),
            u1(SURFACE, "material"),
            u1(PATHS, "pixel"),
        ]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            u4(GBUFFER, "position"),
            u4(GBUFFER, "shading_normal"),
            u4(GBUFFER, "geo_normal"),
            u1(GBUFFER, "material"),
        ]
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        "first hit per pixel: position + footprint, normals facing the camera, material".into()
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(rayflow_pipeline::GpuKernel::new(
            "gbuffer",
            "gbuffer_kernel",
            WORK,
        ))
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let cam = &ctx.res.camera;
        // World size of a pixel per unit distance along the ray.
        let angular = 2.0 * cam.tan_half_y / cam.height as f32;
        let n = ctx.queue(WORK)?.len();
        let dir = ctx.read::<Vec4>(RAYS, "dir_tmax")?;
        let t = ctx.read::<f32>(HITS, "t")?;
        let prim = ctx.read::<u32>(HITS, "prim")?;
        let pos = ctx.read::<Vec4>(SURFACE, "position")?;
        let ng = ctx.read::<Vec4>(SURFACE, "geo_normal")?;
        let ns = ctx.read::<Vec4>(SURFACE, "shading_normal")?;
        let mat = ctx.read::<u32>(SURFACE, "material")?;
        let pixel = ctx.read::<u32>(PATHS, "pixel")?;
        let (dir, t, prim, pos, ng, ns, mat, pixel) =
            (&*dir, &*t, &*prim, &*pos, &*ng, &*ns, &*mat, &*pixel);
        let mut gp = ctx.write::<Vec4>(GBUFFER, "position")?;
        let mut gs = ctx.write::<Vec4>(GBUFFER, "shading_normal")?;
        let mut gg = ctx.write::<Vec4>(GBUFFER, "geo_normal")?;
        let mut gm = ctx.write::<u32>(GBUFFER, "material")?;
        let (gp, gs, gg, gm) = (
            Scatter::new(&mut gp),
            Scatter::new(&mut gs),
            Scatter::new(&mut gg),
            Scatter::new(&mut gm),
        );
        (0..n).into_par_iter().with_min_len(256).for_each(|i| {
            let px = pixel[i] as usize;
            // SAFETY: one path per pixel in a G-buffer pass, so pixel indices are unique.
            unsafe {
                if prim[i] == Hit::MISS_PRIM || mat[i] == NO_MATERIAL {
                    gm.set(px, NO_MATERIAL);
                    gp.set(px, Vec4::ZERO);
                    return;
                }
                let wo = -dir[i].truncate();
                let mut s = ns[i].truncate();
                let mut g = ng[i].truncate();
                if g.dot(wo) < 0.0 {
                    g = -g;
                }
                if s.dot(wo) < 0.0 {
                    s = -s;
                }
                gp.set(px, pos[i].truncate().extend(t[i] * angular));
                gs.set(px, s.extend(0.0));
                gg.set(px, g.extend(ng[i].w));
                gm.set(px, mat[i]);
            }
        });
        Ok(())
    }
}
