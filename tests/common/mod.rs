//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayflow::config::Variant;
use rayflow::image_io::RgbImage;
use rayflow::render::{render, Budget, RenderOptions, RenderReport};
use rayflow::scenes::Scene;

/// The glossy Cornell box (a glossy block and sphere): the scene of the glossy-lobe tests.
pub const GLOSSY_BOX: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/scenes/data/cornell_glossy/scene.toml"
);

/// A scene by spec (built-in name or file), in the Arc the renderers take.
pub fn scene_arc(spec: &str) -> Arc<Scene> {
    Arc::new(rayflow::scenes::load_scene(spec).expect("scene"))
}

/// Options for a fixed budget of `spp` samples per pixel, tiles of 16, no progress output.
pub fn spp_options(width: u32, height: u32, spp: u32) -> RenderOptions {
    RenderOptions {
        width,
        height,
        budget: Budget::Spp(spp),
        progress: false,
        tile: 16,
        part: None,
    }
}

/// Writes scene text to `<name>.toml` in a per-process temp folder (the tests run in
/// parallel, so each caller names its own file; load errors then name that file).
pub fn write_temp_scene(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rayflow-test-scenes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// A scene from its TOML text, through [`write_temp_scene`] (load_scene reads files).
pub fn load_scene_text(name: &str, text: &str) -> Scene {
    rayflow::scenes::load_scene(write_temp_scene(name, text).to_str().unwrap()).expect("scene")
}

/// ../shared beside the clone (also in CI).
pub fn shared_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared"))
}

/// A file under ../shared, or None with a message when the shared data is absent; under
/// `CI=true` (where ../shared always sits beside the clone) an absent file fails the test.
pub fn shared_file(rel: &str) -> Option<PathBuf> {
    let p = shared_dir().join(rel);
    if p.exists() {
        Some(p)
    } else if std::env::var("CI").is_ok_and(|v| v == "true" || v == "1") {
        panic!(
            "CI=true: {} is absent; the tests that need ../shared must run there",
            p.display()
        );
    } else {
        eprintln!("skipping: {} is absent", p.display());
        None
    }
}

pub fn variant(sets: &[&str]) -> Variant {
    Variant::default()
        .with_overrides(&sets.iter().map(|s| s.to_string()).collect::<Vec<_>>())
        .expect("variant")
}

pub fn render_scene(spec: &str, sets: &[&str], size: Option<(u32, u32)>, spp: u32) -> RenderReport {
    let scene = Arc::new(rayflow::scenes::load_scene(spec).expect("scene"));
    let (width, height) = size.unwrap_or((scene.width, scene.height));
    render(scene, &variant(sets), &spp_options(width, height, spp)).expect("render")
}

pub fn image(r: &RenderReport) -> RgbImage {
    r.film.image()
}

/// An adaptive render stopped by a spent time budget right after its first progressive
/// round: every pixel has exactly that round's `first_round` samples (none left black, none
/// traced past the budget), and the film agrees with the sample map.
pub fn assert_first_round_only(r: &rayflow::render_adaptive::AdaptiveReport, first_round: u32) {
    let least = *r.sample_map.iter().min().unwrap();
    assert!(
        least >= first_round,
        "a pixel with {least} samples (the first round gives {first_round})"
    );
    assert!(r.report.film.count.iter().all(|&c| c >= first_round));
    let most = *r.sample_map.iter().max().unwrap();
    assert_eq!(
        most, first_round,
        "the budget was spent, yet a pixel has {most} samples"
    );
}

/// The image box-filtered down by `f`: a pixel of a film 1/f of the reference's size covers
/// f×f reference pixels, and the renderers' pixel filter is a box of one pixel, so this is
/// the small render's expected value.
pub fn downsample(r: &RgbImage, f: u32) -> RgbImage {
    let mut out = RgbImage::new(r.width / f, r.height / f);
    for y in 0..out.height {
        for x in 0..out.width {
            let mut s = [0.0f64; 3];
            for dy in 0..f {
                for dx in 0..f {
                    let p = r.get(x * f + dx, y * f + dy);
                    for c in 0..3 {
                        s[c] += p[c] as f64;
                    }
                }
            }
            let n = (f * f) as f64;
            out.data[(y * out.width + x) as usize] = s.map(|v| (v / n) as f32);
        }
    }
    out
}

