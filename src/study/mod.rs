//! `rayflow study`: accel-structure comparisons on identical rays.
//!
//! * `study accel`: build each backend, trace the same saved ray sets on the CPU (or the GPU
//!   through `GpuTracer`), check every answer against the first backend and a subsample
//!   against brute force, and write `study.md`, `study.csv`, `study.json` and a bar chart.
//! * `study build`: build time per triangle against N on generated meshes, for every
//!   builder, with a chart; O(N log N) shows as a time per triangle growing like log N.

pub mod build_curve;
pub mod compare;
pub mod cpu;
pub mod gpu;
pub mod lookup_cost;
pub mod rays;
pub mod scenes;
pub mod table;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use rayflow_accel::{build_accel, Accel, AccelKind, RaySet};
use rayflow_scenes::Scene;

use compare::Answers;
use table::Row;

#[derive(Args, Debug)]
pub struct StudyArgs {
    #[command(subcommand)]
    pub what: StudyCommand,
}

// The accel study's flags outweigh the build study's; the command is parsed once.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand, Debug)]
pub enum StudyCommand {
    /// Compare accel backends on identical ray sets (table, CSV, JSON, chart).
    Accel(AccelStudyArgs),
    /// Build time per triangle against mesh size for every builder (O(N log N) check).
    Build(build_curve::BuildStudyArgs),
}

#[derive(Args, Debug, Clone)]
pub struct AccelStudyArgs {
    /// Scene: built-in, file or folder, or a test-scene name (conference, bunny, dragon, …).
    #[arg(long)]
    pub scene: String,
    /// A scenes folder searched first for the test-scene names (then ./shared/scenes,
    /// ../shared/scenes and the ones next to the workspace).
    #[arg(long, value_name = "DIR")]
    pub scene_dir: Option<PathBuf>,
    /// Backends, comma-separated; the first is the reference for the all-rays check.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "bvh2,bvh2-hq,kdtree,kdtree-clip"
    )]
    pub backends: Vec<String>,
    /// Ray kinds, comma-separated (primary, shadow, diffuse).
    #[arg(long, value_delimiter = ',', default_value = "primary,shadow,diffuse")]
    pub rays: Vec<String>,
    /// Rays per kind.
    #[arg(long, default_value_t = 1 << 20)]
    pub count: usize,
    /// cpu or gpu.
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// Output folder (results and the ray sets).
    #[arg(long, default_value = "study")]
    pub out: PathBuf,
    /// Replay the ray sets saved in this folder instead of generating them.
    #[arg(long)]
    pub rays_from: Option<PathBuf>,
    /// Rays per kind checked against brute force (evenly spread over the set).
    #[arg(long, default_value_t = 1000)]
    pub brute_sample: usize,
    /// Timed runs per backend and kind (the best counts).
    #[arg(long, default_value_t = 3)]
    pub repetitions: u32,
    /// Seed of the ray generation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// GPU: accels (default: one per GPU walk: bvh2, bvh2-stackless, cwbvh, kdtree).
    #[arg(long, value_delimiter = ',')]
    pub gpu_accels: Vec<String>,
    /// GPU: traversal schemes (fused, split).
    #[arg(long, value_delimiter = ',', default_value = "fused,split")]
    pub schemes: Vec<String>,
    /// GPU: work distributions (plain, persistent-static, persistent-atomic).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "plain,persistent-static,persistent-atomic"
    )]
    pub distributions: Vec<String>,
    /// GPU: leaves per ray per traverse pass of the split scheme.
    #[arg(long, default_value_t = 8)]
    pub leaf_list: u32,
    /// GPU: where the walks keep their stack, comma-separated: private (a per-invocation
    /// array, which WGSL zero-initialises when the invocation starts), uninit (the same
    /// array left uninitialised: the kernel goes to the driver as SPIR-V, which needs the
    /// adapter's passthrough feature) or workgroup (workgroup memory, left uninitialised).
    #[arg(long, value_delimiter = ',', default_value = "private")]
    pub stacks: Vec<String>,
    /// GPU: shader runtime checks, comma-separated: on (wgpu's bounds checks) or off
    /// (modules created trusted, `ShaderRuntimeChecks::unchecked`).
    #[arg(long, value_delimiter = ',', default_value = "on")]
    pub runtime_checks: Vec<String>,
    /// GPU: workgroup sizes, comma-separated (powers of two in 8..=1024).
    #[arg(long, value_delimiter = ',', default_value = "64")]
    pub workgroup_sizes: Vec<u32>,
    /// GPU: seconds of untimed tracing before the timed runs of each configuration, so the
    /// clocks have ramped up (one trace takes about a millisecond; at idle clocks it runs
    /// several times slower and the table would measure the power state, not the kernel).
    #[arg(long, default_value_t = 0.3)]
    pub warmup: f64,
}

