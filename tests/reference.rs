//! The unbiased `path` integrator against the independent references in
//! ../shared/reference: mean luminance within 1 % and relMSE no larger than 1.5× the
//! reference renderer's own relMSE at the same sample count (figures from
//! ../shared/reference/references.json).

mod common;

use rayflow::image_io::read_exr;
use rayflow::metrics::rel_mse;

fn check(scene: &str, reference: &str, spp: u32, peer_rel_mse: f64, mean_lum_ref: f64) {
    let Some(ref_path) = common::shared_file(&format!("reference/{reference}")) else {
        return;
    };
    let reference = read_exr(&ref_path).expect("reference");
    let r = common::render_scene(scene, &[], Some((reference.width, reference.height)), spp);
    let img = common::image(&r);
    let e = rel_mse(&img, &reference);
    let lum = img.mean_luminance();
    let lum_err = (lum - mean_lum_ref).abs() / mean_lum_ref;
    println!(
        "{scene} {}x{} at {spp} spp: relMSE {e:.3e} (peer {peer_rel_mse:.3e}, limit {:.3e}), mean luminance {lum:.6} vs {mean_lum_ref:.6} ({:.3} %), {:.2} s, {:.1} Mrays/s",
        reference.width,
        reference.height,
        1.5 * peer_rel_mse,
        100.0 * lum_err,
        r.elapsed.as_secs_f64(),
        r.mrays_per_s()
    );
    // Local bias (a light leak, a dark seam) can hide in a good mean: compare 32×32 blocks.
    let worst = worst_block_deviation(&img, &reference, 32);
    println!(
        "{scene}: worst 32x32-block luminance deviation {:.2} %",
        100.0 * worst
    );
    assert!(
        worst < 0.04,
        "{scene}: a 32x32 block deviates by {:.1} % from the reference",
        100.0 * worst
    );
    assert_eq!(r.bad_samples, 0);
    assert!(
        lum_err < 0.01,
        "{scene}: mean luminance {lum} vs {mean_lum_ref}"
    );
    assert!(
        e <= 1.5 * peer_rel_mse,
        "{scene}: relMSE {e} > 1.5 × {peer_rel_mse}"
    );
}

#[test]
fn cornell_matches_reference_at_64_spp() {
    check("cornell", "cornell_256_ref.exr", 64, 2.862e-3, 0.136725);
}

#[test]
fn cornell_teapot_matches_reference_at_256_spp() {
    check(
        "cornell-teapot",
        "cornell_teapot_256_ref.exr",
        256,
        3.47e-4,
        0.147013,
    );
}

/// Largest relative difference of block mean luminance, over blocks bright enough to judge.
fn worst_block_deviation(
    t: &rayflow::image_io::RgbImage,
    r: &rayflow::image_io::RgbImage,
    b: u32,
) -> f64 {
    use rayflow::image_io::luminance;
    let mut worst: f64 = 0.0;
    for by in 0..t.height / b {
        for bx in 0..t.width / b {
            let (mut st, mut sr) = (0.0, 0.0);
            for y in by * b..(by + 1) * b {
                for x in bx * b..(bx + 1) * b {
                    st += luminance(t.get(x, y));
                    sr += luminance(r.get(x, y));
                }
            }
            if sr > 0.02 * (b * b) as f64 {
                worst = worst.max((st - sr).abs() / sr);
            }
        }
    }
    worst
}
