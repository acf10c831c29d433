//! The cache's gather pass: `gather_raygen` shoots each record's M×N stratified
//! cosine-weighted sector rays (made in tangent space, rotated to the record's normal);
//! the ordinary traverse / intersect / shadow / shade / material stages trace them, with
//! `gather_hit` keeping the distance to the first hit; `gather_reduce` turns each record's
//! sector radiance into irradiance, harmonic mean distance and gradients.
//!
//! Work items: `items` = the record's index in the batch, `sample` = its sector; the driver
//! lays a record's sectors out contiguously (item = record·M·N + sector).
//!
//! What a gather counts at its first hit: with `include_emitted` the full incident radiance
//! (emission there counts fully: the ray is flagged like a delta bounce); without, only the
//! light that arrives *indirectly*, because the renderer computes the direct light at the
//! shading point by light sampling: the gather ray then carries a BSDF pdf of 0, so the
//! power heuristic gives the emitter it hits weight 0 (light sampling takes all of it).

use glam::{Vec3, Vec4};
use rayflow_accel::{offset_ray_origin_tri, Hit};
use rayflow_gi::cache::{clamp_radius, limit_translation_gradients, reduce, Record, SectorLayout};

use rayflow_pipeline::{CpuCtx, Need, PipelineError, Scatter, Stage};
use rayflow_scenes::SceneFeatures;
use rayon::prelude::*;

use crate::config::Variant;
use crate::frame::{pack_normal, Frame};
use crate::resources::SceneResources;
use crate::sampler::{Sampler, SET_CAMERA};
use crate::slots::*;

/// Depth a gather path starts at: its first hit is the record's first bounce.
pub const GATHER_FIRST_DEPTH: u32 = 1;

pub struct GatherRaygen {
    pub layout: SectorLayout,
    pub include_emitted: bool,
}

impl Stage<SceneResources> for GatherRaygen {
    fn name(&self) -> &'static str {
        "gather_raygen"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(WORK),
            u1(WORK, "sample"),
            u4(GATHER_POINTS, "position"),
            u4(GATHER_POINTS, "shading_normal"),
            u4(GATHER_POINTS, "geo_normal"),
            u1(GATHER_POINTS, "id"),
        ]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        path_start_writes()
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        format!(
            "{}×{} stratified cosine sectors per record, {}",
            self.layout.m,
            self.layout.n,
            if self.include_emitted {
                "full incident radiance"
            } else {
                "indirect light only (direct light is light-sampled at the shading point)"
            }
        )
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        let first_flags = if self.include_emitted {
            flags::SPECULAR
        } else {
            0
        };
        Some(
            rayflow_pipeline::GpuKernel::new("gather", "gather_raygen_kernel", WORK)
                .flag("GATHER_RAYGEN", true)
                .const_u32("SECT_M", self.layout.m)
                .const_u32("SECT_N", self.layout.n)
                .const_u32("FIRST_FLAGS", first_flags),
        )
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let res = ctx.res;
        let n = {
            let work = ctx.queue(WORK)?;
            let samples = ctx.read::<u32>(WORK, "sample")?;
            let gp = ctx.read::<Vec4>(GATHER_POINTS, "position")?;
            let gs = ctx.read::<Vec4>(GATHER_POINTS, "shading_normal")?;
            let gg = ctx.read::<Vec4>(GATHER_POINTS, "geo_normal")?;
            let gid = ctx.read::<u32>(GATHER_POINTS, "id")?;
            let (work, samples, gp, gs, gg, gid) = (&*work, &*samples, &*gp, &*gs, &*gg, &*gid);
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
            let mut prev_n = ctx.write::<u32>(PATHS, "prev_normal")?;
            let n = work.len();
            let layout = self.layout;
            let first_flags = if self.include_emitted {
                flags::SPECULAR
            } else {
                0
            };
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
                &mut prev_n[..n],
            )
                .into_par_iter()
                .with_min_len(256)
                .enumerate()
                .for_each(|(i, (o, d, t, es, r, p, s, dp, f, pd, pn))| {
                    let rec = work[i] as usize;
                    let sector = samples[i];
                    let id = gid[rec];
                    let sampler = Sampler::new(res.settings.sampler, id, res.settings.seed);
                    let u = sampler.get4(sector, SET_CAMERA);
                    let local = layout.direction(sector, [u[0], u[1]]);
                    let ns = gs[rec].truncate();
                    let wi = Frame::new(ns).to_world(local).normalize();
                    let origin =
                        offset_ray_origin_tri(gp[rec].truncate(), gg[rec].truncate(), gg[rec].w);
                    *o = origin.extend(0.0);
                    *d = wi.extend(f32::INFINITY);
                    *t = Vec4::ONE;
                    *es = 1.0;
                    *r = Vec4::ZERO;
                    *p = id;
                    *s = sector;
                    *dp = GATHER_FIRST_DEPTH;
                    *f = first_flags;
                    *pd = 0.0;
                    // The record is the vertex the gather ray leaves.
                    *pn = pack_normal(ns);
                });
            n
        };
        let live: Vec<u32> = (0..n as u32).collect();
        ctx.set_queue(LIVE, &live)?;
        ctx.count(COUNT_PATHS, n as u64);
        Ok(())
    }
}