pub fn run(a: StudyArgs) -> Result<()> {
    match a.what {
        StudyCommand::Accel(a) => run_accel(&a).map(|_| ()),
        StudyCommand::Build(a) => build_curve::run(&a),
    }
}

pub fn parse_backends(names: &[String]) -> Result<Vec<AccelKind>> {
    names
        .iter()
        .map(|n| {
            AccelKind::parse(n).with_context(|| {
                format!(
                    "unknown backend '{n}' (expected one of {})",
                    AccelKind::all()
                        .iter()
                        .map(|k| k.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })
        })
        .collect()
}

/// The machine and its load, for the report (CPU figures are only comparable within a run).
fn machine_note() -> String {
    let load = std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into());
    format!(
        "{} rayon threads, load average {load}",
        rayon::current_num_threads()
    )
}

/// The ray sets: loaded from `--rays-from`, or generated (with a BVH2 built for the purpose)
/// and saved under `--out`.
fn ray_sets(a: &AccelStudyArgs, scene: &Scene) -> Result<(Vec<RaySet>, String)> {
    for k in &a.rays {
        if !rays::KINDS.contains(&k.as_str()) {
            bail!(
                "unknown ray kind '{k}' (expected {})",
                rays::KINDS.join(", ")
            );
        }
    }
    if let Some(dir) = &a.rays_from {
        let sets = rays::load(dir, &a.rays)?;
        if dir != &a.out {
            rays::save(&a.out, &sets)?;
        }
        return Ok((sets, format!("rays replayed from {}", dir.display())));
    }
    let g = &scene.geometry;
    let gen = build_accel(AccelKind::Bvh2Fast, &g.positions, &g.triangles)?;
    let (sets, notes) = rays::generate(scene, gen.as_ref(), &a.rays, a.count, a.seed)?;
    rays::save(&a.out, &sets)?;
    Ok((sets, notes))
}

/// Everything one accel study produced.
pub struct AccelStudy {
    pub rows: Vec<Row>,
    pub markdown: String,
}

pub fn run_accel(a: &AccelStudyArgs) -> Result<AccelStudy> {
    let device = a.device.to_ascii_lowercase();
    if device != "cpu" && device != "gpu" {
        bail!("--device {}: expected cpu or gpu", a.device);
    }
    let kinds = parse_backends(&a.backends)?;
    if kinds.is_empty() {
        bail!("--backends is empty");
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let scene = Arc::new(scenes::load_study_scene(&a.scene, a.scene_dir.as_deref())?);
    let g = &scene.geometry;
    eprintln!(
        "study: scene {} ({} triangles), {}",
        scene.name,
        g.triangles.len(),
        machine_note()
    );
    let (sets, ray_notes) = ray_sets(a, &scene)?;
    let load_before = machine_note();

    // Brute force on a subsample, once per kind.
    let brute: Vec<(Vec<usize>, Answers)> = sets
        .iter()
        .map(|s| {
            let idx = cpu::subsample(s.len(), a.brute_sample);
            let ans = cpu::brute_answers(&scene, s, &idx, rays::is_any_hit(&s.kind));
            (idx, ans)
        })
        .collect();

    // CPU: every backend (the GPU study also needs the first backend's answers).
    let mut rows = Vec::new();
    let mut first_answers: Vec<Answers> = Vec::new();
    let cpu_kinds: &[AccelKind] = if device == "cpu" { &kinds } else { &kinds[..1] };
    let mut accels: Vec<(AccelKind, Box<dyn Accel>)> = Vec::new();
    for &kind in cpu_kinds {
        eprintln!("study: building {kind}");
        let accel = build_accel(kind, &g.positions, &g.triangles)?;
        eprintln!("study: {}", accel.stats());
        for (si, set) in sets.iter().enumerate() {
            let any = rays::is_any_hit(&set.kind);
            let t = cpu::trace(accel.as_ref(), set, any, a.repetitions);
            let (idx, bans) = &brute[si];
            let first = first_answers.get(si);
            let (vb, vf, total) = cpu::mismatches(&scene, set, &t.answers, bans, idx, first);
            let st = accel.stats();
            eprintln!(
                "study: {kind} {} {:.2} Mrays/s, mismatches {total}",
                set.kind,
                set.len() as f64 / t.best_seconds * 1e-6
            );
            rows.push(Row {
                backend: kind.name().to_string(),
                device: "cpu".into(),
                config: format!("{} threads", rayon::current_num_threads()),
                ray_kind: set.kind.clone(),
                rays: set.len(),
                mrays_per_s: set.len() as f64 / t.best_seconds.max(1e-12) * 1e-6,
                ratio_to_fastest: 0.0,
                build_ms: st.build_ms,
                bytes: (st.bytes + st.cpu_bytes) as u64,
                nodes: st.nodes,
                leaves: st.leaves,
                sah_cost: st.sah_cost as f64,
                depth: st.max_depth,
                steps_per_ray: Some(t.steps_per_ray),
                tests_per_ray: Some(t.tests_per_ray),
                mismatches: total,
                mismatches_vs_brute: vb,
                brute_sample: idx.len(),
                mismatches_vs_first: vf,
            });
            if first_answers.len() < sets.len() {
                first_answers.push(t.answers);
            }
        }
        accels.push((kind, accel));
    }
    // Ratio of each CPU backend to the fastest, per ray kind.
    for set in &sets {
        let best = rows
            .iter()
            .filter(|r| r.device == "cpu" && r.ray_kind == set.kind)
            .map(|r| r.mrays_per_s)
            .fold(0.0, f64::max);
        for r in rows
            .iter_mut()
            .filter(|r| r.device == "cpu" && r.ray_kind == set.kind)
        {
            r.ratio_to_fastest = if best > 0.0 {
                r.mrays_per_s / best
            } else {
                0.0
            };
        }
    }
    let mut gpu_errors = Vec::new();
    if device == "gpu" {
        // The GPU rows replace the CPU ones; the first backend's CPU answers are the reference.
        let (gpu_rows, errors) = gpu::run(a, &scene, &sets, &brute, &first_answers, kinds[0])?;
        rows = gpu_rows;
        gpu_errors = errors;
    }
    let load_after = machine_note();
    let md = write_outputs(
        a,
        &scene,
        &sets,
        &rows,
        &ray_notes,
        &load_before,
        &load_after,
        kinds[0],
        &gpu_errors,
    )?;
    Ok(AccelStudy { rows, markdown: md })
}

#[allow(clippy::too_many_arguments)]
fn write_outputs(
    a: &AccelStudyArgs,
    scene: &Scene,
    sets: &[RaySet],
    rows: &[Row],
    ray_notes: &str,
    load_before: &str,
    load_after: &str,
    first: AccelKind,
    gpu_errors: &[String],
) -> Result<String> {
    let out = &a.out;
    let mut md = format!(
        "# Accel study: {} ({} triangles), device {}\n\n",
        scene.name,
        scene.geometry.triangles.len(),
        a.device
    );
    md.push_str(&format!(
        "- rays: {} per kind ({}); {ray_notes}; saved as {} (replay with `--rays-from {}`)\n",
        sets.first().map_or(0, |s| s.len()),
        sets.iter()
            .map(|s| s.kind.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        sets.iter()
            .map(|s| rays::file_name(&s.kind))
            .collect::<Vec<_>>()
            .join(", "),
        out.display()
    ));
    md.push_str(&format!(
        "- mismatches: brute force on {} evenly spread rays per kind; the first backend ({first}, CPU) on all rays; a tie (another triangle hit at the same t) is not a mismatch\n",
        a.brute_sample.min(sets.first().map_or(0, |s| s.len()))
    ));
    md.push_str(&format!(
        "- machine: before {load_before}; after {load_after}. CPU Mrays/s are the best of {} runs over all cores; compare them as the ratios (× fastest) of this run\n",
        a.repetitions
    ));
    md.push_str("- MiB: traversal data (nodes and triangles as the traversal reads them: a kd-tree's in leaf order, once per leaf referencing them) plus CPU-only arrays (the BVH2's 4-wide view, the kd-tree's prim indices); SAH: Σ inner A/A_root + Σ leaf A/A_root·N; steps: nodes visited per ray; tests: ray/triangle tests per ray\n\n");
    md.push_str(&table::markdown(rows, first.name()));
    if !gpu_errors.is_empty() {
        md.push_str("\n## GPU configurations that did not run\n\n");
        for e in gpu_errors {
            md.push_str(&format!("- {e}\n"));
        }
    }
    std::fs::write(out.join("study.md"), &md)
        .with_context(|| format!("writing {}", out.join("study.md").display()))?;
    table::write_csv(&out.join("study.csv"), rows)?;
    table::write_json(&out.join("study.json"), rows)?;
    chart(out, scene, rows)?;
    eprintln!(
        "study: wrote {}",
        [
            "study.md",
            "study.csv",
            "study.json",
            "study_mrays.svg",
            "study_mrays.png"
        ]
        .map(|f| out.join(f).display().to_string())
        .join(", ")
    );
    Ok(md)
}

/// Mrays/s per ray kind, one bar per backend (CPU) or configuration (GPU).
fn chart(out: &Path, scene: &Scene, rows: &[Row]) -> Result<()> {
    let mut groups: Vec<(String, Vec<(String, f64)>)> = Vec::new();
    for r in rows {
        let label = if r.device == "cpu" {
            r.backend.clone()
        } else {
            format!("{} {}", r.backend, r.config)
        };
        match groups.iter_mut().find(|g| g.0 == r.ray_kind) {
            Some(g) => g.1.push((label, r.mrays_per_s)),
            None => groups.push((r.ray_kind.clone(), vec![(label, r.mrays_per_s)])),
        }
    }
    let device = rows.first().map_or("cpu", |r| r.device.as_str());
    crate::plot::bar_chart(
        out.join("study_mrays"),
        &format!("{}: rays per second ({device})", scene.name),
        "Mrays/s",
        &groups,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(out: &Path) -> AccelStudyArgs {
        AccelStudyArgs {
            scene: "cornell".into(),
            scene_dir: None,
            backends: vec!["bvh2".into(), "kdtree".into(), "kdtree-clip".into()],
            rays: vec!["primary".into(), "shadow".into(), "diffuse".into()],
            count: 3000,
            device: "cpu".into(),
            out: out.to_path_buf(),
            rays_from: None,
            brute_sample: 300,
            repetitions: 1,
            seed: 3,
            gpu_accels: vec![],
            schemes: vec!["fused".into()],
            distributions: vec!["plain".into()],
            leaf_list: 8,
            stacks: vec!["private".into()],
            runtime_checks: vec!["on".into()],
            workgroup_sizes: vec![64],
            warmup: 0.0,
        }
    }

    /// The CPU study on the Cornell box: every row present with the JSON fields, no
    /// mismatch, the ray sets saved and replayed bit for bit, bad input named.
    #[test]
    fn cornell_study_writes_consistent_outputs_and_replays() {
        let dir = std::env::temp_dir().join(format!("rayflow-study-{}", std::process::id()));
        let a = args(&dir.join("first"));
        let s = run_accel(&a).unwrap();
        assert_eq!(s.rows.len(), 9);
        for r in &s.rows {
            assert_eq!(r.mismatches, 0, "{r:?}");
            assert_eq!(r.brute_sample, 300);
            assert!(r.mrays_per_s > 0.0 && r.ratio_to_fastest > 0.0 && r.ratio_to_fastest <= 1.0);
            assert!(r.bytes > 0 && r.build_ms >= 0.0 && r.rays == 3000);
        }
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(a.out.join("study.json")).unwrap())
                .unwrap();
        let rows = json.as_array().unwrap();
        assert_eq!(rows.len(), 9);
        for key in [
            "backend",
            "device",
            "ray_kind",
            "rays",
            "mrays_per_s",
            "build_ms",
            "bytes",
            "mismatches",
        ] {
            assert!(rows.iter().all(|r| r.get(key).is_some()), "{key}");
        }
        for f in [
            "study.md",
            "study.csv",
            "study_mrays.svg",
            "study_mrays.png",
        ] {
            assert!(a.out.join(f).exists(), "{f}");
        }
        // Shadow rays are bounded (any-hit to a light point), diffuse ones are not.
        let shadow = RaySet::load(&a.out.join("rays_shadow.bin")).unwrap();
        assert!(shadow.rays.iter().all(|r| r[7].is_finite()));
        // Replay: same rays, same answers.
        let mut b = args(&dir.join("second"));
        b.rays_from = Some(a.out.clone());
        b.backends = vec!["kdtree".into()];
        run_accel(&b).unwrap();
        for k in rays::KINDS {
            let f = rays::file_name(k);
            assert_eq!(
                std::fs::read(a.out.join(&f)).unwrap(),
                std::fs::read(b.out.join(&f)).unwrap()
            );
        }
        let mut c = args(&dir.join("third"));
        c.backends = vec!["octree".into()];
        let e = run_accel(&c).err().unwrap().to_string();
        assert!(e.contains("unknown backend 'octree'"), "{e}");
        let mut c = args(&dir.join("third"));
        c.rays = vec!["caustic".into()];
        let e = run_accel(&c).err().unwrap().to_string();
        assert!(e.contains("unknown ray kind 'caustic'"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn build_sizes_parse_and_meshes_have_the_size() {
        assert_eq!(build_curve::parse_size("30k").unwrap(), 30_000);
        assert_eq!(build_curve::parse_size("1M").unwrap(), 1_000_000);
        assert!(build_curve::parse_size("lots").is_err());
        let (p, t) = build_curve::noisy_sphere(10_000);
        let m = (10_000f64 / 12.0).sqrt().round() as usize;
        assert_eq!(t.len(), 12 * m * m);
        assert!(t.iter().flatten().all(|&i| (i as usize) < p.len()));
    }
}
