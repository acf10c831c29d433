//! GPU rows of the accel study: every GPU layout × traversal scheme × work distribution,
//! through `kernels::gpu::raytrace::GpuTracer`, on the same saved rays. Answers are checked
//! against the first backend's CPU answers (all rays) and brute force (the subsample).
//! A configuration that fails (no adapter feature, a layout the tracer lacks) is reported
//! as an error line in `study.md` and on stderr, never as a row.

use std::sync::Arc;

use anyhow::{bail, Context, Result};
use rayflow_accel::{build_accel, AccelKind, RaySet};
use rayflow_kernels::config::{TraversalScheme, Variant};
use rayflow_kernels::gpu::raytrace::{GpuTracer, RayQuery, TraceConfig};
use rayflow_kernels::gpu::BvhLayout;
use rayflow_kernels::{KernelSettings, SceneResources};
use rayflow_pipeline::{AdapterPolicy, GpuContext, WorkDistribution};
use rayflow_scenes::Scene;

use super::compare::Answers;
use super::table::Row;
use super::{cpu, rays, AccelStudyArgs};

fn parse_scheme(s: &str) -> Result<TraversalScheme> {
    match s.trim() {
        "fused" => Ok(TraversalScheme::Fused),
        "split" => Ok(TraversalScheme::Split),
        o => bail!("--schemes: unknown scheme '{o}' (expected fused, split)"),
    }
}

fn parse_distribution(s: &str) -> Result<WorkDistribution> {
    match s.trim() {
        "plain" => Ok(WorkDistribution::Plain),
        "persistent-static" => Ok(WorkDistribution::PersistentStatic),
        "persistent-atomic" => Ok(WorkDistribution::PersistentAtomic),
        o => bail!(
            "--distributions: unknown distribution '{o}' (expected plain, persistent-static, persistent-atomic)"
        ),
    }
}

/// The layouts asked for (default: all the tracer knows).
fn layouts(a: &AccelStudyArgs) -> Result<Vec<BvhLayout>> {
    if a.layouts.is_empty() {
        return Ok(BvhLayout::ALL.to_vec());
    }
    a.layouts
        .iter()
        .map(|l| {
            BvhLayout::parse(l).with_context(|| {
                format!(
                    "--layouts: unknown GPU layout '{l}' (the tracer has {})",
                    BvhLayout::ALL.map(|l| l.name()).join(", ")
                )
            })
        })
        .collect()
}

/// The accel backend a layout flattens: the kd-tree for `kdtree`, else the BVH2 asked for.
fn backend_for(layout: BvhLayout, gpu_bvh: AccelKind) -> AccelKind {
    if layout.name() == "kdtree" {
        AccelKind::KdTree
    } else {
        gpu_bvh
    }
}

