//! The gather pass's own shadow-ray count (`cache.shadow_rays`, variant.rs): the render's
//! `shadow.rays` (soft shadows) must not change the cache — the records are bit-identical
//! on the CPU and on the GPU — while more gather shadow rays change the records and keep
//! their irradiance unbiased (the per-record differences average to zero within 4 standard
//! errors). The gather's roulette (`cache.gather_rr_start`) is likewise its own, and the
//! placement's smallest quad and miss cells scale with the film (`cache.quad_min = 0`).

mod gpu_common;

use rayflow::config::Variant;
use rayflow::gi::cache::Record;
use rayflow::pipeline::gpu::GpuOptions;
use rayflow::render_cache::{build_cache, gpu::build_cache_gpu, BuiltCache, CacheBuildOptions};

/// 4×12 sectors (cheap gathers) and every record kept: the rejection of unreliable records,
/// frequent with 48 gather paths a record, would re-place records between the variants
/// these tests compare record by record.
fn variant(extra: &[&str]) -> Variant {
    let mut sets: Vec<String> = [
        "cache.sectors_theta=4",
        "cache.sectors_phi=12",
        "seed=5",
        "cache.max_rel_error=0",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    sets.extend(extra.iter().map(|s| s.to_string()));
    Variant::default().with_overrides(&sets).expect("variant")
}

fn cpu_cache(v: &Variant) -> BuiltCache {
    cpu_cache_at(v, 24, 24)
}

fn cpu_cache_at(v: &Variant, width: u32, height: u32) -> BuiltCache {
    let res = gpu_common::resources("cornell", width, height, v);
    let features = res.scene.features();
    build_cache(&res, &features, v, &CacheBuildOptions::default()).expect("cache")
}

fn assert_same_records(a: &[Record], b: &[Record], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: record count");
    assert!(a.len() > 20, "{what}: only {} records", a.len());
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x.position(), y.position(), "{what}: record {k} position");
        assert_eq!(
            x.irradiance(),
            y.irradiance(),
            "{what}: record {k} irradiance"
        );
        assert_eq!(x.radius(), y.radius(), "{what}: record {k} radius");
    }
}

#[test]
fn the_renders_shadow_rays_do_not_change_the_cpu_cache() {
    let one = cpu_cache(&variant(&[]));
    let four = cpu_cache(&variant(&["shadow.rays=4"]));
    assert_same_records(
        &one.cache.records,
        &four.cache.records,
        "cpu, shadow.rays 1 vs 4",
    );
    assert_eq!(
        one.report.gather_rays, four.report.gather_rays,
        "gather rays"
    );
}

/// `other` changes most first-pass records of `one` (same placement) and leaves their mean
/// irradiance where it was: the per-record luminance differences average to zero within 4
/// standard errors.
fn assert_changed_but_unbiased(one: &BuiltCache, other: &BuiltCache, what: &str) {
    let first = |b: &BuiltCache| b.record_pixels.iter().filter(|p| p.1 == 0).count();
    let n = first(one).min(first(other));
    assert!(n > 20, "{what}: {n} first-pass records");
    let lum = |r: &Record| {
        let e = r.irradiance();
        0.2126 * e.x as f64 + 0.7152 * e.y as f64 + 0.0722 * e.z as f64
    };
    let d: Vec<f64> = (0..n)
        .map(|k| {
            let (a, b) = (&one.cache.records[k], &other.cache.records[k]);
            assert_eq!(
                a.position(),
                b.position(),
                "{what}: record {k}: same placement"
            );
            lum(a) - lum(b)
        })
        .collect();
    let differing = d.iter().filter(|x| **x != 0.0).count();
    assert!(
        differing * 2 > n,
        "{what} left {} of {n} records unchanged",
        n - differing
    );
    let mean = d.iter().sum::<f64>() / n as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let se = (var / n as f64).sqrt();
    let mean_e = (0..n).map(|k| lum(&one.cache.records[k])).sum::<f64>() / n as f64;
    eprintln!(
        "{what}: {n} records: mean irradiance {mean_e:.5}, mean difference {mean:.2e} ± {se:.2e}"
    );
    assert!(
        mean.abs() <= 4.0 * se + 1e-9,
        "{what}: mean difference {mean:.3e} beyond 4 standard errors ({se:.3e})"
    );
}

