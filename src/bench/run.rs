//! Running a suite: check every variant against every scene before anything renders, make
//! or reuse the references, then render every run and measure it against its reference.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context, Result};

use rayflow_kernels::config::{Backend, ConfigError, Variant};
use rayflow_scenes::Scene;
use serde::{Deserialize, Serialize};

use super::suite::{BudgetLevel, Suite, SuiteScene, SuiteVariant};
use crate::image_io::{self, RgbImage};
use crate::reference::{render_reference, AddSamples, ReferenceSpec};
use crate::render::{Budget, RenderOptions, RenderReport};

/// How [`run_suite`] runs.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Progress bars on stderr.
    pub progress: bool,
    /// Skip runs whose variant is invalid instead of failing (also `skip_invalid` in the suite).
    pub skip_invalid: bool,
    /// Reference cache folder; overrides the suite's `reference_dir` (default OUT/references).
    pub reference_dir: Option<PathBuf>,
    /// Between runs, after waiting for the shared GPU context, submit one tiny probe and
    /// wait for it too (`render_gpu::settle_shared_gpu_context`); off only waits.
    pub settle_probe: bool,
    /// Run only the run of this index in the suite's order (`rayflow bench --run I`, one job
    /// of [`job_lines`]) and write its record to OUT/runs/I.json for `--collect`.
    pub only_run: Option<usize>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            progress: false,
            skip_invalid: false,
            reference_dir: None,
            settle_probe: true,
            only_run: None,
        }
    }
}

/// One stage's time in one run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StageTime {
    pub stage: String,
    pub seconds: f64,
    pub calls: u64,
}

/// One row of results.csv / results.json. Optional fields are `null` where they do not
/// apply (a skipped run, an integrator without a cache).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    pub scene: String,
    pub width: u32,
    pub height: u32,
    pub variant: String,
    pub overrides: Vec<String>,
    pub integrator: Option<String>,
    pub accel: Option<String>,
    pub backend: Option<String>,
    pub budget_kind: String,
    pub budget: f64,
    pub rep: u32,
    pub seed: Option<u64>,
    /// `ok`, `skipped` (invalid variant, with `reason`) or `failed` (error while running).
    pub status: String,
    pub reason: Option<String>,
    pub seconds: Option<f64>,
    pub spp: Option<f64>,
    pub rays_traced: Option<u64>,
    pub shadow_rays: Option<u64>,
    pub mrays_per_s: Option<f64>,
    pub accel_build_seconds: Option<f64>,
    pub cache_build_seconds: Option<f64>,
    pub cache_records: Option<u64>,
    /// Bytes of the executor's pools (paths, rays, queues), without the film.
    pub pool_bytes: Option<u64>,
    pub accel_bytes: Option<u64>,
    /// The process's peak resident set so far (VmHWM; monotonic over the suite).
    pub peak_rss_bytes: Option<u64>,
    pub bad_samples: Option<u64>,
    pub rmse: Option<f64>,
    pub rel_mse: Option<f64>,
    pub smape: Option<f64>,
    pub flip: Option<f64>,
    pub mean_lum_test: Option<f64>,
    pub mean_lum_ref: Option<f64>,
    /// The largest single-pixel relative squared error and its pixel.
    pub worst_pixel_rel_se: Option<f64>,
    pub worst_pixel: Option<(u32, u32)>,
    /// `gpu` (timestamp queries) or `cpu` (wall time per stage on the CPU executor).
    pub stage_clock: Option<String>,
    pub stage_seconds: Vec<StageTime>,
    /// PNG of the image and of the relMSE heatmap (first repetition), relative to OUT.
    pub image: Option<String>,
    pub heatmap: Option<String>,
}

impl RunRecord {
    /// The named error metric of an `ok` run.
    pub fn metric(&self, name: &str) -> Option<f64> {
        match name {
            "rel_mse" => self.rel_mse,
            "rmse" => self.rmse,
            "smape" => self.smape,
            "flip" => self.flip,
            "worst_pixel_rel_se" => self.worst_pixel_rel_se,
            _ => None,
        }
    }
}

/// A scene's reference, as the summary reports it.
#[derive(Clone, Debug, Serialize)]
pub struct ReferenceRecord {
    pub scene: String,
    pub path: String,
    pub width: u32,
    pub height: u32,
    /// `null` for a reference not made by `rayflow reference` (no rayflow sidecar).
    pub spp: Option<u32>,
    pub rel_mse_estimate: Option<f64>,
    pub rendered_now: bool,
}

