//! material: sample the BSDF at each live hit, update throughput, apply Russian roulette,
//! write the next bounce's rays, and compact the live queue (the bounce loop's back edge).

use glam::{Vec3, Vec4};
use rayflow_accel::offset_ray_origin_tri;
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Scatter, Stage, StageKind, Variant};
use rayflow_scenes::{MaterialKind, SceneFeatures};
use rayon::prelude::*;

use crate::frame::{pack_normal, Frame};
use crate::hybrid::{continuation, Continuation};
use crate::resources::SceneResources;
use crate::sampler::{bsdf_set, Sampler};
use crate::slots::*;

pub struct Material {
    pub rr: bool,
    pub rr_start_depth: u32,
    pub max_depth: u32,
    pub lobes: String,
    /// Hybrid integrator: continue as [`crate::hybrid::continuation`] says from the cache
    /// lookup's miss flag (a diffuse cache hit ends the path, a glossy one continues
    /// through its glossy lobe only).
    pub hybrid: bool,
}

impl Material {
    pub fn for_scene(f: &SceneFeatures, v: &Variant) -> Material {
        let mut lobes = Vec::new();
        if f.has_diffuse {
            lobes.push("lambert");
        }
        if f.has_glossy {
            lobes.push("ggx glossy");
        }
        if f.has_mirror {
            lobes.push("mirror");
        }
        if f.has_dielectric {
            lobes.push("dielectric");
        }
        Material {
            rr: v.path.rr,
            rr_start_depth: v.path.rr_start_depth,
            max_depth: v.path.max_depth,
            lobes: lobes.join("+"),
            hybrid: v.integrator == "hybrid" && (f.has_diffuse || f.has_glossy),
        }
    }
}

/// Probability that a path survives roulette: its throughput's largest channel, capped.
#[inline]
pub fn survival_probability(throughput: Vec3) -> f32 {
    throughput.max_element().min(0.95)
}

