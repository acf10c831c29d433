//! material: sample the BSDF at each live hit, update throughput, apply Russian roulette,
//! write the next bounce's rays, and compact the live queue (the bounce loop's back edge).

use glam::{Vec2, Vec3, Vec4};
use rayflow_accel::offset_ray_origin_tri;
use rayflow_pipeline::{CpuCtx, Need, PipelineError, Scatter, Stage};

use crate::config::{Integrator, Variant};
use rayflow_scenes::{MaterialKind, SceneFeatures};
use rayon::prelude::*;

use crate::frame::{pack_normal, Frame};
use crate::hybrid::{continuation, Continuation};
use crate::resources::SceneResources;
use crate::sampler::{bsdf_set, Sampler};
use crate::slots::*;
use crate::texture::{bsdf_is_textured, hit_bsdf, lod_base, NO_FOOTPRINT};

pub struct Material {
    pub rr: bool,
    pub rr_start_depth: u32,
    pub max_depth: u32,
    pub lobes: String,
    /// Hybrid integrator: continue as [`crate::hybrid::continuation`] says from the cache
    /// lookup's miss flag (a diffuse cache hit ends the path, a glossy one continues
    /// through its glossy lobe only).
    pub hybrid: bool,
    /// Whether paths bounce at all: not for `direct`, whose paths end at the first hit
    /// (the stage is then pruned).
    pub bounces: bool,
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
            hybrid: v.integrator == Integrator::Hybrid && (f.has_diffuse || f.has_glossy),
            bounces: v.integrator != Integrator::Direct,
        }
    }
}

/// Probability that a path survives roulette, Mitsuba 3's rule (its `path` integrator:
/// `rr_prob = min(max(throughput) · η², 0.95)`, η the product of the relative indices of
/// refraction the path crossed): the largest channel of `throughput × eta_scale`, capped at
/// 0.95.
///
/// `eta_scale` divides out the 1/η² that each refraction puts on the throughput (bsdf.rs):
/// that factor is radiance compressed into the denser medium, not energy lost, so a path
/// inside glass of η = 1.5 (throughput × 0.44) survives like one outside, and one that went
/// in and out again (factor 1) like one that never refracted. pbrt-v4's PathIntegrator
/// divides it out the same way (`rrBeta = beta * etaScale`). Judging by throughput alone
/// killed paths inside glass 1/η² too eagerly and weighted the survivors up by as much.
///
/// The cap is Mitsuba's, where pbrt-v4 lets a path with `rrBeta` ≥ 1 go on surely: it keeps
/// a 5 % end per bounce for paths that lose nothing (a mirror of reflectance 1, total
/// internal reflection, where throughput × eta_scale stays 1), so the roulette, not only
/// `path.max_depth`, ends them; the cost is a 1/0.95 weight on such paths' survivors.
#[inline]
pub fn survival_probability(throughput: Vec3, eta_scale: f32) -> f32 {
    (throughput.max_element() * eta_scale).min(0.95)
}

/// A path's `eta_scale` after a bounce whose sample crossed into relative index `eta`
/// (`BsdfSample::eta`: 1 for a reflection): times η², as pbrt-v4's `etaScale *= Sqr(bs->eta)`
/// and Mitsuba 3's `eta *= bs.eta` (squared where it is used).
#[inline]
pub fn next_eta_scale(eta_scale: f32, eta: f32) -> f32 {
    eta_scale * (eta * eta)
}

