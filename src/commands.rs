//! The CLI commands, as library functions so tests can call them.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use rayflow_kernels::config::{Integrator, Variant};
use serde_json::json;

use crate::cli::{Cli, Command, CompareArgs, GraphArgs, RenderArgs, VariantArgs};
use crate::image_io;
use crate::render::{Budget, RenderOptions};

pub fn run(cli: Cli) -> Result<()> {
    crate::setup::install(crate::setup::Setup::from_cli(&cli));
    match cli.command {
        Command::Render(a) => cmd_render(a),
        Command::Graph(a) => cmd_graph(a),
        Command::Compare(a) => cmd_compare(a),
        Command::Merge(a) => crate::parts::cmd_merge(a),
        Command::Reference(a) => crate::reference::cmd_reference(a),
        Command::Bench(a) => crate::bench::cmd_bench(a),
        Command::Study(a) => crate::study::run(a),
        Command::Stress(a) => crate::stress::cmd_stress(a),
    }
}

/// The variant from --variant and the overrides.
pub fn resolve_variant(a: &VariantArgs) -> Result<Variant> {
    let base = match &a.variant {
        Some(p) => Variant::load(p)?,
        None => Variant::default(),
    };
    Ok(base.with_overrides(&a.overrides())?)
}

/// Load a scene and print, once, what its loader approximated or ignored.
pub fn load_scene(spec: &str) -> Result<rayflow_scenes::Scene> {
    let scene = rayflow_scenes::load_scene(spec)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    Ok(scene)
}

fn cmd_graph(a: GraphArgs) -> Result<()> {
    let variant = resolve_variant(&a.variant)?;
    let scene = load_scene(&a.scene)?;
    let graph = crate::integrators::build_graph(&scene.features(), &variant)?;
    print!("{}", graph.to_text());
    if let Some(p) = &a.dot {
        std::fs::write(p, graph.to_dot()).with_context(|| format!("writing {}", p.display()))?;
        println!("DOT written to {}", p.display());
    }
    Ok(())
}

/// The render's output names, checked before anything loads or renders: each flag writes one
/// format, and a name whose extension asks for another is an error naming the flag and the
/// path (PNG bytes under a `.jpg` name, EXR bytes under a `.png` one, are refused).
pub fn check_render_outputs(a: &RenderArgs) -> Result<()> {
    let ldr = [
        ("-o/--output", &a.output),
        ("--sample-map", &a.sample_map),
        ("--cache-records", &a.cache_records),
    ];
    for (flag, path) in ldr {
        if let Some(p) = path {
            image_io::LdrFormat::from_path(p).map_err(|e| anyhow::anyhow!("{flag} {e}"))?;
        }
    }
    if let Some(p) = &a.exr {
        image_io::check_exr_path(p).map_err(|e| anyhow::anyhow!("--exr {e}"))?;
    }
    Ok(())
}