/// What a suite run produced.
#[derive(Clone, Debug, Serialize)]
pub struct BenchResults {
    pub suite: String,
    pub suite_file: String,
    pub baseline: String,
    pub metric: String,
    pub repetitions: u32,
    pub error_levels: Option<Vec<f64>>,
    pub references: Vec<ReferenceRecord>,
    pub runs: Vec<RunRecord>,
}

/// A variant resolved for one scene, or why it cannot run.
struct Planned<'a> {
    scene: usize,
    variant: &'a SuiteVariant,
    resolved: std::result::Result<Variant, String>,
}

/// Resolves every variant for every scene (no rendering). Returns the plan and the
/// loaded scenes; fails with every problem listed unless invalid runs may be skipped.
fn plan<'a>(suite: &'a Suite, skip_invalid: bool) -> Result<(Vec<Planned<'a>>, Vec<Arc<Scene>>)> {
    let base = suite.base_variant()?;
    let mut scenes = Vec::new();
    for s in &suite.scenes {
        let scene = rayflow_scenes::load_scene(&s.spec)
            .with_context(|| format!("{}: scene '{}'", s.at, s.spec))?;
        scenes.push(Arc::new(scene));
    }
    let mut out = Vec::new();
    let mut problems: Vec<(String, Vec<String>)> = Vec::new();
    for (si, scene) in scenes.iter().enumerate() {
        let features = scene.features();
        for v in &suite.variants {
            let resolved = resolve_variant(&base, v).and_then(|var| {
                // the variant's source names the suite line and the variant
                check_runnable(&features, &var).map_err(|e| e.to_string())?;
                Ok(var)
            });
            if let Err(e) = &resolved {
                let label = suite.scenes[si].label.clone();
                match problems.iter_mut().find(|(m, _)| m == e) {
                    Some((_, scenes)) => scenes.push(label),
                    None => problems.push((e.clone(), vec![label])),
                }
            }
            out.push(Planned {
                scene: si,
                variant: v,
                resolved,
            });
        }
    }
    if !problems.is_empty() && !skip_invalid {
        bail!(
            "{}: {} invalid variant(s), nothing was run (set `skip_invalid = true` in [suite] or pass --skip-invalid to skip them):\n  {}",
            suite.file.display(),
            problems.len(),
            problems
                .iter()
                .map(|(m, scenes)| format!("{m} (scene {})", scenes.join(", ")))
                .collect::<Vec<_>>()
                .join("\n  ")
        );
    }
    Ok((out, scenes))
}

/// The variant of a suite entry; an error names the suite line of the override and the key.
fn resolve_variant(base: &Variant, v: &SuiteVariant) -> std::result::Result<Variant, String> {
    let mut var = base.clone();
    for (set, origin) in v.sets.iter().zip(&v.set_origins) {
        var = var.with_overrides(std::slice::from_ref(set)).map_err(
            |ConfigError { key, msg, .. }| {
                format!(
                    "{origin}: variant '{}': override '{set}': key '{key}': {msg}",
                    v.name
                )
            },
        )?;
    }
    var.source = format!("{}: variant '{}'", v.at, v.name);
    Ok(var)
}

/// Whether this build can run the variant on the scene: integrator graph and accel name.
fn check_runnable(features: &rayflow_scenes::SceneFeatures, v: &Variant) -> Result<()> {
    crate::integrators::build_graph(features, v).map_err(|e| anyhow::anyhow!("{e}"))?;
    if v.backend == Backend::Gpu {
        v.accel
            .gpu_walk()
            .map_err(|e| anyhow::anyhow!("{}: key 'accel': {e}", v.source))?;
    }
    Ok(())
}

fn film_size(s: &SuiteScene, scene: &Scene) -> (u32, u32) {
    s.size.unwrap_or((scene.width, scene.height))
}

/// (scene label, variant name, `Ok` or the reason the run would be skipped).
pub type PlannedRun = (String, String, std::result::Result<(), String>);

/// The plan without running it: per scene and variant, the overrides and whether it can
/// run here (`Err` = the reason it would be skipped). Fails only on a scene that does not
/// load or a base variant file that does not parse.
pub fn check_suite(suite: &Suite) -> Result<Vec<PlannedRun>> {
    let (planned, _) = plan(suite, true)?;
    Ok(planned
        .iter()
        .map(|p| {
            (
                suite.scenes[p.scene].label.clone(),
                p.variant.name.clone(),
                p.resolved.as_ref().map(|_| ()).map_err(|e| e.clone()),
            )
        })
        .collect())
}

