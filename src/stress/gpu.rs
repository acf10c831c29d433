//! The CPU-vs-GPU column: the same rays through `kernels::gpu::raytrace::GpuTracer` (BVH2,
//! the default trace configuration), compared with the CPU reference backend.

use std::sync::Arc;

use anyhow::{Context, Result};
use rayflow_accel::{build_accel, AccelKind, Hit, RaySet};
use rayflow_kernels::config::Variant;
use rayflow_kernels::gpu::raytrace::{GpuTracer, RayQuery, TraceConfig};
use rayflow_kernels::{KernelSettings, SceneResources};
use rayflow_pipeline::gpu::GpuContext;
use rayflow_scenes::Scene;
use serde::Serialize;

/// What the GPU tracer did with a scene's rays.
#[derive(Clone, Debug, Serialize)]
pub struct GpuCheck {
    pub adapter: String,
    pub config: String,
    pub rays: usize,
    /// Closest hits on a different triangle than the CPU's (or hit vs miss).
    pub prim_disagree: u64,
    /// Same triangle, but t, u or v not bit-identical.
    pub value_disagree: u64,
    /// Largest |t_gpu - t_cpu| / t_cpu over rays on the same triangle.
    pub max_rel_t: f64,
    /// Any-hit answers that differ.
    pub occluded_disagree: u64,
    /// Leak rays traced on the GPU, and those that escaped.
    pub leak_rays: usize,
    pub leaks: u64,
    /// Closest-hit Mrays/s of the mixed set (GPU timestamps where available).
    pub mrays_per_s: f64,
}

/// A GPU context for the stress run (any Vulkan adapter: lavapipe in CI).
pub fn context() -> Result<Arc<GpuContext>> {
    crate::render_gpu::gpu_context()
}

/// Trace the mixed set (closest and any) and the leak sets on the GPU.
pub fn check(
    ctx: &Arc<GpuContext>,
    scene: &Arc<Scene>,
    mixed: &RaySet,
    want_hits: &[Hit],
    want_occ: &[bool],
    leak_sets: &[(Vec<u32>, RaySet)],
) -> Result<GpuCheck> {
    let accel = build_accel(
        AccelKind::Bvh2Fast,
        &scene.geometry.positions,
        &scene.geometry.triangles,
    )
    .map_err(|e| anyhow::anyhow!("building bvh2 for the GPU: {e}"))?;
    let res = SceneResources::new(
        scene.clone(),
        accel,
        scene.width,
        scene.height,
        KernelSettings::from_variant(&Variant::default()),
    );
    let cfg = TraceConfig::default();
    let label = cfg.label();
    let mut tracer = GpuTracer::new(ctx.clone(), &res, cfg).context("GPU tracer")?;
    let closest = tracer
        .trace(mixed, RayQuery::Closest)
        .context("GPU closest-hit trace")?;
    let any = tracer
        .trace(mixed, RayQuery::Any)
        .context("GPU any-hit trace")?;
    let (mut prim_disagree, mut value_disagree, mut max_rel_t) = (0u64, 0u64, 0f64);
    for (g, c) in closest.hits.iter().zip(want_hits) {
        if g.prim != c.prim {
            prim_disagree += 1;
        } else if c.is_hit() && !super::checks::same_hit(g, c) {
            value_disagree += 1;
            let rel = ((g.t as f64 - c.t as f64) / (c.t as f64).abs().max(1e-30)).abs();
            max_rel_t = max_rel_t.max(rel);
        }
    }
    let occluded_disagree = any
        .occluded
        .iter()
        .zip(want_occ)
        .filter(|(a, b)| a != b)
        .count() as u64;
    let (mut leak_rays, mut leaks) = (0usize, 0u64);
    for (objects, rays) in leak_sets {
        if rays.is_empty() {
            continue;
        }
        let out = tracer
            .trace(rays, RayQuery::Closest)
            .context("GPU leak trace")?;
        leak_rays += rays.len();
        leaks += out
            .hits
            .iter()
            .filter(|h| {
                !h.is_hit() || !objects.contains(&scene.geometry.tri_object[h.prim as usize])
            })
            .count() as u64;
    }
    Ok(GpuCheck {
        adapter: ctx.describe(),
        config: label,
        rays: mixed.len(),
        prim_disagree,
        value_disagree,
        max_rel_t,
        occluded_disagree,
        leak_rays,
        leaks,
        mrays_per_s: closest.mrays_per_s(mixed.len()),
    })
}
