//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::Arc;

use rayflow::image_io::RgbImage;
use rayflow::pipeline::Variant;
use rayflow::render::{render, Budget, RenderOptions, RenderReport};

/// ../shared beside the clone (also in CI).
pub fn shared_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared"))
}

/// A file under ../shared, or None with a message when the shared data is absent.
pub fn shared_file(rel: &str) -> Option<PathBuf> {
    let p = shared_dir().join(rel);
    if p.exists() {
        Some(p)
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
    let opts = RenderOptions {
        width,
        height,
        budget: Budget::Spp(spp),
        progress: false,
        tile: 16,
    };
    render(scene, &variant(sets), &opts).expect("render")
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
