//! `rayflow stress`: runs the generated stress scenes (scenes::stress) through every accel
//! backend, brute force, the offset methods, the renderer and (with `--backend gpu`) the
//! GPU ray tracer, and reports per scene: rays traced, NaN/Inf samples made and reaching
//! the film, self-intersection rate per offset method, leaks through closed meshes,
//! mismatches between backends and against brute force, CPU-vs-GPU disagreement (DESIGN §7).
//!
//! Must be zero (else the command fails): non-finite values on the film, leaks, backend
//! and brute-force mismatches, and on the GPU leaks and any-hit/closest-hit disagreements.

pub mod checks;
pub mod gpu;
pub mod rays;
pub mod report;

use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use rayflow_accel::{build_accel, AccelKind};
use rayflow_kernels::config::Variant;
use rayflow_scenes::stress::{StressInfo, STRESS_SUITE};
use rayflow_scenes::Scene;
use serde::Serialize;

use crate::render::{render, Budget, RenderOptions};
use checks::{BackendMismatch, LeakCount, SelfHits};
use rays::OffsetMethod;

/// Where the checks run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum StressBackend {
    Cpu,
    /// The CPU checks plus the GPU tracer and a GPU render.
    Gpu,
}

#[derive(Clone, Debug)]
pub struct StressOptions {
    pub backend: StressBackend,
    /// Rays of the mixed set (backends, brute force, GPU) and of the spawn set
    /// (self-intersection), per scene.
    pub rays: usize,
    /// Rays from inside closed meshes, per scene (shared among its meshes).
    pub leak_rays: usize,
    /// Smallest angle (radians) between a grazing leak ray and the face it skims.
    pub min_grazing: f32,
    /// At most this many rays of the mixed set go through brute force (also capped so a
    /// scene costs at most ~10^9 ray/triangle tests).
    pub brute_rays: usize,
    pub scenes: Vec<String>,
    /// Backends to compare; empty = every `AccelKind`.
    pub accels: Vec<AccelKind>,
    /// Render size and samples per pixel of the film check.
    pub render_size: (u32, u32),
    pub render_spp: u32,
    pub seed: u64,
    /// Print each scene's row as it finishes.
    pub verbose: bool,
}

impl Default for StressOptions {
    fn default() -> Self {
        StressOptions {
            backend: StressBackend::Cpu,
            rays: 20_000,
            leak_rays: 20_000,
            min_grazing: 1e-6,
            brute_rays: 2_000,
            scenes: STRESS_SUITE.iter().map(|s| s.to_string()).collect(),
            accels: Vec::new(),
            render_size: (64, 64),
            render_spp: 2,
            seed: 1,
            verbose: false,
        }
    }
}

/// The film check: a render through the normal renderer.
#[derive(Clone, Debug, Serialize)]
pub struct RenderCheck {
    pub backend: String,
    pub width: u32,
    pub height: u32,
    pub spp: f64,
    pub rays: u64,
    /// NaN/Inf samples the store stage counted and dropped.
    pub bad_samples: u64,
    /// Non-finite values in the film's sums after the render (must be 0).
    pub film_nonfinite: u64,
    pub seconds: f64,
    pub accel_build_seconds: f64,
    pub mrays_per_s: f64,
    pub pool_bytes: usize,
    pub mean_luminance: f64,
}

/// Everything measured on one scene.
#[derive(Clone, Debug, Serialize)]
pub struct SceneResult {
    pub spec: String,
    pub about: String,
    pub triangles: usize,
    pub scene_seconds: f64,
    pub render: RenderCheck,
    pub gpu_render: Option<RenderCheck>,
    pub reference: String,
    pub reference_build_seconds: f64,
    /// Closest + any-hit Mrays/s of the reference backend on the mixed set.
    pub reference_mrays_per_s: f64,
    pub mixed_rays: usize,
    pub mismatches: Vec<BackendMismatch>,
    pub brute: BackendMismatch,
    pub leaks: Vec<LeakCount>,
    pub self_hits: Vec<SelfHits>,
    /// The GPU column: the check, or why there is none.
    pub gpu: Result<gpu::GpuCheck, String>,
    /// Every ray traced for this scene (checks and renders).
    pub rays_traced: u64,
    /// Peak resident memory of the process so far (VmHWM), bytes.
    pub peak_rss_bytes: Option<u64>,
    pub seconds: f64,
}

