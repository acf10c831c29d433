//! GPU rows of the accel study: every GPU accel × traversal scheme × work distribution,
//! through `kernels::gpu::raytrace::GpuTracer`, on the same saved rays. Answers are checked
//! against the first backend's CPU answers (all rays) and brute force (the subsample).
//! A configuration that fails (no adapter feature, an accel the tracer lacks) is reported
//! as an error line in `study.md` and on stderr, never as a row.

use std::sync::Arc;

use anyhow::{bail, Context, Result};
use rayflow_accel::{build_accel, AccelKind, RaySet};
use rayflow_kernels::config::{Accel, Named, TraversalScheme, Variant};
use rayflow_kernels::gpu::raytrace::{GpuTracer, RayQuery, TraceConfig};
use rayflow_kernels::{KernelSettings, SceneResources};
use rayflow_pipeline::{AdapterPolicy, GpuContext, WorkDistribution};
use rayflow_scenes::Scene;

use super::compare::Answers;
use super::table::Row;
use super::{cpu, rays, AccelStudyArgs};

/// A comma-separated flag's names, each of `T`.
fn parse_list<T: Named>(flag: &str, names: &[String]) -> Result<Vec<T>> {
    names
        .iter()
        .map(|s| T::parse_or_err(s).map_err(|e| anyhow::anyhow!("{flag}: {e}")))
        .collect()
}

/// The accels asked for (default: one per GPU walk), each one the GPU can walk.
fn accels(a: &AccelStudyArgs) -> Result<Vec<Accel>> {
    if a.gpu_accels.is_empty() {
        return Ok(Accel::one_per_walk());
    }
    let accels: Vec<Accel> = parse_list("--gpu-accels", &a.gpu_accels)?;
    for x in &accels {
        x.gpu_walk()
            .map_err(|e| anyhow::anyhow!("--gpu-accels: {e}"))?;
    }
    Ok(accels)
}

pub fn run(
    a: &AccelStudyArgs,
    scene: &Arc<Scene>,
    sets: &[RaySet],
    brute: &[(Vec<usize>, Answers)],
    first: &[Answers],
    first_kind: AccelKind,
) -> Result<(Vec<Row>, Vec<String>)> {
    let schemes: Vec<TraversalScheme> = parse_list("--schemes", &a.schemes)?;
    let dists: Vec<WorkDistribution> = parse_list("--distributions", &a.distributions)?;
    let accels = accels(a)?;
    // (workgroup stack, uninitialised private stack) per --stacks value.
    let stacks: Vec<(bool, bool)> = a
        .stacks
        .iter()
        .map(|s| match s.trim().to_ascii_lowercase().as_str() {
            "private" => Ok((false, false)),
            "uninit" => Ok((false, true)),
            "workgroup" => Ok((true, false)),
            other => {
                bail!("--stacks: unknown stack memory '{other}' (private, uninit, workgroup)")
            }
        })
        .collect::<Result<_>>()?;
    let checks: Vec<bool> = a
        .runtime_checks
        .iter()
        .map(|s| match s.trim().to_ascii_lowercase().as_str() {
            "on" => Ok(false),
            "off" => Ok(true),
            other => bail!("--runtime-checks: unknown value '{other}' (on, off)"),
        })
        .collect::<Result<_>>()?;
    if a.workgroup_sizes.is_empty() {
        bail!("--workgroup-sizes: give at least one size");
    }
    // (scheme, distribution, workgroup stack, trusted shaders, workgroup size) of each row.
    let mut configs = Vec::new();
    for &scheme in &schemes {
        for &distribution in &dists {
            for &stack in &stacks {
                for &trusted in &checks {
                    for &wg in &a.workgroup_sizes {
                        configs.push((scheme, distribution, stack, trusted, wg));
                    }
                }
            }
        }
    }
    let mut errors = Vec::new();
    let ctx = Arc::new(
        GpuContext::with_options(AdapterPolicy::Any, &crate::setup::current().context)
            .context("opening the GPU")?
            .context("no GPU adapter")?,
    );
    eprintln!("study: GPU {} ({:?})", ctx.info.name, ctx.info.backend);
    let settings = KernelSettings::from_variant(&Variant::default());
    let g = &scene.geometry;
    let mut rows = Vec::new();
    for accel_name in accels {
        let kind = accel_name.cpu();
        let accel = build_accel(kind, &g.positions, &g.triangles)?;
        let st = accel.stats().clone();
        let res = SceneResources::new(
            scene.clone(),
            accel,
            scene.width,
            scene.height,
            settings.clone(),
        );
        let has_stack = accel_name.gpu_walk().is_ok_and(|w| w.max_stack > 0);
        for &(scheme, distribution, workgroup_stack, trusted_shaders, workgroup_size) in &configs {
            // A walk without a stack has one row whatever --stacks says.
            let (workgroup_stack, uninit_stack) = workgroup_stack;
            if (workgroup_stack || uninit_stack) && !has_stack && stacks.contains(&(false, false)) {
                continue;
            }
            let cfg = TraceConfig {
                accel: accel_name,
                scheme,
                distribution,
                leaf_list: a.leaf_list,
                repetitions: a.repetitions.max(1),
                warmup_seconds: a.warmup,
                workgroup_stack,
                uninit_stack,
                trusted_shaders,
                workgroup_size,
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
                let (vb, vf, total) = cpu::mismatches(scene, set, &got, bans, idx, first.get(si));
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