#[test]
fn more_gather_shadow_rays_change_the_records_but_not_their_mean() {
    let one = cpu_cache(&variant(&[]));
    let four = cpu_cache(&variant(&["cache.shadow_rays=4"]));
    assert_changed_but_unbiased(&one, &four, "cache.shadow_rays=4");
}

/// The gather's roulette starts at `cache.gather_rr_start`, not at the render's
/// `path.rr_start_depth`: changing the render's leaves the records bit-identical, while an
/// earlier gather roulette traces fewer gather rays for records of the same mean.
#[test]
fn the_gather_roulette_has_its_own_start_and_stays_unbiased() {
    let default = cpu_cache(&variant(&[]));
    let render_rr = cpu_cache(&variant(&["path.rr_start_depth=1"]));
    assert_same_records(
        &default.cache.records,
        &render_rr.cache.records,
        "cpu, path.rr_start_depth 3 vs 1",
    );
    let early = cpu_cache(&variant(&["cache.gather_rr_start=1"]));
    assert!(
        early.report.gather_rays * 10 < default.report.gather_rays * 9,
        "cache.gather_rr_start=1 traced {} gather rays, the default {}",
        early.report.gather_rays,
        default.report.gather_rays
    );
    assert_changed_but_unbiased(&default, &early, "cache.gather_rr_start=1");
}

#[test]
fn the_renders_shadow_rays_do_not_change_the_gpu_cache() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let gpu = |v: &Variant| {
        let res = gpu_common::resources("cornell", 24, 24, v);
        build_cache_gpu(
            ctx.clone(),
            &res,
            v,
            &CacheBuildOptions::default(),
            &GpuOptions::default(),
            1,
        )
        .expect("gpu cache")
    };
    let one = gpu(&variant(&[]));
    let four = gpu(&variant(&["shadow.rays=4"]));
    assert_same_records(
        &one.cache.records,
        &four.cache.records,
        "gpu, shadow.rays 1 vs 4",
    );
}

/// The GPU gather's largest batch, 2^23 paths (kernels/src/cache_build/gpu.rs `pass_pools`), fits the
/// default 2 GiB slot budget with the default sectors, so a teapot cache pass (12.9k
/// records × 432 sectors = 5.6M paths) is one batch: per-record inputs (`gather_points`)
/// are sized by records, not paths (at one element per path they made it 292 B a path,
/// and the batch fell back to 2^22).
#[test]
fn the_largest_gpu_gather_batch_fits_the_default_slot_budget() {
    use rayflow::pipeline::gpu::ArenaLayout;
    use rayflow::pipeline::Sizes;
    let v = Variant::default()
        .with_overrides(&["integrator=direct+cache".to_string()])
        .expect("variant");
    let res = gpu_common::resources("cornell-teapot", 32, 32, &v);
    let features = res.scene.features();
    let graph = rayflow::integrators::build_gather_graph(&features, &v, false).expect("graph");
    let per_record = rayflow::integrators::sector_layout(&v).count();
    let pool = 1usize << 23;
    let records = pool / per_record;
    let gv = rayflow::integrators::gather_variant(&v);
    let sizes = Sizes {
        path_pool: records * per_record,
        pixels: records,
        per_path: vec![(
            rayflow::kernels::slots::SHADOW_PER_PATH,
            gv.shadow.rays as usize,
        )],
    };
    let layout = ArenaLayout::new(
        &graph.slots,
        &sizes,
        rayflow::render_cache::gpu::CACHE_STATS,
        u32::MAX as u64,
    )
    .expect("layout");
    let bytes = layout.bytes();
    eprintln!(
        "gather batch of {} paths ({records} records): {:.1} MiB of slots, {:.1} B a path",
        records * per_record,
        bytes as f64 / (1 << 20) as f64,
        bytes as f64 / (records * per_record) as f64
    );
    assert!(
        bytes <= 2048 << 20,
        "{bytes} B of slots for a 2^23-path gather batch: over the 2 GiB default budget"
    );
}