/// Keeps the distance to each gather ray's first hit (for the harmonic mean distance and
/// the translation gradient). Runs in the bounce loop; acts only on first hits.
pub struct GatherHit;

impl Stage<SceneResources> for GatherHit {
    fn name(&self) -> &'static str {
        "gather_hit"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(LIVE),
            f1(HITS, "t"),
            u1(HITS, "prim"),
            u1(PATHS, "depth"),
        ]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![f1(GATHER_HITS, "distance")]
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        "distance to the first gather hit".into()
    }

    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(
            rayflow_pipeline::GpuKernel::new("gather", "gather_hit_kernel", LIVE)
                .flag("GATHER_HIT", true)
                // With the intersect stage it follows.
                .persistent(),
        )
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let live = ctx.queue(LIVE)?;
        let t = ctx.read::<f32>(HITS, "t")?;
        let prim = ctx.read::<u32>(HITS, "prim")?;
        let depth = ctx.read::<u32>(PATHS, "depth")?;
        let mut dist = ctx.write::<f32>(GATHER_HITS, "distance")?;
        for &p in live.iter() {
            let p = p as usize;
            if depth[p] == GATHER_FIRST_DEPTH {
                dist[p] = if prim[p] == Hit::MISS_PRIM {
                    f32::INFINITY
                } else {
                    t[p]
                };
            }
        }
        Ok(())
    }
}

/// The columns of the `gathered` slot, in the order `gather_reduce` fills them:
/// irradiance and harmonic mean distance (w), the rotation gradients (the first one's w: the
/// irradiance's estimated relative standard error), the translation gradients.
pub const GATHERED_COLUMNS: [&str; 7] = [
    "irradiance",
    "rot_r",
    "rot_g",
    "rot_b",
    "trans_r",
    "trans_g",
    "trans_b",
];

/// Records from a gather batch's `gathered` columns: record r of the batch sits at
/// `at(r)` = (position, footprint, shading normal), its radius clamped to [rmin, rmax]
/// footprints, its estimated relative error kept for `rayflow_gi::cache::reliable`.
pub fn assemble_records(
    cols: &[&[Vec4]],
    at: impl Fn(usize) -> (Vec3, f32, Vec3),
    n: usize,
    variant: &Variant,
    out: &mut Vec<Record>,
) {
    let c = &variant.cache;
    for (r, &e) in cols[0][..n].iter().enumerate() {
        let (position, fp, normal) = at(r);
        let radius = clamp_radius(e.w, fp, c.rmin, c.rmax);
        let v = |k: usize| cols[k][r].truncate();
        let irradiance = e.truncate();
        let trans =
            limit_translation_gradients([v(4), v(5), v(6)], irradiance, e.w, radius, c.accuracy);
        let mut record = Record::new(position, normal, fp, irradiance, e.w, radius)
            .with_gradients([v(1), v(2), v(3)], trans);
        record.set_rel_error(cols[1][r].w);
        out.push(record);
    }
}