/// Makes or reuses each scene's reference.
fn references(
    suite: &Suite,
    scenes: &[Arc<Scene>],
    dir: &Path,
    progress: bool,
) -> Result<(Vec<RgbImage>, Vec<ReferenceRecord>)> {
    let mut images = Vec::new();
    let mut records = Vec::new();
    for (s, scene) in suite.scenes.iter().zip(scenes) {
        let (w, h) = film_size(s, scene);
        let path = s
            .reference
            .clone()
            .unwrap_or_else(|| dir.join(format!("{}_{w}x{h}.exr", s.label)));
        let sidecar = image_io::sidecar_path(&path);
        let foreign = path.exists()
            && !std::fs::read_to_string(&sidecar)
                .map(|t| t.contains(crate::reference::SIDECAR_KIND))
                .unwrap_or(false);
        if foreign {
            // Someone else's reference (e.g. another renderer's): use it as it is.
            let img = image_io::read_exr(&path)?;
            if (img.width, img.height) != (w, h) {
                bail!(
                    "{}: reference {} is {}x{}, the scene renders at {w}x{h}",
                    s.at,
                    path.display(),
                    img.width,
                    img.height
                );
            }
            records.push(ReferenceRecord {
                scene: s.label.clone(),
                path: path.display().to_string(),
                width: w,
                height: h,
                spp: None,
                rel_mse_estimate: None,
                rendered_now: false,
            });
            images.push(img);
            continue;
        }
        if progress {
            eprintln!(
                "reference {} {w}x{h}: {} spp at {}",
                s.label,
                s.reference_spp,
                path.display()
            );
        }
        let spec = ReferenceSpec::new(&s.spec, Some((w, h)));
        let r = render_reference(&spec, &path, AddSamples::UpTo(s.reference_spp), progress)
            .with_context(|| format!("{}: reference for scene '{}'", s.at, s.label))?;
        records.push(ReferenceRecord {
            scene: s.label.clone(),
            path: path.display().to_string(),
            width: w,
            height: h,
            spp: Some(r.spp),
            rel_mse_estimate: r.sidecar["noise"]["rel_mse_estimate"].as_f64(),
            rendered_now: r.added > 0,
        });
        images.push(r.image);
    }
    Ok((images, records))
}

