//! The conformance suite: one small scene per feature (smooth glass entering, leaving and
//! reflecting totally inside, mirrors, GGX at three roughnesses, two-sided Lambert, emitters
//! seen from behind, point, spot, directional and quad lights, the thin lens, moving
//! instances, a furnace per BSDF), each rendered with `path` at the suite's samples and a fixed seed on the CPU and on
//! the GPU (lavapipe in CI), and held against an independent renderer: Mitsuba 3's reference
//! of the same scene in tests/data/conformance, made by tests/conformance/make_refs.py, which
//! also rendered Mitsuba at the test's samples with other seeds (the peer).
//!
//! Per scene and backend:
//!
//! - the mean luminance within 1 % of the reference's, or within 4 standard errors where the
//!   noise is larger (the render's, from its odd and even halves, and the reference's own, in
//!   quadrature);
//! - relMSE against the reference at most 1.5 times the peer's (the mean over its renders) at
//!   the same samples per pixel;
//! - where the scene's answer is known exactly (`exact_mean` in suite.toml: the mirror
//!   furnace, 1 everywhere), the reference's mean within its own 4 standard errors of it.
//!
//! Every scene is rendered and checked before the test fails; the failure names each failing
//! scene with its figures. The table goes to stderr and to
//! `target/tmp/conformance-{cpu,gpu}.md` and `.json` (docs/conformance.md holds them).

mod common;
mod gpu_common;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use rayflow::image_io::{read_exr, RgbImage};
use rayflow::metrics::rel_mse;
use rayflow::pipeline::gpu::{GpuContext, GpuOptions};
use rayflow::render::RenderReport;
use serde::{Deserialize, Serialize};

/// The suite's folder: suite.toml (the list of scenes, also read by make_refs.py), the scene
/// files, and each scene's reference NAME.exr with its settings NAME.json.
const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/conformance");
/// The seed of every rayflow render (the peers used Mitsuba seeds 1000 and up).
const SEED: u64 = 1;
/// rayflow's relMSE over the peer's at equal samples.
const MAX_REL_MSE_RATIO: f64 = 1.5;
/// The mean luminance's tolerance where the noise is smaller: 1 % of the reference's.
const MEAN_TOLERANCE: f64 = 0.01;
/// Standard errors of the mean luminance allowed where the noise is larger.
const SIGMAS: f64 = 4.0;
/// relMSE below this counts as zero (the mirror furnace: every sample is exactly 1 in both).
const REL_MSE_FLOOR: f64 = 1e-9;

#[derive(Deserialize)]
struct Suite {
    scene: Vec<Entry>,
}

#[derive(Deserialize)]
struct Entry {
    name: String,
    file: String,
    feature: String,
    spp: u32,
    /// The exact mean luminance where the scene has one.
    exact_mean: Option<f64>,
    /// Variant overrides of this scene's rayflow render (the defaults otherwise).
    #[serde(default)]
    set: Vec<String>,
}

/// NAME.json beside the reference (make_refs.py): what the test needs of it.
#[derive(Deserialize)]
struct RefInfo {
    renderer: String,
    ref_mean_luminance: f64,
    ref_mean_luminance_stderr: f64,
    test_spp: u32,
    peer_rel_mse: f64,
    peer_mean_luminance: f64,
}

struct Reference {
    image: RgbImage,
    info: RefInfo,
}