impl Stage<SceneResources> for Material {
    fn name(&self) -> &'static str {
        "material"
    }
    fn kind(&self) -> StageKind {
        StageKind::Material
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        let mut r = vec![
            queue(LIVE),
            u4(RAYS, "dir_tmax"),
            u4(SURFACE, "position"),
            u4(SURFACE, "geo_normal"),
            u4(SURFACE, "shading_normal"),
            u1(SURFACE, "material"),
            u1(PATHS, "pixel"),
            u1(PATHS, "sample"),
        ];
        if self.hybrid {
            r.push(u1(CACHE_QUERIES, "miss"));
        }
        r
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            u4(RAYS, "origin_tmin"),
            u4(RAYS, "dir_tmax"),
            u4(PATHS, "throughput"),
            u1(PATHS, "depth"),
            u1(PATHS, "flags"),
            f1(PATHS, "bsdf_pdf"),
            u1(PATHS, "prev_normal"),
            queue(LIVE),
        ]
    }
    fn needed(&self, _: &SceneFeatures, v: &Variant) -> Need {
        if v.integrator == "direct" {
            Need::No("integrator 'direct': paths end at the first hit, no bounce".into())
        } else {
            Need::Yes
        }
    }
    fn describe(&self) -> String {
        format!(
            "{}{}; {}; max depth {}",
            if self.lobes.is_empty() {
                "no materials"
            } else {
                &self.lobes
            },
            if self.hybrid {
                " (hybrid: a cache hit ends diffuse paths, glossy ones continue by their glossy lobe, misses by all lobes)"
            } else {
                ""
            },
            if self.rr {
                format!("roulette from bounce {}", self.rr_start_depth)
            } else {
                "no roulette".into()
            },
            self.max_depth
        )
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        // HYBRID: continue as `cache_queries.miss` says (kernels/src/material.wgsl).
        Some(
            rayflow_pipeline::GpuKernel::new("material", "material_kernel", LIVE)
                .flag("RR", self.rr)
                .flag("HYBRID", self.hybrid)
                .const_u32("RR_START_DEPTH", self.rr_start_depth)
                .const_u32("MAX_DEPTH", self.max_depth),
        )
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let res = ctx.res;
        let next: Vec<u32> = {
            let live = ctx.queue(LIVE)?;
            let pos = ctx.read::<Vec4>(SURFACE, "position")?;
            let ng = ctx.read::<Vec4>(SURFACE, "geo_normal")?;
            let ns = ctx.read::<Vec4>(SURFACE, "shading_normal")?;
            let mat = ctx.read::<u32>(SURFACE, "material")?;
            let pixel = ctx.read::<u32>(PATHS, "pixel")?;
            let sample = ctx.read::<u32>(PATHS, "sample")?;
            let (live, pos, ng, ns, mat, pixel, sample) =
                (&*live, &*pos, &*ng, &*ns, &*mat, &*pixel, &*sample);
            let miss_ref = if self.hybrid {
                Some(ctx.read::<u32>(CACHE_QUERIES, "miss")?)
            } else {
                None
            };
            let miss = miss_ref.as_deref();
            let mut org = ctx.write::<Vec4>(RAYS, "origin_tmin")?;
            let mut dir = ctx.write::<Vec4>(RAYS, "dir_tmax")?;
            let mut thr = ctx.write::<Vec4>(PATHS, "throughput")?;
            let mut depth = ctx.write::<u32>(PATHS, "depth")?;
            let mut pfl = ctx.write::<u32>(PATHS, "flags")?;
            let mut bpdf = ctx.write::<f32>(PATHS, "bsdf_pdf")?;
            let mut prev_n = ctx.write::<u32>(PATHS, "prev_normal")?;
            let (org, dir, thr, depth, pfl, bpdf, prev_n) = (
                Scatter::new(&mut org),
                Scatter::new(&mut dir),
                Scatter::new(&mut thr),
                Scatter::new(&mut depth),
                Scatter::new(&mut pfl),
                Scatter::new(&mut bpdf),
                Scatter::new(&mut prev_n),
            );
            let (rr, rr_start, max_depth) = (self.rr, self.rr_start_depth, self.max_depth);
            live.par_iter()
                .with_min_len(128)
                .filter_map(|&pi| {
                    let p = pi as usize;
                    // SAFETY: live queue indices are unique; each closure owns element p.
                    unsafe {
                        let m = mat[p];
                        let d = *depth.get_mut(p);
                        if m == NO_MATERIAL || d + 1 > max_depth {
                            *pfl.get_mut(p) |= flags::DONE;
                            return None;
                        }
                        let bsdf = &res.bsdfs[m as usize];
                        let wo = -dir.get_mut(p).truncate();
                        let x = pos[p].truncate();
                        let n_geo = ng[p].truncate();
                        let mut n_sh = ns[p].truncate();
                        // Two-sided reflection: shade on wo's side. Dielectrics keep the
                        // outward normal so the sign of wo.z says inside or outside.
                        if bsdf.kind == MaterialKind::Dielectric {
                            if n_sh.dot(n_geo) < 0.0 {
                                n_sh = -n_sh;
                            }
                        } else if n_sh.dot(wo) < 0.0 {
                            n_sh = -n_sh;
                        }
                        let frame = Frame::new(n_sh);
                        let sampler =
                            Sampler::new(res.settings.sampler, pixel[p], res.settings.seed);
                        let s = sample[p];
                        let u = sampler.get4(s, bsdf_set(d));
                        let cont = match miss {
                            Some(m) => continuation(bsdf, m[p] == 0),
                            None => Continuation::Full,
                        };
                        let wo_l = frame.to_local(wo);
                        let sampled = match cont {
                            Continuation::Full => bsdf.sample(wo_l, u[0], [u[1], u[2]]),
                            Continuation::GlossyLobe => bsdf.sample_glossy_lobe(wo_l, [u[1], u[2]]),
                            Continuation::End => None,
                        };
                        let Some(bs) = sampled else {
                            *pfl.get_mut(p) |= flags::DONE;
                            return None;
                        };
                        let wi: Vec3 = frame.to_world(bs.wi).normalize();
                        let mut t = thr.get_mut(p).truncate() * bs.weight;
                        if rr && d + 1 >= rr_start {
                            let q = survival_probability(t);
                            if u[3] >= q {
                                *pfl.get_mut(p) |= flags::DONE;
                                return None;
                            }
                            t /= q;
                        }
                        if !t.is_finite() || t == Vec3::ZERO {
                            *pfl.get_mut(p) |= flags::DONE;
                            return None;
                        }
                        // Leave the surface on the side the new direction goes.
                        let n_off = if wi.dot(n_geo) < 0.0 { -n_geo } else { n_geo };
                        let o = offset_ray_origin_tri(x, n_off, ng[p].w);
                        org.set(p, o.extend(0.0));
                        dir.set(p, wi.extend(f32::INFINITY));
                        thr.set(p, t.extend(0.0));
                        depth.set(p, d + 1);
                        pfl.set(p, if bs.delta { flags::SPECULAR } else { 0 });
                        bpdf.set(p, bs.pdf);
                        // The shading normal as the shadow stage's light selection saw
                        // it here (the sign does not matter to the importance).
                        prev_n.set(p, pack_normal(ns[p].truncate()));
                        Some(pi)
                    }
                })
                .collect()
        };
        ctx.set_queue(LIVE, &next)
    }
}