/// Runs a suite into `out`: results.csv, results.json, plots/, images/, summary.md.
pub fn run_suite(suite: &Suite, out: &Path, opts: &BenchOptions) -> Result<BenchResults> {
    crate::render_gpu::share_gpu_context();
    let skip_invalid = opts.skip_invalid || suite.skip_invalid;
    let (planned, scenes) = plan(suite, skip_invalid)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let ref_dir = reference_dir(suite, out, opts);
    let (ref_images, ref_records) = references(suite, &scenes, &ref_dir, opts.progress)?;

    let total = suite.run_count() as u64;
    let bar = opts.progress.then(|| {
        let b = indicatif::ProgressBar::new(total);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} bench [{elapsed_precise}] {bar:30} {pos}/{len} runs (eta {eta}) {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        b
    });
    // Variants innermost: the runs of one budget and repetition go round all the variants
    // before the next, so a burst of load on this shared machine hits every variant alike
    // rather than the few that happened to run then.
    let results_of = |runs: &[RunRecord]| results(suite, ref_records.clone(), runs.to_vec());
    let mut runs = Vec::new();
    // The run's index in the suite's order (the jobs of `job_lines`).
    let mut index = 0usize;
    for (si, (s, scene)) in suite.scenes.iter().zip(&scenes).enumerate() {
        let (w, h) = film_size(s, scene);
        for budget in &suite.budgets {
            for rep in 0..suite.repetitions {
                for p in planned.iter().filter(|p| p.scene == si) {
                    index += 1;
                    if opts.only_run.is_some_and(|i| i != index - 1) {
                        continue;
                    }
                    if let Some(b) = &bar {
                        b.set_message(format!(
                            "{} | {} | {} | rep {rep}",
                            s.label,
                            p.variant.name,
                            budget.label()
                        ));
                    }
                    let mut rec = empty_record(s, w, h, p.variant, budget, rep);
                    match &p.resolved {
                        Err(reason) => {
                            rec.status = "skipped".into();
                            rec.reason = Some(reason.clone());
                        }
                        Ok(v) => {
                            let mut v = v.clone();
                            v.seed = v.seed.wrapping_add(rep as u64);
                            let save = (rep == 0).then(|| image_paths(out, s, p.variant, budget));
                            warm_up(suite, scene, &v, (w, h), budget, opts.settle_probe)?;
                            // The run's first timed GPU loop warms the GPU's clocks first
                            // (the CPU's work between runs lets them fall).
                            crate::render_gpu::arm_clock_warmup();
                            let measured =
                                measure(scene, &v, (w, h), budget, &ref_images[si], out, save);
                            crate::render_gpu::disarm_clock_warmup();
                            // The run's GPU buffers are freed here, off the next run's
                            // clock. A GPU that cannot settle fails the next run, which
                            // records why; this run's figures stand.
                            match crate::render_gpu::settle_shared_gpu_context(opts.settle_probe) {
                                Ok(s) => tracing::debug!(
                                    target: crate::render_gpu::BATCH_LOG,
                                    "bench: GPU settled in {s:.4} s"
                                ),
                                Err(e) => eprintln!("bench: {e:#}"),
                            }
                            match measured {
                                Ok(m) => fill(&mut rec, &v, m),
                                Err(e) => {
                                    rec.status = "failed".into();
                                    rec.reason = Some(format!("{e:#}"));
                                    rec.seed = Some(v.seed);
                                }
                            }
                        }
                    }
                    if opts.only_run.is_some() {
                        let dir = out.join("runs");
                        std::fs::create_dir_all(&dir)
                            .with_context(|| format!("creating {}", dir.display()))?;
                        let p = run_file(out, index - 1);
                        std::fs::write(&p, serde_json::to_string_pretty(&rec)? + "\n")
                            .with_context(|| format!("writing {}", p.display()))?;
                    }
                    runs.push(rec);
                    if let Some(b) = &bar {
                        b.inc(1);
                    }
                }
            }
        }
        // The files are rewritten after every scene but the last, so a bench that is cut
        // off (a device call's time limit, a shared machine's kill) keeps the finished scenes.
        if si + 1 < suite.scenes.len() && opts.only_run.is_none() {
            super::output::write_all(&results_of(&runs), suite, out)?;
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let Some(i) = opts.only_run {
        anyhow::ensure!(
            !runs.is_empty(),
            "{}: --run {i}: the suite has {index} runs (0 to {})",
            suite.file.display(),
            index.saturating_sub(1)
        );
        return Ok(results_of(&runs));
    }
    let results = results_of(&runs);
    super::output::write_all(&results, suite, out)?;
    Ok(results)
}

/// Where `rayflow bench --run I` writes run I's record.
fn run_file(out: &Path, index: usize) -> PathBuf {
    out.join("runs").join(format!("{index:05}.json"))
}

/// The suite's runs as jobs, one command line each (`rayflow bench --jobs`): every job runs
/// one run (`--run I`) into `out`, from any machine that sees `out`; `rayflow bench
/// --collect` then builds the results from their records. `flags` are the options that
/// shape the suite (`--scenes`, `--repetitions`, `--references`, `--skip-invalid`), repeated
/// in every line so that the jobs' run indices are this suite's.
pub fn job_lines(suite: &Suite, out: &Path, flags: &[String]) -> Vec<String> {
    let flags: String = flags.iter().map(|f| format!(" {f}")).collect();
    (0..suite.run_count())
        .map(|i| {
            format!(
                "rayflow bench {} --out {}{flags} --run {i} --quiet",
                suite.file.display(),
                out.display()
            )
        })
        .collect()
}

/// The results of a suite whose runs ran as jobs (`--run I` into `out`): every run's record,
/// in the suite's order, with the references' records, written as `run_suite` writes them.
/// A missing record is an error naming the run.
pub fn collect(suite: &Suite, out: &Path, opts: &BenchOptions) -> Result<BenchResults> {
    let (_, scenes) = plan(suite, true)?;
    let ref_dir = reference_dir(suite, out, opts);
    let (_, references) = references(suite, &scenes, &ref_dir, opts.progress)?;
    let mut runs = Vec::new();
    let mut missing = Vec::new();
    for i in 0..suite.run_count() {
        let p = run_file(out, i);
        match std::fs::read_to_string(&p) {
            Ok(text) => runs.push(
                serde_json::from_str::<RunRecord>(&text)
                    .with_context(|| format!("{}: not a run record", p.display()))?,
            ),
            Err(_) => missing.push(i.to_string()),
        }
    }
    anyhow::ensure!(
        missing.is_empty(),
        "{}: the records of runs {} are missing (rayflow bench --run I)",
        out.join("runs").display(),
        missing.join(", ")
    );
    let results = results(suite, references, runs);
    super::output::write_all(&results, suite, out)?;
    Ok(results)
}

/// The reference cache folder: the option's, else the suite's, else OUT/references.
fn reference_dir(suite: &Suite, out: &Path, opts: &BenchOptions) -> PathBuf {
    opts.reference_dir
        .clone()
        .or_else(|| suite.reference_dir.clone())
        .unwrap_or_else(|| out.join("references"))
}

/// The suite's results over `runs`.
fn results(suite: &Suite, references: Vec<ReferenceRecord>, runs: Vec<RunRecord>) -> BenchResults {
    BenchResults {
        suite: suite.name.clone(),
        suite_file: suite.file.display().to_string(),
        baseline: suite.baseline.clone(),
        metric: suite.metric.clone(),
        repetitions: suite.repetitions,
        error_levels: suite.error_levels.clone(),
        references,
        runs,
    }
}

fn empty_record(
    s: &SuiteScene,
    w: u32,
    h: u32,
    v: &SuiteVariant,
    budget: &BudgetLevel,
    rep: u32,
) -> RunRecord {
    RunRecord {
        scene: s.label.clone(),
        width: w,
        height: h,
        variant: v.name.clone(),
        overrides: v.sets.clone(),
        integrator: None,
        accel: None,
        backend: None,
        budget_kind: budget.kind().into(),
        budget: budget.value(),
        rep,
        seed: None,
        status: "ok".into(),
        reason: None,
        seconds: None,
        spp: None,
        rays_traced: None,
        shadow_rays: None,
        mrays_per_s: None,
        accel_build_seconds: None,
        cache_build_seconds: None,
        cache_records: None,
        pool_bytes: None,
        accel_bytes: None,
        peak_rss_bytes: None,
        bad_samples: None,
        rmse: None,
        rel_mse: None,
        smape: None,
        flip: None,
        mean_lum_test: None,
        mean_lum_ref: None,
        worst_pixel_rel_se: None,
        worst_pixel: None,
        stage_clock: None,
        stage_seconds: Vec::new(),
        image: None,
        heatmap: None,
    }
}

/// File names (relative to OUT) of a run's image and heatmap.
fn image_paths(out: &Path, s: &SuiteScene, v: &SuiteVariant, b: &BudgetLevel) -> (PathBuf, String) {
    let slug: String = v
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let rel = format!("images/{}/{slug}__{}", s.label, b.label());
    (out.join(&rel), rel)
}

struct Measured {
    report: RenderReport,
    /// (cache build seconds, records) when the integrator built an irradiance cache.
    cache: Option<(f64, u64)>,
    metrics: crate::metrics::ErrorMetrics,
    image: Option<String>,
    heatmap: Option<String>,
}

/// The suite's untimed renders before a run (`warmup`, default 0): the same variant, size
/// and budget kind (so the same pool is allocated), at most 0.1 s or the run's samples, to
/// take one-time costs off a run's clock. Not the default: slow short-budget batches come
/// from the last run's buffers being freed during the next run, which a warm-up does not
/// change and `settle_shared_gpu_context` does.
fn warm_up(
    suite: &Suite,
    scene: &Arc<Scene>,
    v: &Variant,
    (w, h): (u32, u32),
    budget: &BudgetLevel,
    settle_probe: bool,
) -> Result<()> {
    let runs = suite.warmup.unwrap_or(0);
    let opts = RenderOptions {
        width: w,
        height: h,
        budget: match *budget {
            BudgetLevel::Spp(n) => Budget::Spp(n),
            BudgetLevel::Seconds(s) => Budget::Seconds(s.min(0.1)),
        },
        progress: false,
        tile: 16,
        part: None,
    };
    for _ in 0..runs {
        render_measuring_cache(scene, v, &opts).context("warm-up render")?;
        crate::render_gpu::settle_shared_gpu_context(settle_probe)?;
    }
    Ok(())
}

fn measure(
    scene: &Arc<Scene>,
    v: &Variant,
    (w, h): (u32, u32),
    budget: &BudgetLevel,
    reference: &RgbImage,
    _out: &Path,
    save: Option<(PathBuf, String)>,
) -> Result<Measured> {
    let opts = RenderOptions {
        width: w,
        height: h,
        budget: match *budget {
            BudgetLevel::Spp(n) => Budget::Spp(n),
            BudgetLevel::Seconds(s) => Budget::Seconds(s),
        },
        progress: false,
        tile: 16,
        part: None,
    };
    let (report, cache) = render_measuring_cache(scene, v, &opts)?;
    let img = report.film.image();
    let metrics = crate::metrics::compare(&img, reference).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (mut image, mut heatmap) = (None, None);
    if let Some((base, rel)) = save {
        if let Some(dir) = base.parent() {
            std::fs::create_dir_all(dir)?;
        }
        // format!, not with_extension: variant names may contain dots (shadow.rays=4).
        image_io::write_png(Path::new(&format!("{}.png", base.display())), &img, 0.0)?;
        image_io::write_exr(Path::new(&format!("{}.exr", base.display())), &img)?;
        let (hw, hh, rgb) = crate::metrics::rel_mse_heatmap(&img, reference);
        let hm = PathBuf::from(format!("{}_heatmap.png", base.display()));
        image_io::write_png_rgb8(&hm, hw, hh, &rgb)?;
        image = Some(format!("{rel}.png"));
        heatmap = Some(format!("{rel}_heatmap.png"));
    }
    Ok(Measured {
        report,
        cache,
        metrics,
        image,
        heatmap,
    })
}

fn fill(rec: &mut RunRecord, v: &Variant, m: Measured) {
    let r = &m.report;
    rec.integrator = Some(v.integrator.name().to_string());
    rec.accel = Some(r.accel.backend.clone());
    rec.backend = Some(r.backend.to_string());
    rec.seed = Some(v.seed);
    rec.seconds = Some(r.elapsed.as_secs_f64());
    rec.spp = Some(r.spp);
    rec.rays_traced = Some(r.rays_traced);
    rec.shadow_rays = Some(r.shadow_rays);
    rec.mrays_per_s = Some(r.mrays_per_s());
    rec.accel_build_seconds = Some(r.build_time.as_secs_f64());
    rec.cache_build_seconds = m.cache.map(|c| c.0);
    rec.cache_records = m.cache.map(|c| c.1);
    rec.pool_bytes = Some(r.pool_bytes as u64);
    rec.accel_bytes = Some(r.accel.bytes as u64);
    rec.peak_rss_bytes = crate::memory::peak_rss_bytes();
    rec.bad_samples = Some(r.bad_samples);
    rec.rmse = Some(m.metrics.rmse);
    rec.rel_mse = Some(m.metrics.rel_mse);
    rec.smape = Some(m.metrics.smape);
    rec.flip = Some(m.metrics.flip);
    rec.mean_lum_test = Some(m.metrics.mean_lum_test);
    rec.mean_lum_ref = Some(m.metrics.mean_lum_ref);
    rec.worst_pixel_rel_se = Some(m.metrics.worst_pixel_rel_se);
    rec.worst_pixel = Some(m.metrics.worst_pixel);
    rec.stage_clock = Some(if r.backend == "gpu" { "gpu" } else { "cpu" }.into());
    rec.stage_seconds = r
        .timings
        .stages
        .iter()
        .map(|(n, d, c)| StageTime {
            stage: n.to_string(),
            seconds: d.as_secs_f64(),
            calls: *c,
        })
        .collect();
    rec.image = m.image;
    rec.heatmap = m.heatmap;
}

/// Renders through the one dispatch ([`crate::render::render_outcome`]) and, where the
/// integrator builds an irradiance cache first, returns its build time and record count
/// (`None` = no cache, written as null).
fn render_measuring_cache(
    scene: &Arc<Scene>,
    v: &Variant,
    opts: &RenderOptions,
) -> Result<(RenderReport, Option<(f64, u64)>)> {
    let outcome = crate::render::render_outcome(scene.clone(), v, opts)?;
    let cache = outcome
        .cache
        .map(|c| (c.seconds, c.built.cache.records.len() as u64));
    Ok((outcome.report, cache))
}