impl Stage<SceneResources> for Material {
    fn name(&self) -> &'static str {
        "material"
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
            // Texture coordinates of a textured material's hit.
            u1(HITS, "prim"),
            f2(HITS, "bary"),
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
            f1(PATHS, "eta_scale"),
            u1(PATHS, "depth"),
            u1(PATHS, "flags"),
            f1(PATHS, "bsdf_pdf"),
            u1(PATHS, "prev_normal"),
            queue(LIVE),
        ]
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        if !self.bounces {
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
            let prim = ctx.read::<u32>(HITS, "prim")?;
            let bary = ctx.read::<Vec2>(HITS, "bary")?;
            let (prim, bary) = (&*prim, &*bary);
            let scene = res.scene.as_ref();
            let spread = res.pixel_spread();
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
            let mut eta = ctx.write::<f32>(PATHS, "eta_scale")?;
            let mut depth = ctx.write::<u32>(PATHS, "depth")?;
            let mut pfl = ctx.write::<u32>(PATHS, "flags")?;
            let mut bpdf = ctx.write::<f32>(PATHS, "bsdf_pdf")?;
            let mut prev_n = ctx.write::<u32>(PATHS, "prev_normal")?;
            let (org, dir, thr, eta, depth, pfl, bpdf, prev_n) = (
                Scatter::new(&mut org),
                Scatter::new(&mut dir),
                Scatter::new(&mut thr),
                Scatter::new(&mut eta),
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
                        let wo = -dir.get_mut(p).truncate();
                        let textured;
                        let bsdf = if bsdf_is_textured(&scene.materials[m as usize]) {
                            // As shade reads it: at a camera ray's footprint (t in the
                            // position's w), level 0 after a bounce.
                            let lod = if d == 0 {
                                lod_base(scene, prim[p], pos[p].w, -wo, spread)
                            } else {
                                NO_FOOTPRINT
                            };
                            textured =
                                hit_bsdf(scene, &res.bsdfs[m as usize], m, prim[p], bary[p], lod);
                            &textured
                        } else {
                            &res.bsdfs[m as usize]
                        };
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
                        // η² of this bounce's refraction (1 for a reflection) before the
                        // roulette, which judges the new throughput.
                        let es = next_eta_scale(*eta.get_mut(p), bs.eta);
                        if rr && d + 1 >= rr_start {
                            let q = survival_probability(t, es);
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
                        eta.set(p, es);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsdf::Bsdf;

    fn glass(ior: f32) -> Bsdf {
        Bsdf {
            kind: MaterialKind::Dielectric,
            kd: Vec3::ZERO,
            ks: Vec3::ZERO,
            alpha: 1e-4,
            ior,
            p_spec: 0.0,
        }
    }

    /// A path refracting into glass and out again, as the material stage updates it: the
    /// survival probability inside and after equals that of a path that never refracted
    /// with the same radiance-carrying throughput, although inside its throughput carries
    /// the 1/η² of the refraction (0.44 for η = 1.5).
    #[test]
    fn refraction_does_not_change_the_survival_probability() {
        let b = glass(1.5);
        let t0 = Vec3::new(0.6, 0.5, 0.4);
        let unrefracted = survival_probability(t0, 1.0);
        assert_eq!(unrefracted, 0.6);
        // Normal incidence from outside (wo.z > 0): Fresnel 0.04, so u_lobe 0.5 refracts.
        let wo = Vec3::new(0.0, 0.0, 1.0);
        let enter = b.sample(wo, 0.5, [0.5, 0.5]).expect("refraction");
        assert!(enter.wi.z < 0.0, "the sample refracted into the glass");
        assert_eq!(enter.eta, 1.5);
        let (t_in, es_in) = (t0 * enter.weight, next_eta_scale(1.0, enter.eta));
        assert!((t_in.max_element() - 0.6 / 2.25).abs() < 1e-6);
        let inside = survival_probability(t_in, es_in);
        assert!(
            (inside - unrefracted).abs() < 1e-6,
            "inside the glass: survival {inside}, the same throughput outside {unrefracted}"
        );
        // Judged by throughput alone it would be 1/η² of that.
        assert!(inside > 2.2 * t_in.max_element());
        // Out again at the far side at normal incidence: in that vertex's frame (z the
        // outward normal) the viewer is inside, wo = -z, and the refraction leaves along +z.
        let exit = b
            .sample(Vec3::new(0.0, 0.0, -1.0), 0.5, [0.5, 0.5])
            .expect("refraction out");
        assert!(exit.wi.z > 0.0, "the sample left the glass");
        assert!((exit.eta - 1.0 / 1.5).abs() < 1e-7);
        let (t_out, es_out) = (t_in * exit.weight, next_eta_scale(es_in, exit.eta));
        assert!((t_out - t0).abs().max_element() < 1e-6);
        assert!((es_out - 1.0).abs() < 1e-6);
        assert!((survival_probability(t_out, es_out) - unrefracted).abs() < 1e-6);
    }

    /// Reflections leave `eta_scale` alone; the cap of 0.95 holds whatever the product.
    #[test]
    fn reflections_keep_eta_scale_and_the_cap_holds() {
        let b = glass(1.5);
        let wo = Vec3::new(0.0, 0.0, 1.0);
        // u_lobe below the Fresnel reflectance (0.04) reflects.
        let r = b.sample(wo, 0.01, [0.5, 0.5]).expect("reflection");
        assert!(r.wi.z > 0.0);
        assert_eq!(r.eta, 1.0);
        assert_eq!(next_eta_scale(2.25, r.eta), 2.25);
        assert_eq!(survival_probability(Vec3::splat(0.5), 2.25), 0.95);
        assert!((survival_probability(Vec3::splat(0.2), 2.25) - 0.45).abs() < 1e-6);
    }
}