fn cmd_render(a: RenderArgs) -> Result<()> {
    check_render_outputs(&a)?;
    let variant = resolve_variant(&a.variant)?;
    // On the GPU a scene that cannot fit stops before it is generated (its size known from
    // its name) or else before its accel is built.
    let on_gpu = variant.backend == rayflow_kernels::config::Backend::Gpu;
    let known = rayflow_scenes::known_size(&a.scene);
    if let (true, Some(size)) = (on_gpu, &known) {
        crate::render_gpu::preflight(&a.scene, size)?;
    }
    let scene = Arc::new(load_scene(&a.scene)?);
    crate::memory::log("loading the scene");
    if on_gpu && known.is_none() {
        crate::render_gpu::preflight(&scene.name, &scene.size())?;
    }
    let (width, height) = a.size.unwrap_or((scene.width, scene.height));
    let budget = match (a.spp, a.time) {
        _ if a.samples.is_some() => {
            let (first, end) = a.samples.unwrap_or_default();
            Budget::Spp(end - first)
        }
        (_, Some(t)) => {
            anyhow::ensure!(
                t > 0.0 && t.is_finite(),
                "--time must be a positive number of seconds"
            );
            Budget::Seconds(t)
        }
        (Some(s), None) => {
            anyhow::ensure!(s > 0, "--spp must be at least 1");
            Budget::Spp(s)
        }
        (None, None) => Budget::Spp(64),
    };
    let opts = RenderOptions {
        width,
        height,
        budget,
        progress: !a.quiet,
        tile: 16,
        part: a.part,
    };
    anyhow::ensure!(
        a.sample_map.is_none() || variant.adaptive.enabled,
        "--sample-map needs an adaptive render (--set adaptive.enabled=true)"
    );
    let integrator_has_cache = variant.integrator.has_cache();
    anyhow::ensure!(
        a.cache_records.is_none() || integrator_has_cache,
        "--cache-records needs --integrator direct+cache or hybrid"
    );
    let outcome = match a.samples {
        // A sample-range part continues the render at sample A, as a resumed reference.
        Some((first, _)) => crate::render::RenderOutcome {
            report: crate::render::render_resumed(
                scene.clone(),
                &variant,
                &opts,
                &crate::render::Resume {
                    start_sample: first,
                    film: None,
                    whole_passes: false,
                },
            )
            .with_context(|| format!("--samples {first}.."))?,
            cache: None,
            adaptive: None,
            gpu: Vec::new(),
        },
        None => crate::render::render_outcome(scene.clone(), &variant, &opts)?,
    };
    let (report, adaptive) = (outcome.report, outcome.adaptive);
    if let (Some(c), Integrator::Hybrid) = (&outcome.cache, variant.integrator) {
        println!(
            "hybrid: {} cache records, cache {:.2} s of {:.2} s; miss passes (lookups missed, new records): {}",
            c.built.cache.records.len(),
            c.seconds,
            report.elapsed.as_secs_f64(),
            c.miss_passes
                .iter()
                .map(|m| format!("({:.4}, {})", m.miss_fraction, m.new_records))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    let cache = outcome.cache.map(|c| c.built);
    let image = report.film.image();
    if let Some(ad) = &adaptive {
        println!(
            "adaptive: {} passes, {} tiles ({} converged, {} at the sample cap, {} unfinished), TMAX {}, samples per pixel {}..{}",
            ad.passes,
            ad.tiles,
            ad.converged,
            ad.capped,
            ad.unfinished,
            ad.tmax,
            ad.sample_map.iter().min().unwrap_or(&0),
            ad.sample_map.iter().max().unwrap_or(&0)
        );
        if let Some(p) = &a.sample_map {
            let rgb = crate::render_adaptive::sample_map_rgb8(&ad.sample_map);
            image_io::write_rgb8(p, width, height, &rgb)?;
            println!("wrote {}", p.display());
        }
    }
    if let Some(c) = &cache {
        let r = &c.report;
        println!(
            "cache: {} records ({}), build {:.3} s = placement {:.3} (G-buffer {:.3}) + gathering {:.3} + structure {:.3} + miss lookups {:.3}; passes (new records, miss fraction): {}",
            r.records,
            r.lookup,
            r.total_s,
            r.placement_s,
            r.gbuffer_s,
            r.gathering_s,
            r.structure_s,
            r.miss_lookups_s,
            r.passes
                .iter()
                .map(|p| match p.miss_fraction {
                    Some(f) => format!("({}, {f:.4})", p.new_records),
                    None => format!("({}, not looked up)", p.new_records),
                })
                .collect::<Vec<_>>()
                .join(" ")
        );
        if let Some(p) = &a.cache_records {
            let rgb = crate::render_cache::records_overlay(&image, c, a.exposure);
            image_io::write_rgb8(p, image.width, image.height, &rgb)?;
            println!("wrote {}", p.display());
        }
    }
    let png = match (&a.output, &a.exr) {
        (None, None) => Some(PathBuf::from(format!(
            "{}.png",
            scene.name.replace(['/', ':'], "_")
        ))),
        (p, _) => p.clone(),
    };
    if let Some(p) = &png {
        image_io::write_ldr(p, &image, a.exposure)?;
    }
    if let Some(p) = &a.exr {
        image_io::write_exr(p, &image)?;
    }
    if let (true, Some(exr)) = (a.part.is_some() || a.samples.is_some(), &a.exr) {
        // The raw sums `rayflow merge` adds.
        crate::reference::write_film(&crate::reference::film_path(exr), &report.film)?;
        println!("wrote {}", crate::reference::film_path(exr).display());
    }
    let sidecar_for: &Path = a.exr.as_deref().or(png.as_deref()).expect("an output");
    let sidecar = image_io::sidecar_path(sidecar_for);
    let mut sidecar_json = render_sidecar(&a.scene, &variant, &report, &image);
    if let (Some(part), Some(obj)) = (a.part, sidecar_json.as_object_mut()) {
        obj.insert(
            "part".into(),
            crate::parts::part_json(part, &scene, &variant, &report),
        );
    }
    if let (Some(range), Some(obj)) = (a.samples, sidecar_json.as_object_mut()) {
        obj.insert(
            "part".into(),
            crate::parts::sample_part_json(range, &scene, &variant, &report),
        );
    }
    if let (Some(c), Some(obj)) = (&cache, sidecar_json.as_object_mut()) {
        obj.insert("cache".into(), serde_json::to_value(&c.report)?);
    }
    // The GPU's summary (adapter, peak memory, pool, syncs, per-stage GPU times).
    if let (Some(g), Some(obj)) = (outcome.gpu.first(), sidecar_json.as_object_mut()) {
        obj.insert("gpu".into(), g.to_json(&report));
    }
    image_io::write_sidecar(&sidecar, &sidecar_json)?;
    println!(
        "rendered {} {}x{}: {:.1} spp in {:.2} s, {:.1} M rays ({:.1} Mrays/s), {} paths, backend {}, accel {} (built in {:.0} ms), {} bad samples dropped",
        scene.name,
        width,
        height,
        report.spp,
        report.elapsed.as_secs_f64(),
        report.rays_traced as f64 / 1e6,
        report.mrays_per_s(),
        report.paths,
        report.backend,
        report.accel.backend,
        report.build_time.as_secs_f64() * 1e3,
        report.bad_samples
    );
    for p in png.iter().chain(a.exr.iter()) {
        println!("wrote {}", p.display());
    }
    println!("wrote {}", sidecar.display());
    Ok(())
}

pub fn render_sidecar(
    scene: &str,
    variant: &Variant,
    r: &crate::render::RenderReport,
    image: &image_io::RgbImage,
) -> serde_json::Value {
    json!({
        "scene": scene,
        "width": r.film.width,
        "height": r.film.height,
        "variant": serde_json::to_value(variant).unwrap_or(serde_json::Value::Null),
        "variant_source": variant.source,
        "spp": r.spp,
        "seed": variant.seed,
        "seconds": r.elapsed.as_secs_f64(),
        "accel_build_seconds": r.build_time.as_secs_f64(),
        "rays_traced": r.rays_traced,
        "shadow_rays": r.shadow_rays,
        "paths": r.paths,
        "mrays_per_s": r.mrays_per_s(),
        "bad_samples_dropped": r.bad_samples,
        "backend": r.backend,
        "accel": r.accel.backend,
        "pool_bytes": r.pool_bytes,
        // The process's peak resident set so far (Linux VmHWM): scene, accel build, upload
        // and render; the GPU's memory is the `gpu` object's.
        "peak_host_bytes": crate::memory::peak_rss_bytes(),
        "mean_luminance": image.mean_luminance(),
        "stage_seconds": r.timings.stages.iter().map(|(n, d, c)| json!({"stage": n, "seconds": d.as_secs_f64(), "calls": c})).collect::<Vec<_>>(),
    })
}

fn cmd_compare(a: CompareArgs) -> Result<()> {
    if let Some(p) = &a.heatmap {
        image_io::LdrFormat::from_path(p).map_err(|e| anyhow::anyhow!("--heatmap {e}"))?;
    }
    let test = image_io::read_exr(&a.test)?;
    let reference = image_io::read_exr(&a.reference)?;
    let m = crate::metrics::compare(&test, &reference)
        .map_err(|e| anyhow::anyhow!("{} vs {}: {e}", a.test.display(), a.reference.display()))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&m)?);
    } else {
        println!("test      {}", a.test.display());
        println!("reference {}", a.reference.display());
        println!("RMSE      {:.6e}", m.rmse);
        println!("relMSE    {:.6e}", m.rel_mse);
        println!("SMAPE     {:.6e}", m.smape);
        println!("FLIP      {:.6}", m.flip);
        println!(
            "worst pixel ({}, {}): relative squared error {:.6e}",
            m.worst_pixel.0, m.worst_pixel.1, m.worst_pixel_rel_se
        );
        println!(
            "mean luminance: test {:.6}, reference {:.6} ({:+.3} %)",
            m.mean_lum_test,
            m.mean_lum_ref,
            100.0 * (m.mean_lum_test - m.mean_lum_ref) / m.mean_lum_ref.max(1e-12)
        );
        if m.nonfinite_test > 0 || m.nonfinite_ref > 0 {
            println!(
                "non-finite pixels left out: test {}, reference {}",
                m.nonfinite_test, m.nonfinite_ref
            );
        }
    }
    if let Some(p) = &a.heatmap {
        let (w, h, rgb) = crate::metrics::rel_mse_heatmap(&test, &reference);
        image_io::write_rgb8(p, w, h, &rgb)?;
        println!("heatmap   {}", p.display());
    }
    Ok(())
}

/// An error and its causes on one line, each cause once: many of our errors already embed
/// their source in their own message (`file: what the OS said`), and anyhow's `{:#}` would
/// repeat it (`…: No such file or directory (os error 2): No such file or directory …`).
pub fn error_message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.is_empty() {
            out = text;
        } else if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}

#[cfg(test)]
mod error_message_tests {
    use super::error_message;

    #[derive(thiserror::Error, Debug)]
    #[error("cannot read {path}: {source}")]
    struct Read {
        path: String,
        source: std::io::Error,
    }

    #[test]
    fn each_cause_is_said_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(Read {
            path: "a.exr".into(),
            source: io,
        })
        .context("comparing images");
        assert_eq!(
            error_message(&e),
            "comparing images: cannot read a.exr: no such file"
        );
    }
}