pub fn run(
    a: &AccelStudyArgs,
    scene: &Arc<Scene>,
    sets: &[RaySet],
    brute: &[(Vec<usize>, Answers)],
    first: &[Answers],
    first_kind: AccelKind,
) -> Result<(Vec<Row>, Vec<String>)> {
    let schemes: Vec<TraversalScheme> = a
        .schemes
        .iter()
        .map(|s| parse_scheme(s))
        .collect::<Result<_>>()?;
    let dists: Vec<WorkDistribution> = a
        .distributions
        .iter()
        .map(|s| parse_distribution(s))
        .collect::<Result<_>>()?;
    let gpu_bvh = AccelKind::parse(&a.gpu_bvh)
        .filter(|k| matches!(k, AccelKind::Bvh2Fast | AccelKind::Bvh2Hq))
        .with_context(|| format!("--gpu-bvh {}: expected bvh2 or bvh2-hq", a.gpu_bvh))?;
    let layouts = layouts(a)?;
    let mut errors = Vec::new();
    if a.layouts.is_empty() && !BvhLayout::ALL.iter().any(|l| l.name() == "kdtree") {
        errors.push(
            "kdtree: the GPU tracer has no kdtree layout yet (kernels::gpu::BvhLayout lacks it), so no kd-tree GPU rows".to_string(),
        );
    }
    let ctx = Arc::new(
        GpuContext::with_options(AdapterPolicy::Any, &crate::setup::current().context)
            .context("opening the GPU")?
            .context("no GPU adapter")?,
    );
    eprintln!("study: GPU {} ({:?})", ctx.info.name, ctx.info.backend);
    let settings = KernelSettings::from_variant(&Variant::default());
    let g = &scene.geometry;
    let mut rows = Vec::new();
    for layout in layouts {
        let kind = backend_for(layout, gpu_bvh);
        let accel = build_accel(kind, &g.positions, &g.triangles)?;
        let st = accel.stats().clone();
        let res = SceneResources::new(
            scene.clone(),
            accel,
            scene.width,
            scene.height,
            settings.clone(),
        );
        for &scheme in &schemes {
            for &distribution in &dists {
                let cfg = TraceConfig {
                    layout,
                    scheme,
                    distribution,
                    leaf_list: a.leaf_list,
                    repetitions: a.repetitions.max(1),
                    warmup_seconds: a.warmup,
                    ..TraceConfig::default()
                };
                let label = cfg.label();
                let mut tracer = match GpuTracer::new(ctx.clone(), &res, cfg) {
                    Ok(t) => t,
                    Err(e) => {
                        let m = format!("{label}: {e}");
                        eprintln!("study: GPU error: {m}");
                        errors.push(m);
                        continue;
                    }
                };
                for (si, set) in sets.iter().enumerate() {
                    let any = rays::is_any_hit(&set.kind);
                    let q = if any {
                        RayQuery::Any
                    } else {
                        RayQuery::Closest
                    };
                    let out = match tracer.trace(set, q) {
                        Ok(o) => o,
                        Err(e) => {
                            let m = format!("{label} {}: {e}", set.kind);
                            eprintln!("study: GPU error: {m}");
                            errors.push(m);
                            continue;
                        }
                    };
                    let got = if any {
                        Answers::Any(out.occluded.clone())
                    } else {
                        Answers::Closest(out.hits.clone())
                    };
                    if got.len() != set.len() {
                        errors.push(format!(
                            "{label} {}: {} answers for {} rays",
                            set.kind,
                            got.len(),
                            set.len()
                        ));
                        continue;
                    }
                    let (idx, bans) = &brute[si];
                    let (vb, vf, total) =
                        cpu::mismatches(scene, set, &got, bans, idx, first.get(si));
                    let mrays = out.mrays_per_s(set.len());
                    eprintln!(
                        "study: {label} {} {mrays:.1} Mrays/s{}, mismatches {total}",
                        set.kind,
                        if out.timestamps { "" } else { " (wall clock)" }
                    );
                    rows.push(Row {
                        backend: kind.name().to_string(),
                        device: "gpu".into(),
                        config: label.clone(),
                        ray_kind: set.kind.clone(),
                        rays: set.len(),
                        mrays_per_s: mrays,
                        ratio_to_fastest: 0.0,
                        build_ms: st.build_ms,
                        bytes: out.accel_bytes,
                        nodes: st.nodes,
                        leaves: st.leaves,
                        sah_cost: st.sah_cost as f64,
                        depth: st.max_depth,
                        steps_per_ray: None,
                        tests_per_ray: None,
                        mismatches: total,
                        mismatches_vs_brute: vb,
                        brute_sample: idx.len(),
                        mismatches_vs_first: vf,
                    });
                }
            }
        }
    }
    eprintln!("study: GPU answers checked against {first_kind} on the CPU");
    if rows.is_empty() {
        bail!("no GPU configuration ran:\n  {}", errors.join("\n  "));
    }
    // Ratio to the fastest GPU configuration, per ray kind.
    for set in sets {
        let best = rows
            .iter()
            .filter(|r| r.ray_kind == set.kind)
            .map(|r| r.mrays_per_s)
            .fold(0.0, f64::max);
        for r in rows.iter_mut().filter(|r| r.ray_kind == set.kind) {
            r.ratio_to_fastest = if best > 0.0 {
                r.mrays_per_s / best
            } else {
                0.0
            };
        }
    }
    Ok((rows, errors))
}