fn suite() -> Suite {
    let p = Path::new(DATA).join("suite.toml");
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn reference(e: &Entry) -> Reference {
    let exr = Path::new(DATA).join(format!("{}.exr", e.name));
    let json = exr.with_extension("json");
    let image = read_exr(&exr).unwrap_or_else(|err| {
        panic!(
            "{}: the reference of scene {} ({err}); make it with tests/conformance/make_refs.py --scenes {}",
            exr.display(),
            e.name,
            e.name
        )
    });
    let text =
        std::fs::read_to_string(&json).unwrap_or_else(|err| panic!("{}: {err}", json.display()));
    let info: RefInfo =
        serde_json::from_str(&text).unwrap_or_else(|err| panic!("{}: {err}", json.display()));
    assert_eq!(
        info.test_spp,
        e.spp,
        "{}: the peer was rendered at {} spp, suite.toml asks for {}: make the reference again",
        json.display(),
        info.test_spp,
        e.spp
    );
    Reference { image, info }
}

/// One scene's figures on one backend.
#[derive(Serialize)]
struct Row {
    name: String,
    feature: String,
    spp: u32,
    rel_mse: f64,
    peer_rel_mse: f64,
    mean: f64,
    peer_mean: f64,
    ref_mean: f64,
    tolerance: f64,
    seconds: f64,
    failures: Vec<String>,
}

fn check(e: &Entry, r: &Reference, report: &RenderReport, seconds: f64, backend: &str) -> Row {
    let img = report.film.image();
    let mut failures = Vec::new();
    if (img.width, img.height) != (r.image.width, r.image.height) {
        failures.push(format!(
            "{backend} {}: film {}x{}, reference {}x{}",
            e.name, img.width, img.height, r.image.width, r.image.height
        ));
    }
    if report.bad_samples != 0 {
        failures.push(format!(
            "{backend} {}: {} non-finite samples",
            e.name, report.bad_samples
        ));
    }
    let err = rel_mse(&img, &r.image);
    let (mean, ref_mean) = (img.mean_luminance(), r.info.ref_mean_luminance);
    let sigma = (common::mean_luminance_stderr(report).powi(2)
        + r.info.ref_mean_luminance_stderr.powi(2))
    .sqrt();
    let tolerance = (MEAN_TOLERANCE * ref_mean).max(SIGMAS * sigma);
    // Written so that a NaN fails each bound.
    let mean_within = (mean - ref_mean).abs() <= tolerance;
    if !mean_within {
        failures.push(format!(
            "{backend} {} ({}): mean luminance {mean:.5}, {}'s {ref_mean:.5} ({:+.2} %): outside \
             the tolerance {tolerance:.5} (max of 1 % and {SIGMAS} sigma = {sigma:.2e})",
            e.name,
            e.feature,
            r.info.renderer,
            100.0 * (mean / ref_mean - 1.0)
        ));
    }
    let peer = r.info.peer_rel_mse;
    let noise_within = err <= MAX_REL_MSE_RATIO * peer + REL_MSE_FLOOR;
    if !noise_within {
        failures.push(format!(
            "{backend} {} ({}): relMSE {err:.3e} at {} spp is {:.2}x the peer's {peer:.3e} ({} at \
             the same spp; bound {MAX_REL_MSE_RATIO}x)",
            e.name,
            e.feature,
            e.spp,
            err / peer,
            r.info.renderer
        ));
    }
    if let Some(exact) = e.exact_mean {
        let bound = SIGMAS * r.info.ref_mean_luminance_stderr + 1e-4;
        let exact_within = (ref_mean - exact).abs() <= bound;
        if !exact_within {
            failures.push(format!(
                "{} reference: mean luminance {ref_mean:.6}, the exact answer {exact} (bound {bound:.1e})",
                e.name
            ));
        }
    }
    Row {
        name: e.name.clone(),
        feature: e.feature.clone(),
        spp: e.spp,
        rel_mse: err,
        peer_rel_mse: peer,
        mean,
        peer_mean: r.info.peer_mean_luminance,
        ref_mean,
        tolerance,
        seconds,
        failures,
    }
}

fn table(backend: &str, rows: &[Row]) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| scene | feature | spp | rayflow {backend} relMSE | peer relMSE | ratio | mean luminance | reference | difference | tolerance | seconds |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for row in rows {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {:.3e} | {:.3e} | {:.2} | {:.5} | {:.5} | {:+.2} % | {:.2} % | {:.2} |",
            row.name,
            row.feature,
            row.spp,
            row.rel_mse,
            row.peer_rel_mse,
            row.rel_mse / row.peer_rel_mse.max(REL_MSE_FLOOR),
            row.mean,
            row.ref_mean,
            100.0 * (row.mean / row.ref_mean - 1.0),
            100.0 * row.tolerance / row.ref_mean,
            row.seconds,
        );
    }
    t
}

/// Render every scene with `render`, check each, write the table, fail naming every scene
/// that is out of bounds.
fn run_suite(
    backend: &str,
    render: impl Fn(
        Arc<rayflow::scenes::Scene>,
        &rayflow::config::Variant,
        &rayflow::render::RenderOptions,
    ) -> RenderReport,
) {
    let suite = suite();
    let refs: Vec<Reference> = suite.scene.iter().map(reference).collect();
    let t_all = Instant::now();
    let mut rows = Vec::new();
    for (e, r) in suite.scene.iter().zip(&refs) {
        let seed = format!("seed={SEED}");
        let sets: Vec<&str> = std::iter::once(seed.as_str())
            .chain(e.set.iter().map(String::as_str))
            .collect();
        let variant = common::variant(&sets);
        let scene = common::scene_arc(Path::new(DATA).join(&e.file).to_str().unwrap());
        let opts = common::spp_options(scene.width, scene.height, e.spp);
        let t = Instant::now();
        let report = render(scene, &variant, &opts);
        assert_eq!(report.backend, backend, "{}", e.name);
        let row = check(e, r, &report, t.elapsed().as_secs_f64(), backend);
        eprintln!(
            "{backend} {}: relMSE {:.3e} (peer {:.3e}, {:.2}x), mean luminance {:.5} vs {:.5} ({:+.2} %, tolerance {:.2} %), {:.2} s",
            row.name,
            row.rel_mse,
            row.peer_rel_mse,
            row.rel_mse / row.peer_rel_mse.max(REL_MSE_FLOOR),
            row.mean,
            row.ref_mean,
            100.0 * (row.mean / row.ref_mean - 1.0),
            100.0 * row.tolerance / row.ref_mean,
            row.seconds
        );
        rows.push(row);
    }
    let t = table(backend, &rows);
    eprintln!(
        "\n{t}\n{backend}: {} scenes in {:.1} s",
        rows.len(),
        t_all.elapsed().as_secs_f64()
    );
    // The figures for docs/conformance.md (make_refs.py --table merges the two backends').
    let out: PathBuf =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("conformance-{backend}"));
    let _ = std::fs::write(out.with_extension("md"), &t);
    let _ = std::fs::write(
        out.with_extension("json"),
        serde_json::to_string_pretty(&rows).unwrap_or_default(),
    );
    let failures: Vec<String> = rows.into_iter().flat_map(|r| r.failures).collect();
    assert!(
        failures.is_empty(),
        "{} conformance failure(s):\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn cpu_path_conforms_to_mitsuba_on_every_feature() {
    run_suite("cpu", |scene, variant, opts| {
        rayflow::render::render(scene, variant, opts).expect("cpu render")
    });
}

#[test]
fn gpu_path_conforms_to_mitsuba_on_every_feature() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let ctx: Arc<GpuContext> = ctx;
    run_suite("gpu", |scene, variant, opts| {
        gpu_common::render_on(ctx.clone(), scene, variant, opts, &GpuOptions::default())
            .expect("gpu render")
            .0
    });
}
