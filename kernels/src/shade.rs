//! shade: emission at the hit (MIS-weighted against light sampling where both can reach an
//! emitter), the environment along rays that missed (likewise), and direct light from the
//! unoccluded shadow rays; adds to path radiance.

use glam::{Vec2, Vec3, Vec4};
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Scatter, Stage};

use crate::config::{Integrator, Variant};
use rayflow_scenes::SceneFeatures;
use rayon::prelude::*;

use crate::frame::{unpack_normal, Frame};
use crate::hybrid::{continuation, Continuation};
use crate::resources::SceneResources;
use crate::slots::*;
use crate::texture::{
    bsdf_is_textured, hit_bsdf, hit_emission, lod_base, material_is_textured, NO_FOOTPRINT,
};

pub struct Shade {
    pub shadow_rays: u32,
    /// Light sampling present (shadow stage kept).
    pub direct: bool,
    /// MIS between light and BSDF sampling (area lights that BSDF sampling can hit).
    pub mis: bool,
    /// Hybrid integrator: the cache lookup ran before this stage, and the path continues
    /// as [`crate::hybrid::continuation`] says, so light samples are MIS-weighted against
    /// that continuation's pdf (none after a diffuse cache hit, the glossy lobe's after a
    /// glossy one).
    pub hybrid: bool,
}

impl Shade {
    pub fn for_scene(f: &SceneFeatures, v: &Variant) -> Shade {
        let direct = f.emissive_triangles > 0 || f.delta_lights() > 0 || f.has_environment;
        // Only area emitters and the environment can be reached by BSDF sampling; point,
        // spot and directional lights cannot.
        let mis = direct
            && (f.emissive_triangles > 0 || f.has_environment)
            && v.integrator != Integrator::Direct;
        Shade {
            shadow_rays: v.shadow.rays,
            direct,
            mis,
            hybrid: v.integrator == Integrator::Hybrid && (f.has_diffuse || f.has_glossy),
        }
    }
}

/// Power heuristic with sample counts (Veach): weight of a strategy with `n_a` samples of
/// density `pa` against one with `n_b` of density `pb`.
#[inline]
pub fn power_heuristic(n_a: f32, pa: f32, n_b: f32, pb: f32) -> f32 {
    let a = n_a * pa;
    let b = n_b * pb;
    if a == 0.0 && b == 0.0 {
        return 0.0;
    }
    if a.is_infinite() {
        return 1.0;
    }
    (a * a) / (a * a + b * b)
}

/// The weight of the environment seen along a ray that missed: all of it after the camera
/// or a delta bounce (no light sample was drawn there) and where no light sampling runs;
/// the power heuristic against light sampling under MIS; none where light sampling alone
/// takes the environment (light sampling without MIS). A gather ray that must not count
/// emitted light carries BSDF pdf 0, so MIS gives it weight 0 as it does an emitter hit.
#[inline]
pub fn env_miss_weight(
    unsampled: bool,
    direct: bool,
    mis: bool,
    bsdf_pdf: f32,
    shadow_rays: f32,
    light_pdf: f32,
) -> f32 {
    if unsampled || !direct {
        1.0
    } else if mis {
        power_heuristic(1.0, bsdf_pdf, shadow_rays, light_pdf)
    } else {
        0.0
    }
}

impl Stage<SceneResources> for Shade {
    fn name(&self) -> &'static str {
        "shade"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        let mut r = vec![
            queue(LIVE),
            u4(RAYS, "origin_tmin"),
            u4(RAYS, "dir_tmax"),
            f1(HITS, "t"),
            u1(HITS, "prim"),
            // Texture coordinates of a textured material's hit.
            f2(HITS, "bary"),
            u4(SURFACE, "geo_normal"),
            u4(SURFACE, "shading_normal"),
            u1(SURFACE, "material"),
            u4(PATHS, "throughput"),
            u1(PATHS, "depth"),
            u1(PATHS, "flags"),
            f1(PATHS, "bsdf_pdf"),
            u1(PATHS, "prev_normal"),
        ];
        if self.direct {
            r.extend([
                u4(SHADOW_RAYS, "dir_tmax"),
                u4(SHADOW_RAYS, "light"),
                u1(SHADOW_RAYS, "occluded"),
            ]);
        }
        if self.hybrid {
            r.push(u1(CACHE_QUERIES, "miss"));
        }
        r
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![u4(PATHS, "radiance")]
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        let s = self.describe_lights();
        if self.hybrid {
            format!("{s}; light samples weighted against the hybrid continuation (cache hit: diffuse lobe ends, glossy lobe continues)")
        } else {
            s
        }
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        // HYBRID: weights against the continuation read from `cache_queries.miss`
        // (kernels/src/shade.wgsl, hybrid_continuation in bsdf.wgsl).
        Some(
            rayflow_pipeline::GpuKernel::new("shade", "shade_kernel", LIVE)
                .const_u32("SHADOW_RAYS", self.shadow_rays)
                .flag("DIRECT", self.direct)
                .flag("MIS", self.mis)
                .flag("HYBRID", self.hybrid),
        )
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        self.shade_cpu(ctx)
    }
}