/// Standard error of an image's mean luminance from its odd/even halves: the two halves
/// are independent estimates, so Var(mean) ≈ (L_odd − L_even)² / 4 per pixel, summed.
pub fn mean_luminance_stderr(r: &RenderReport) -> f64 {
    let (odd, even) = r.film.odd_even_images();
    let lum = |p: [f32; 3]| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64;
    let n = odd.data.len() as f64;
    let var: f64 = odd
        .data
        .iter()
        .zip(&even.data)
        .map(|(&o, &e)| (lum(o) - lum(e)).powi(2) / 4.0)
        .sum();
    var.sqrt() / n
}

/// `v`'s render of `scene` on `target` over a cache built before (the library's one
/// driver, `render::render_resources`, over freshly built resources).
pub fn render_with_cache(
    target: &rayflow::render::Target,
    scene: &Arc<Scene>,
    cache: Arc<rayflow::gi::cache::IrradianceCache>,
    v: &Variant,
    o: &RenderOptions,
) -> rayflow::render::RenderOutcome {
    let res = rayflow::render_cache::scene_resources(scene.clone(), v, o.width, o.height)
        .expect("resources");
    rayflow::render::render_resources(target, res, Some(cache), v, o, &Default::default())
        .expect("render with the cache")
}

/// An adaptive render (`adaptive.enabled`) through the CLI's dispatch, and its adaptive
/// report.
pub fn render_adaptive(
    scene: Arc<Scene>,
    v: &Variant,
    o: &RenderOptions,
) -> anyhow::Result<rayflow::render_adaptive::AdaptiveReport> {
    let out = rayflow::render::render_outcome(scene, v, o)?;
    out.adaptive
        .ok_or_else(|| anyhow::anyhow!("{}: not an adaptive render", v.source))
}

/// An empty directory of its own for one test: `rayflow-PREFIX-PID-NAME` in the temp dir.
pub fn fresh_dir(prefix: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rayflow-{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A `w` × `h` RGB PNG whose texel (x, y) is `f(x, y)`.
pub fn write_png(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 3]) {
    let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb(f(x, y)));
    img.save(path).unwrap();
}

/// The largest relative difference of two renders' pixels (channel by channel).
pub fn max_rel_diff(a: &RenderReport, b: &RenderReport) -> f32 {
    let (ia, ib) = (a.film.image(), b.film.image());
    ia.data
        .iter()
        .zip(&ib.data)
        .flat_map(|(p, q)| {
            (0..3).map(move |c| (p[c] - q[c]).abs() / p[c].abs().max(q[c].abs()).max(1e-6))
        })
        .fold(0.0, f32::max)
}

/// `b` is `a` up to float rounding: 98 % of the pixels within 1e-3 relative (the rest are
/// pixels whose rays graze an edge that moved by a rounding step), the means within 1e-3.
pub fn assert_same_image(what: &str, a: &RenderReport, b: &RenderReport) {
    let (ia, ib) = (a.film.image(), b.film.image());
    let lum = |p: &[f32; 3]| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64;
    let n = ia.data.len();
    let mut close = 0;
    let (mut ma, mut mb) = (0.0, 0.0);
    for (p, q) in ia.data.iter().zip(&ib.data) {
        let (x, y) = (lum(p), lum(q));
        ma += x / n as f64;
        mb += y / n as f64;
        if (x - y).abs() <= 1e-3 * x.abs().max(y.abs()) + 1e-6 {
            close += 1;
        }
    }
    eprintln!("{what}: {close} of {n} pixels equal within 1e-3; mean {ma:.6} vs {mb:.6}");
    assert!(ma > 1e-3, "{what}: the image is black");
    assert!(
        close as f64 >= 0.98 * n as f64,
        "{what}: only {close} of {n} pixels agree"
    );
    assert!((ma - mb).abs() <= 1e-3 * ma, "{what}: means {ma} vs {mb}");
}