impl SceneResult {
    pub fn mismatch_total(&self) -> u64 {
        self.mismatches.iter().map(|m| m.total()).sum::<u64>() + self.brute.total()
    }
    pub fn leak_rays(&self) -> usize {
        self.leaks.iter().map(|l| l.rays).sum()
    }
    pub fn leak_total(&self) -> u64 {
        self.leaks.iter().map(|l| l.escaped + l.unoccluded).sum()
    }
    pub fn self_hit(&self, m: OffsetMethod) -> Option<&SelfHits> {
        self.self_hits.iter().find(|s| s.method == m)
    }

    /// The must-be-zero checks that failed, as sentences.
    pub fn failures(&self) -> Vec<String> {
        let mut f = Vec::new();
        for r in std::iter::once(&self.render).chain(self.gpu_render.iter()) {
            if r.film_nonfinite > 0 {
                f.push(format!(
                    "{}: {} non-finite film values ({} render)",
                    self.spec, r.film_nonfinite, r.backend
                ));
            }
        }
        for l in &self.leaks {
            if l.escaped + l.unoccluded > 0 {
                f.push(format!(
                    "{}: {} of {} rays leaked out of '{}' ({} not occluded; {} of the {} grazing \
                     rays; {} also with brute force)",
                    self.spec,
                    l.escaped,
                    l.rays,
                    l.mesh,
                    l.unoccluded,
                    l.grazing_escaped,
                    l.grazing_rays,
                    l.brute_escaped
                ));
            }
        }
        for m in self.mismatches.iter().chain(std::iter::once(&self.brute)) {
            if m.total() > 0 {
                f.push(format!(
                    "{}: {} disagrees with {} on {} closest and {} any-hit of {} rays",
                    self.spec,
                    m.backend,
                    if m.backend.starts_with("brute") {
                        "the reference"
                    } else {
                        &self.reference
                    },
                    m.closest,
                    m.occluded,
                    m.rays
                ));
            }
        }
        if let Ok(g) = &self.gpu {
            if g.leaks > 0 {
                f.push(format!(
                    "{}: GPU: {} of {} leak rays escaped",
                    self.spec, g.leaks, g.leak_rays
                ));
            }
            if g.occluded_disagree > 0 {
                f.push(format!(
                    "{}: GPU any-hit disagrees with the CPU on {} of {} rays",
                    self.spec, g.occluded_disagree, g.rays
                ));
            }
        }
        f
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct StressReport {
    pub backend: StressBackend,
    pub rays: usize,
    pub leak_rays: usize,
    pub min_grazing: f32,
    pub brute_rays: usize,
    pub render_size: (u32, u32),
    pub render_spp: u32,
    pub seed: u64,
    pub scenes: Vec<SceneResult>,
    pub seconds: f64,
}

impl StressReport {
    pub fn failures(&self) -> Vec<String> {
        self.scenes.iter().flat_map(|s| s.failures()).collect()
    }
}

pub use crate::memory::peak_rss_bytes;

/// A scene and its stress description (a non-stress scene has no closed meshes).
pub fn load(spec: &str) -> Result<(Scene, StressInfo)> {
    if spec.starts_with("stress:") {
        Ok(rayflow_scenes::stress::stress_scene_info(spec)?)
    } else {
        let s = rayflow_scenes::load_scene(spec)?;
        Ok((
            s,
            StressInfo {
                closed: Vec::new(),
                about: "(not a stress scene: no closed meshes declared)".into(),
            },
        ))
    }
}

/// Render `scene` through the normal renderer and count non-finite film values.
pub fn render_check(
    scene: &Arc<Scene>,
    variant: &Variant,
    opts: &StressOptions,
) -> Result<RenderCheck> {
    let (width, height) = opts.render_size;
    let ro = RenderOptions {
        width,
        height,
        budget: Budget::Spp(opts.render_spp),
        progress: false,
        tile: 16,
        part: None,
    };
    let r = render(scene.clone(), variant, &ro)?;
    let f = &r.film;
    let film_nonfinite = f
        .sum
        .iter()
        .chain(&f.sum_odd)
        .chain(&f.sum_even)
        .filter(|v| !v.is_finite())
        .count() as u64;
    Ok(RenderCheck {
        backend: r.backend.to_string(),
        width,
        height,
        spp: r.spp,
        rays: r.rays_traced + r.shadow_rays,
        bad_samples: r.bad_samples,
        film_nonfinite,
        seconds: r.elapsed.as_secs_f64(),
        accel_build_seconds: r.build_time.as_secs_f64(),
        mrays_per_s: r.mrays_per_s(),
        pool_bytes: r.pool_bytes,
        mean_luminance: f.image().mean_luminance(),
    })
}

/// Run one scene.
pub fn run_scene(
    spec: &str,
    opts: &StressOptions,
    gpu_ctx: Option<&Arc<rayflow_pipeline::gpu::GpuContext>>,
) -> Result<SceneResult> {
    let t_scene = Instant::now();
    let (scene, info) = load(spec)?;
    let scene_seconds = t_scene.elapsed().as_secs_f64();
    let scene = Arc::new(scene);
    let g = &scene.geometry;
    let triangles = g.triangle_count();
    let seed = opts.seed;

    // The film check first, so its accel is gone before the checks build theirs.
    let cpu_variant = Variant::default().with_overrides(&[format!("seed={seed}")])?;
    let render =
        render_check(&scene, &cpu_variant, opts).with_context(|| format!("{spec}: render"))?;
    let gpu_render = match (opts.backend, gpu_ctx) {
        (StressBackend::Gpu, Some(_)) => {
            let v = cpu_variant.with_overrides(&["backend=\"gpu\"".to_string()])?;
            Some(render_check(&scene, &v, opts).with_context(|| format!("{spec}: GPU render"))?)
        }
        _ => None,
    };
    let mut rays_traced = render.rays + gpu_render.as_ref().map_or(0, |r| r.rays);

    let kinds: Vec<AccelKind> = if opts.accels.is_empty() {
        AccelKind::all().to_vec()
    } else {
        opts.accels.clone()
    };
    let reference_kind = kinds
        .iter()
        .copied()
        .find(|&k| k != AccelKind::Brute)
        .unwrap_or(AccelKind::Bvh2Fast);
    let t = Instant::now();
    let reference = build_accel(reference_kind, &g.positions, &g.triangles)
        .map_err(|e| anyhow::anyhow!("{spec}: building {reference_kind}: {e}"))?;
    let reference_build_seconds = t.elapsed().as_secs_f64();

    let mixed = rays::mixed_rays(&scene, opts.rays, seed);
    let (want_hits, want_occ, secs) = checks::trace_all(reference.as_ref(), &mixed);
    let reference_mrays_per_s = 2.0 * mixed.len() as f64 / secs.max(1e-9) / 1e6;
    rays_traced += 2 * mixed.len() as u64;
    let mut mismatches = vec![checks::self_consistency(
        reference_kind.name(),
        &want_hits,
        &want_occ,
    )];
    for &k in &kinds {
        if k == reference_kind || k == AccelKind::Brute {
            continue;
        }
        let t = Instant::now();
        let accel = build_accel(k, &g.positions, &g.triangles)
            .map_err(|e| anyhow::anyhow!("{spec}: building {k}: {e}"))?;
        let build = t.elapsed().as_secs_f64();
        mismatches.push(checks::compare(
            k.name(),
            accel.as_ref(),
            &mixed,
            usize::MAX,
            &want_hits,
            &want_occ,
            build,
        ));
        rays_traced += 2 * mixed.len() as u64;
    }
    // Brute force on a prefix of the mixed set (every kind of ray is in any 8 in a row).
    let brute_n = brute_subsample(opts.brute_rays, mixed.len(), triangles);
    let brute_accel = build_accel(AccelKind::Brute, &g.positions, &g.triangles)
        .map_err(|e| anyhow::anyhow!("{spec}: building brute: {e}"))?;
    let brute = checks::compare(
        "brute",
        brute_accel.as_ref(),
        &mixed,
        brute_n,
        &want_hits,
        &want_occ,
        0.0,
    );
    rays_traced += 2 * brute_n as u64;

    // Leaks.
    let surfaces = rays::surface_triangles(&scene, &info.closed);
    let per_mesh = if info.closed.is_empty() {
        0
    } else {
        opts.leak_rays.div_ceil(info.closed.len())
    };
    let mut leaks = Vec::new();
    let mut leak_sets = Vec::new();
    for (k, (mesh, surface)) in info.closed.iter().zip(&surfaces).enumerate() {
        let (set, grazing) = rays::leak_rays(
            &scene,
            mesh,
            surface,
            per_mesh,
            seed.wrapping_add(k as u64),
            opts.min_grazing,
        );
        leaks.push(checks::leaks(
            reference.as_ref(),
            brute_accel.as_ref(),
            &g.tri_object,
            &mesh.name,
            &mesh.objects,
            &set,
            &grazing,
        ));
        rays_traced += 2 * set.len() as u64;
        if opts.backend == StressBackend::Gpu {
            leak_sets.push((mesh.objects.clone(), set));
        }
    }

    // Self-intersection per offset method, on the same spawn points.
    let spawns = rays::spawns(&scene, &want_hits, opts.rays, seed);
    let self_hits: Vec<SelfHits> = OffsetMethod::ALL
        .iter()
        .map(|&m| checks::self_hits(reference.as_ref(), &spawns, m))
        .collect();
    rays_traced += OffsetMethod::ALL.len() as u64 * spawns.len() as u64;
    drop(reference);
    drop(brute_accel);

    let gpu = match (opts.backend, gpu_ctx) {
        (StressBackend::Cpu, _) => Err("gpu: not run (--backend cpu)".to_string()),
        (StressBackend::Gpu, None) => Err("gpu: not available".to_string()),
        (StressBackend::Gpu, Some(ctx)) => {
            match gpu::check(ctx, &scene, &mixed, &want_hits, &want_occ, &leak_sets) {
                Ok(c) => {
                    rays_traced += 2 * c.rays as u64 + c.leak_rays as u64;
                    Ok(c)
                }
                Err(e) => Err(format!("gpu: error: {e:#}")),
            }
        }
    };

    Ok(SceneResult {
        spec: spec.to_string(),
        about: info.about,
        triangles,
        scene_seconds,
        render,
        gpu_render,
        reference: reference_kind.name().to_string(),
        reference_build_seconds,
        reference_mrays_per_s,
        mixed_rays: mixed.len(),
        mismatches,
        brute,
        leaks,
        self_hits,
        gpu,
        rays_traced,
        peak_rss_bytes: peak_rss_bytes(),
        seconds: t_scene.elapsed().as_secs_f64(),
    })
}

/// Rays of the brute-force subsample: at most `wanted`, the set's size, and ~10^9
/// ray/triangle tests (at least 16 rays; 100 on 10^7 triangles).
pub fn brute_subsample(wanted: usize, set: usize, triangles: usize) -> usize {
    let budget = (1e9 / triangles.max(1) as f64) as usize;
    wanted.min(set).min(budget.max(16))
}

/// Run every scene of `opts`.
pub fn run(opts: &StressOptions) -> Result<StressReport> {
    if opts.rays == 0 {
        bail!("--rays must be at least 1");
    }
    let t0 = Instant::now();
    let ctx = match opts.backend {
        StressBackend::Cpu => None,
        StressBackend::Gpu => Some(gpu::context().context("--backend gpu")?),
    };
    let mut scenes = Vec::new();
    for spec in &opts.scenes {
        let r = run_scene(spec, opts, ctx.as_ref())?;
        if opts.verbose {
            eprintln!("{}", report::row_line(&r));
        }
        scenes.push(r);
    }
    Ok(StressReport {
        backend: opts.backend,
        rays: opts.rays,
        leak_rays: opts.leak_rays,
        min_grazing: opts.min_grazing,
        brute_rays: opts.brute_rays,
        render_size: opts.render_size,
        render_spp: opts.render_spp,
        seed: opts.seed,
        scenes,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The scene list of `--scenes`: names, `all` (the suite) and `suite` expanded.
pub fn expand_scenes(list: &[String]) -> Vec<String> {
    if list.is_empty() {
        return STRESS_SUITE.iter().map(|s| s.to_string()).collect();
    }
    let mut out = Vec::new();
    for s in list {
        match s.trim() {
            "all" | "suite" => out.extend(STRESS_SUITE.iter().map(|s| s.to_string())),
            "" => {}
            t => out.push(t.to_string()),
        }
    }
    out
}

/// `rayflow stress` flags.
#[derive(clap::Args, Debug)]
pub struct StressArgs {
    /// cpu: the CPU checks; gpu: also the GPU ray tracer (CPU-vs-GPU column) and a GPU render.
    #[arg(long, default_value = "cpu")]
    pub backend: String,
    /// Rays per scene of the mixed set (every backend, brute-force prefix, GPU) and of the
    /// spawned set (self-intersection, per offset method).
    #[arg(long, default_value_t = 20_000)]
    pub rays: usize,
    /// Rays from inside closed meshes, per scene (default: --rays).
    #[arg(long)]
    pub leak_rays: Option<usize>,
    /// Smallest grazing angle (radians) of the grazing leak rays (log-uniform up to 1e-2).
    #[arg(long, default_value_t = 1e-6)]
    pub min_grazing: f32,
    /// At most this many rays through brute force per scene (fewer on big scenes: at most
    /// ~1e9 ray/triangle tests).
    #[arg(long, default_value_t = 2_000)]
    pub brute_rays: usize,
    /// Scenes, comma-separated or repeated: stress specs, `all` (the suite), or any scene
    /// `render` accepts. Default: the suite.
    #[arg(long, value_delimiter = ',')]
    pub scenes: Vec<String>,
    /// Backends to compare (default: every accel kind).
    #[arg(long, value_delimiter = ',')]
    pub accels: Vec<String>,
    /// Size of the film-check render.
    #[arg(long, value_parser = crate::cli::parse_size, default_value = "64x64")]
    pub size: (u32, u32),
    /// Samples per pixel of the film-check render.
    #[arg(long, default_value_t = 2)]
    pub spp: u32,
    /// Write stress.json and stress.md here.
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The `stress` command.
pub fn cmd_stress(a: StressArgs) -> Result<()> {
    let backend = match a.backend.trim().to_ascii_lowercase().as_str() {
        "cpu" => StressBackend::Cpu,
        "gpu" => StressBackend::Gpu,
        other => bail!("--backend '{other}': expected cpu or gpu"),
    };
    let accels = a
        .accels
        .iter()
        .map(|n| {
            AccelKind::parse(n).with_context(|| {
                format!(
                    "--accels: unknown accel '{n}' (known: {})",
                    AccelKind::all()
                        .iter()
                        .map(|k| k.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let opts = StressOptions {
        backend,
        rays: a.rays,
        leak_rays: a.leak_rays.unwrap_or(a.rays),
        min_grazing: a.min_grazing,
        brute_rays: a.brute_rays,
        scenes: expand_scenes(&a.scenes),
        accels,
        render_size: a.size,
        render_spp: a.spp,
        seed: a.seed,
        verbose: true,
    };
    let rep = run(&opts)?;
    print!("{}", report::table(&rep));
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let json = dir.join("stress.json");
        std::fs::write(&json, serde_json::to_string_pretty(&rep)?)
            .with_context(|| format!("writing {}", json.display()))?;
        let md = dir.join("stress.md");
        std::fs::write(&md, report::markdown(&rep))
            .with_context(|| format!("writing {}", md.display()))?;
        println!("wrote {} and {}", json.display(), md.display());
    }
    let failures = rep.failures();
    if !failures.is_empty() {
        for f in &failures {
            eprintln!("FAIL {f}");
        }
        bail!("stress: {} must-be-zero checks failed", failures.len());
    }
    println!("stress: every must-be-zero check is zero");
    Ok(())
}