impl Shade {
    fn describe_lights(&self) -> String {
        match (self.direct, self.mis) {
            (false, _) => "emission only (no lights to sample)".into(),
            (true, true) => {
                "emission + direct light, MIS (power heuristic) between light and BSDF sampling"
                    .into()
            }
            (true, false) => {
                "emission + direct light, no MIS (no emitter reachable by BSDF sampling)".into()
            }
        }
    }

    fn shade_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let res = ctx.res;
        let scene = res.scene.as_ref();
        let s_count = self.shadow_rays as usize;
        let live = ctx.queue(LIVE)?;
        let rorg = ctx.read::<Vec4>(RAYS, "origin_tmin")?;
        let rdir = ctx.read::<Vec4>(RAYS, "dir_tmax")?;
        let t = ctx.read::<f32>(HITS, "t")?;
        let prim = ctx.read::<u32>(HITS, "prim")?;
        let bary = ctx.read::<Vec2>(HITS, "bary")?;
        let bary = &*bary;
        let ng = ctx.read::<Vec4>(SURFACE, "geo_normal")?;
        let ns = ctx.read::<Vec4>(SURFACE, "shading_normal")?;
        let mat = ctx.read::<u32>(SURFACE, "material")?;
        let thr = ctx.read::<Vec4>(PATHS, "throughput")?;
        let depth = ctx.read::<u32>(PATHS, "depth")?;
        let pflags = ctx.read::<u32>(PATHS, "flags")?;
        let bpdf = ctx.read::<f32>(PATHS, "bsdf_pdf")?;
        let prev_n = ctx.read::<u32>(PATHS, "prev_normal")?;
        let (live, rorg, rdir, t, prim, ng, ns, mat, thr, depth, pflags, bpdf, prev_n) = (
            &*live, &*rorg, &*rdir, &*t, &*prim, &*ng, &*ns, &*mat, &*thr, &*depth, &*pflags,
            &*bpdf, &*prev_n,
        );
        let shadow_refs = if self.direct {
            Some((
                ctx.read::<Vec4>(SHADOW_RAYS, "dir_tmax")?,
                ctx.read::<Vec4>(SHADOW_RAYS, "light")?,
                ctx.read::<u32>(SHADOW_RAYS, "occluded")?,
            ))
        } else {
            None
        };
        let shadow = shadow_refs.as_ref().map(|(a, b, c)| (&**a, &**b, &**c));
        let miss_ref = if self.hybrid {
            Some(ctx.read::<u32>(CACHE_QUERIES, "miss")?)
        } else {
            None
        };
        let miss = miss_ref.as_deref();
        let mut rad = ctx.write::<Vec4>(PATHS, "radiance")?;
        let rad = Scatter::new(&mut rad);
        let mis = self.mis;
        // (On the GPU the library's ENVIRONMENT flag compiles the same branch in.)
        let env = res.lights.environment();
        let direct = self.direct;
        let spread = res.pixel_spread();
        live.par_iter().with_min_len(128).for_each(|&p| {
            let p = p as usize;
            let m = mat[p];
            if m == NO_MATERIAL {
                // The ray left the scene: the environment's radiance, weighted against
                // light sampling's choice of the same direction as an emitter hit is.
                let Some(env) = env else { return };
                let d = rdir[p].truncate();
                let specular = pflags[p] & flags::SPECULAR != 0;
                let w = env_miss_weight(
                    depth[p] == 0 || specular,
                    direct,
                    mis,
                    bpdf[p],
                    s_count as f32,
                    res.lights.pdf_environment(d),
                );
                if w == 0.0 {
                    return;
                }
                let le = env.eval(d) * w;
                // SAFETY: live queue indices are unique.
                unsafe {
                    let r = rad.get_mut(p);
                    *r += (thr[p].truncate() * le).extend(0.0);
                }
                return;
            }
            let material = &scene.materials[m as usize];
            // Textures at a camera ray's footprint; level 0 after a bounce.
            let lod = if depth[p] == 0 && material_is_textured(material) {
                lod_base(scene, prim[p], t[p], rdir[p].truncate(), spread)
            } else {
                NO_FOOTPRINT
            };
            let textured;
            let bsdf = if bsdf_is_textured(material) {
                textured = hit_bsdf(scene, &res.bsdfs[m as usize], m, prim[p], bary[p], lod);
                &textured
            } else {
                &res.bsdfs[m as usize]
            };
            let d = rdir[p].truncate();
            let wo = -d;
            let n_geo = ng[p].truncate();
            let mut l = Vec3::ZERO;
            // Emission, front face only.
            if material.is_emissive() {
                let cos_l = -d.dot(n_geo);
                if cos_l > 0.0 {
                    let specular = pflags[p] & flags::SPECULAR != 0;
                    let w = if depth[p] == 0 || specular || !mis {
                        1.0
                    } else {
                        // The selection pmf at the vertex the ray left (bvh: it depends
                        // on that point and its normal, as shadow selected there).
                        let from = rorg[p].truncate();
                        let n_from = unpack_normal(prev_n[p]);
                        let pl = res
                            .lights
                            .pdf_triangle_hit(from, n_from, prim[p], t[p], cos_l);
                        power_heuristic(1.0, bpdf[p], s_count as f32, pl)
                    };
                    l += hit_emission(scene, m, prim[p], bary[p], lod) * w;
                }
            }
            // Direct light from the shadow rays.
            if let Some((sdir, slight, socc)) = shadow {
                if !bsdf.is_delta() {
                    let mut n_sh = ns[p].truncate();
                    if n_sh.dot(wo) < 0.0 {
                        n_sh = -n_sh;
                    }
                    let frame = Frame::new(n_sh);
                    let wo_l = frame.to_local(wo);
                    let cont = match miss {
                        Some(m) => continuation(bsdf, m[p] == 0),
                        None => Continuation::Full,
                    };
                    for s in 0..s_count {
                        let k = p * s_count + s;
                        if socc[k] != 0 {
                            continue;
                        }
                        let wi = sdir[k].truncate();
                        let wi_l = frame.to_local(wi);
                        let f = bsdf.eval(wo_l, wi_l);
                        if f == Vec3::ZERO {
                            continue;
                        }
                        let le = slight[k].truncate();
                        let pl = slight[k].w;
                        let c = if pl == 0.0 {
                            // Delta light: radiance already holds I / (d² · selection pmf).
                            f * le * wi_l.z
                        } else if !mis {
                            f * le * (wi_l.z / pl)
                        } else {
                            // Weight against the strategy that exists at this vertex: the
                            // continuation's pdf (none once the cache ended the path).
                            // `Full` keeps path's expression, so a hybrid render whose
                            // lookups all miss is path's, bit for bit.
                            let w_light =
                                |p_bsdf: f32| power_heuristic(s_count as f32, pl, 1.0, p_bsdf);
                            match cont {
                                Continuation::Full => {
                                    f * le * (wi_l.z * w_light(bsdf.pdf(wo_l, wi_l)) / pl)
                                }
                                Continuation::End => f * le * (wi_l.z / pl),
                                Continuation::GlossyLobe => {
                                    let fw = bsdf.eval_diffuse_lobe(wo_l, wi_l)
                                        + bsdf.eval_glossy_lobe(wo_l, wi_l)
                                            * w_light(bsdf.glossy_lobe_pdf(wo_l, wi_l));
                                    fw * le * (wi_l.z / pl)
                                }
                            }
                        };
                        l += c / s_count as f32;
                    }
                }
            }
            if l != Vec3::ZERO {
                // SAFETY: live queue indices are unique.
                unsafe {
                    let r = rad.get_mut(p);
                    *r += (thr[p].truncate() * l).extend(0.0);
                }
            }
        });
        Ok(())
    }
}