/// Reduces each record's sectors (contiguous work items) into irradiance and gradients.
pub struct GatherReduce {
    pub layout: SectorLayout,
}

impl Stage<SceneResources> for GatherReduce {
    fn name(&self) -> &'static str {
        "gather_reduce"
    }
    fn reads(&self) -> Vec<rayflow_pipeline::SlotUse> {
        vec![
            queue(WORK),
            u4(PATHS, "radiance"),
            f1(GATHER_HITS, "distance"),
            u4(GATHER_POINTS, "shading_normal"),
        ]
    }
    fn writes(&self) -> Vec<rayflow_pipeline::SlotUse> {
        GATHERED_COLUMNS.iter().map(|c| u4(GATHERED, c)).collect()
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn describe(&self) -> String {
        "sector radiance -> irradiance, harmonic mean distance, rotation and translation gradients (Ward & Heckbert)".into()
    }

    /// One thread per record (the domain is the work queue; threads past the records
    /// return).
    fn gpu_kernel(&self) -> Option<rayflow_pipeline::GpuKernel> {
        Some(
            rayflow_pipeline::GpuKernel::new("gather", "gather_reduce_kernel", WORK)
                .flag("GATHER_REDUCE", true)
                .const_u32("SECT_M", self.layout.m)
                .const_u32("SECT_N", self.layout.n),
        )
    }

    fn run_cpu(&self, ctx: &CpuCtx<'_, SceneResources>) -> Result<(), PipelineError> {
        let n = ctx.queue(WORK)?.len();
        let per = self.layout.count();
        if n % per != 0 {
            return Err(PipelineError::Kernel {
                stage: "gather_reduce".into(),
                msg: format!("{n} work items are not whole records of {per} sectors"),
            });
        }
        let rad = ctx.read::<Vec4>(PATHS, "radiance")?;
        let dist = ctx.read::<f32>(GATHER_HITS, "distance")?;
        let gs = ctx.read::<Vec4>(GATHER_POINTS, "shading_normal")?;
        let (rad, dist, gs) = (&*rad, &*dist, &*gs);
        let mut cols = Vec::with_capacity(GATHERED_COLUMNS.len());
        for c in GATHERED_COLUMNS {
            cols.push(ctx.write::<Vec4>(GATHERED, c)?);
        }
        let outs: Vec<_> = cols.iter_mut().map(|c| Scatter::new(&mut c[..])).collect();
        let bad: u64 = (0..n / per)
            .into_par_iter()
            .map(|r| {
                let range = r * per..(r + 1) * per;
                let mut bad = 0u64;
                let l: Vec<Vec3> = rad[range.clone()]
                    .iter()
                    .map(|v| {
                        if v.is_finite() {
                            v.truncate()
                        } else {
                            bad += 1;
                            Vec3::ZERO
                        }
                    })
                    .collect();
                let f = Frame::new(gs[r].truncate());
                let g = reduce(self.layout, &l, &dist[range], (f.t, f.b, f.n));
                let vals = [
                    g.irradiance.extend(g.harmonic_distance),
                    g.rot_grad[0].extend(g.rel_error),
                    g.rot_grad[1].extend(0.0),
                    g.rot_grad[2].extend(0.0),
                    g.trans_grad[0].extend(0.0),
                    g.trans_grad[1].extend(0.0),
                    g.trans_grad[2].extend(0.0),
                ];
                for (o, v) in outs.iter().zip(vals) {
                    // SAFETY: record r is written by this closure only.
                    unsafe { o.set(r, v) };
                }
                bad
            })
            .sum();
        ctx.count(COUNT_BAD_SAMPLES, bad);
        Ok(())
    }
}