/// `cache.quad_size = 0` and `cache.quad_min = 0` scale the placement with the film:
/// 32-pixel initial quads, two-pixel smallest quads and one-pixel miss cells below 600
/// rows; 128-, 8- and 4-pixel ones at 1920×1200. The defaults are 32 and 0: the smallest
/// quad and the miss cells scale, the initial quad stays the paper's 32. Explicit values
/// are used as they are (with one-pixel miss cells for an explicit `quad_min`).
#[test]
fn the_default_quads_scale_with_the_film() {
    let defaults = Variant::default().cache;
    assert_eq!(
        (defaults.quad_size, defaults.quad_min),
        (32, 0),
        "the paper's initial quad, the scaled smallest one"
    );
    for (w, h, quad, cells) in [
        (256, 256, 2, [4, 2, 1, 1]),
        (1024, 768, 4, [4, 2, 2, 2]),
        (1920, 1200, 8, [4, 4, 4, 4]),
    ] {
        assert_eq!(defaults.top_quad(w, h), 32, "{w}x{h}: initial quad");
        assert_eq!(defaults.min_quad(w, h), quad, "{w}x{h}: smallest quad");
        let got: Vec<u32> = (0..4).map(|p| defaults.miss_spacing(p, w, h)).collect();
        assert_eq!(got, cells, "{w}x{h}: miss cells per pass");
    }
    let auto = variant(&["cache.quad_size=0"]).cache;
    for (w, h, top, quad, cells) in [
        (160, 108, 32, 2, [4, 2, 1, 1]),
        (256, 256, 32, 2, [4, 2, 1, 1]),
        (1024, 768, 64, 4, [8, 4, 2, 2]),
        (1920, 1200, 128, 8, [16, 8, 4, 4]),
    ] {
        assert_eq!(auto.top_quad(w, h), top, "{w}x{h}: initial quad");
        assert_eq!(auto.min_quad(w, h), quad, "{w}x{h}: smallest quad");
        let got: Vec<u32> = (0..4).map(|p| auto.miss_spacing(p, w, h)).collect();
        assert_eq!(got, cells, "{w}x{h}: miss cells per pass");
    }
    // A fixed placement at any size: 32-pixel initial and 2-pixel smallest quads.
    let old = variant(&["cache.quad_size=32", "cache.quad_min=2"]).cache;
    assert_eq!(old.top_quad(1920, 1200), 32);
    assert_eq!(old.min_quad(1920, 1200), 2);
    assert_eq!(old.miss_spacing(2, 1920, 1200), 1);
    // An explicit smallest quad under the automatic initial one.
    let two = variant(&["cache.quad_size=0", "cache.quad_min=2"]).cache;
    assert_eq!(
        (two.top_quad(1920, 1200), two.min_quad(1920, 1200)),
        (128, 2)
    );
    let err = Variant::default()
        .with_overrides(&["cache.quad_min=64".to_string()])
        .expect_err("quad_min above quad_size");
    assert!(err.to_string().contains("cache.quad_size"), "{err}");
}

/// The driver places with the scaled quads: at 640×600 (scale 2) `quad_size=0`'s first pass
/// is the explicit `quad_size=64`, `quad_min=4`'s, and sparser than the fixed 32/2's.
#[test]
fn the_cache_driver_places_with_the_scaled_quad() {
    let first_pass = |extra: &[&str]| {
        let mut sets = vec!["cache.max_passes=1"];
        sets.extend_from_slice(extra);
        cpu_cache_at(&variant(&sets), 640, 600).record_pixels
    };
    let auto = first_pass(&["cache.quad_size=0"]);
    let scaled = first_pass(&["cache.quad_size=64", "cache.quad_min=4"]);
    let fixed = first_pass(&["cache.quad_size=32", "cache.quad_min=2"]);
    assert_eq!(auto, scaled, "auto at 640x600 is quad_size=64, quad_min=4");
    assert!(
        fixed.len() > auto.len(),
        "quad_size=32, quad_min=2 placed {} records, auto {}",
        fixed.len(),
        auto.len()
    );
}
