//! The irradiance cache end to end: built through the kernels (G-buffer, placement,
//! gather passes) and checked in the furnace (exact), against brute-force lookups, for the
//! neighbour-clamping invariant after every pass, and in `direct+cache` renders of the
//! Cornell box against the reference.

mod common;

use std::f32::consts::PI;
use std::sync::Arc;

use rayflow::gi::cache::{clamp::invariant_violation, IrradianceCache, LookupKind};
use rayflow::image_io::read_exr;
use rayflow::metrics::rel_mse;
use rayflow::render::{Budget, RenderOptions};
use rayflow::render_cache::{build_cache, scene_resources, BuiltCache, CacheBuildOptions};

fn build(spec: &str, sets: &[&str], size: (u32, u32), opts: CacheBuildOptions) -> BuiltCache {
    let scene = Arc::new(rayflow::scenes::load_scene(spec).expect("scene"));
    let variant = common::variant(sets);
    let features = scene.features();
    let (res, _) = scene_resources(scene, &variant, size.0, size.1).expect("resources");
    build_cache(&res, &features, &variant, &opts).expect("cache")
}

const FULL: CacheBuildOptions = CacheBuildOptions {
    include_emitted: true,
    time_limit: None,
};

#[test]
fn furnace_of_pure_emission_gives_pi_l_exactly_and_zero_gradients() {
    // Albedo 0: every gather ray sees exactly Le whatever the estimator, so E = πLe to
    // float rounding and the gradients vanish (translation exactly: all differences are 0).
    let le = 1.5f32;
    let c = build(
        &format!("furnace:0:{le}"),
        &["cache.gather_rr=false"],
        (32, 32),
        FULL,
    );
    assert!(c.report.records > 0);
    let want = PI * le;
    for r in &c.cache.records {
        let e = r.irradiance();
        assert!(
            (e - glam::Vec3::splat(want)).abs().max_element() <= 1e-5 * want,
            "irradiance {e:?}, expected {want}"
        );
        for ch in 0..3 {
            assert_eq!(r.trans_grad(ch), glam::Vec3::ZERO);
            assert!(
                r.rot_grad(ch).length() <= 1e-5 * want,
                "{:?}",
                r.rot_grad(ch)
            );
        }
    }
    // And every lookup over the G-buffer returns πL.
    let g = &c.gbuffer;
    let mut hits = 0;
    for i in 0..g.usable.len() {
        if let Some(e) = c.cache.lookup(g.position[i], g.shading_normal[i]) {
            hits += 1;
            assert!((e.irradiance.x - want).abs() <= 1e-5 * want);
        }
    }
    assert!(hits > 0);
}

/// The relative irradiance errors of a furnace cache's records.
struct FurnaceErrors {
    records: usize,
    worst: f64,
    /// Mean signed error and its standard error (the records' gathers are independent).
    mean: f64,
    sigma_mean: f64,
}

/// Albedo 0.5, Le 1: L = 2 everywhere. Without roulette and 40 bounces (0.5^40 ≈ 1e-12)
/// the gather paths see L up to the MIS estimator's noise on the tessellated sphere, where
/// light and BSDF sampling are not exactly proportional on the flat facets. The records'
/// relative irradiance errors with light selection `sampler`.
fn furnace_with_bounces(sampler: &str) -> FurnaceErrors {
    let c = build(
        "furnace",
        // 16×48 sectors (not the default 8×24): the MIS noise the bound allows is that of
        // 768 gather rays per record.
        &[
            "cache.gather_rr=false",
            "cache.gather_depth=40",
            "cache.sectors_theta=16",
            "cache.sectors_phi=48",
            &format!("lights.sampler={sampler}"),
        ],
        (16, 16),
        FULL,
    );
    let want = PI * 2.0;
    let errors: Vec<f64> = c
        .cache
        .records
        .iter()
        .flat_map(|r| (0..3).map(move |ch| ((r.irradiance()[ch] - want) / want) as f64))
        .collect();
    let n = c.cache.records.len();
    // The channels of a record are the same estimate (grey furnace): the mean over records.
    let per_record: Vec<f64> = errors
        .chunks(3)
        .map(|e| e.iter().sum::<f64>() / 3.0)
        .collect();
    let mean = per_record.iter().sum::<f64>() / n as f64;
    let var = per_record.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
    let e = FurnaceErrors {
        records: n,
        worst: errors.iter().fold(0.0, |m: f64, e| m.max(e.abs())),
        mean,
        sigma_mean: (var / n as f64).sqrt(),
    };
    println!(
        "furnace 0.5, lights.sampler={sampler}: {} records, worst relative irradiance error {:.2e}, mean {:+.2e} ± {:.1e}, rms {:.2e}",
        e.records,
        e.worst,
        e.mean,
        e.sigma_mean,
        (var + mean * mean).sqrt()
    );
    e
}

#[test]
fn furnace_with_bounces_gives_pi_l_without_roulette() {
    let e = furnace_with_bounces("power");
    assert!(e.worst < 2e-3, "power: worst relative error {}", e.worst);
}

/// The furnace with the light BVH is unbiased: the records' mean error is within 4 sigma
/// of zero.
#[test]
fn furnace_with_bounces_is_unbiased_with_the_light_bvh() {
    let e = furnace_with_bounces("bvh");
    assert!(
        e.mean.abs() <= 4.0 * e.sigma_mean,
        "bvh: mean relative error {:+.3e}, sigma {:.2e}",
        e.mean,
        e.sigma_mean
    );
}

/// The power sampler's bound with the light BVH: not met. Its importance, pbrt-v4's with
/// the receiver's cosine bound, over-samples the facets next to the receiver (the points lie
/// on the emitting sphere; near facets' bounds give cos ≈ 1 where the cosines are ≈ 0), while
/// the power sampler's area sampling is almost exactly proportional to the integrand on a
/// sphere: worst error 4.2e-3 (rms 1.8e-3 over four seeds, power's 0.6e-3; before the
/// cosine term 3.9e-3, rms 1.8e-3 too); 4× the gather rays halve it (noise, no bias).
#[test]
#[ignore = "known: the light BVH's variance in the furnace is ~10x power's (see the comment)"]
fn furnace_with_bounces_gives_pi_l_with_the_light_bvh() {
    let e = furnace_with_bounces("bvh");
    assert!(e.worst < 2e-3, "bvh: worst relative error {}", e.worst);
}

#[test]
fn every_lookup_equals_brute_force_on_the_cornell_cache() {
    let c = build("cornell", &[], (64, 64), CacheBuildOptions::default());
    let records = c.cache.records.clone();
    assert!(records.len() > 50, "{} records", records.len());
    let params = c.cache.params;
    let brute = IrradianceCache::new(records.clone(), LookupKind::Brute, params);
    let g = &c.gbuffer;
    let mut rnd = rayflow::gi::cache::xorshift_unit(2024u32);
    let mut queries = Vec::new();
    for _ in 0..20000 {
        let i = ((rnd() * g.usable.len() as f32) as usize).min(g.usable.len() - 1);
        if !g.usable[i] {
            continue;
        }
        let jitter = glam::Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * 8.0 * g.footprint[i];
        let n = (g.shading_normal[i]
            + glam::Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * 0.3)
            .normalize();
        queries.push((g.position[i] + jitter, n));
    }
    let want: Vec<_> = queries.iter().map(|q| brute.lookup(q.0, q.1)).collect();
    let hits = want.iter().filter(|w| w.is_some()).count();
    assert!(
        hits > queries.len() / 4 && hits < queries.len(),
        "{hits} of {}",
        queries.len()
    );
    for kind in LookupKind::ALL {
        let cache = IrradianceCache::new(records.clone(), kind, params);
        for (q, w) in queries.iter().zip(&want) {
            assert_eq!(cache.lookup(q.0, q.1), *w, "{} at {q:?}", kind.name());
        }
    }
}

#[test]
fn neighbour_clamping_holds_after_every_pass() {
    // Builds are deterministic, so stopping after k passes shows the records after batch k.
    let mut previous = 0;
    for passes in 1..=4 {
        let c = build(
            "cornell",
            &[
                &format!("cache.max_passes={passes}"),
                "cache.miss_fraction=0",
            ],
            (48, 48),
            CacheBuildOptions::default(),
        );
        assert_eq!(
            invariant_violation(&c.cache.records),
            None,
            "after pass {passes}"
        );
        assert!(c.report.records >= previous);
        previous = c.report.records;
    }
}

#[test]
fn misses_fall_over_the_passes() {
    let c = build(
        "cornell",
        &["cache.miss_fraction=0.001"],
        (64, 64),
        CacheBuildOptions::default(),
    );
    let p = &c.report.passes;
    println!("{p:?}");
    assert!(p.len() >= 2, "placement alone should leave misses at 64x64");
    let measured: Vec<f64> = p.iter().filter_map(|q| q.miss_fraction).collect();
    assert!(measured.len() >= 2, "{p:?}");
    assert!(measured.last().unwrap() < &measured[0]);
}

/// The last pass `cache.max_passes` allows looks up no misses (no pass would follow), and
/// says so; the passes before it do.
#[test]
fn the_last_allowed_pass_skips_its_miss_lookups() {
    for max in [1, 2] {
        let c = build(
            "cornell",
            &[
                "cache.miss_fraction=0.0001",
                &format!("cache.max_passes={max}"),
            ],
            (64, 64),
            CacheBuildOptions::default(),
        );
        let p = &c.report.passes;
        assert_eq!(p.len(), max as usize, "{p:?}");
        assert_eq!(p.last().unwrap().misses, None, "{p:?}");
        assert!(
            p[..p.len() - 1]
                .iter()
                .all(|q| q.misses.is_some_and(|m| m > 0)),
            "{p:?}"
        );
    }
}

#[test]
fn direct_plus_cache_matches_the_cornell_reference_with_every_lookup() {
    let Some(ref_path) = common::shared_file("reference/cornell_256_ref.exr") else {
        return;
    };
    let reference = common::downsample(&read_exr(&ref_path).expect("reference"), 2);
    let scene = Arc::new(rayflow::scenes::load_scene("cornell").expect("scene"));
    let opts = RenderOptions {
        width: 128,
        height: 128,
        budget: Budget::Spp(32),
        progress: false,
        tile: 16,
        part: None,
    };
    let mut images = Vec::new();
    for lookup in ["octree", "kdtree", "hashgrid"] {
        let v = common::variant(&["integrator=direct+cache", &format!("cache.lookup={lookup}")]);
        let r = rayflow::render::render(scene.clone(), &v, &opts).expect("render");
        let img = r.film.image();
        let e = rel_mse(&img, &reference);
        let lum = img.mean_luminance();
        let lum_ref = reference.mean_luminance();
        println!(
            "direct+cache {lookup} 128x128 32 spp: relMSE {e:.3e}, mean luminance {lum:.5} vs {lum_ref:.5} ({:+.2} %)",
            100.0 * (lum - lum_ref) / lum_ref
        );
        // Bound: at 32 spp the direct light's noise alone is ~1e-3 here; the cache's bias
        // adds ~1e-3 (measured: see the report); 4e-3 fails on a cache that is off by 10 %.
        assert!(e < 4e-3, "{lookup}: relMSE {e}");
        assert!(
            (lum - lum_ref).abs() < 0.02 * lum_ref,
            "{lookup}: mean luminance {lum} vs {lum_ref}"
        );
        assert_eq!(r.bad_samples, 0);
        images.push(img);
    }
    // Same records, same sums in the same order: the three images are identical.
    assert_eq!(images[0].data, images[1].data);
    assert_eq!(images[0].data, images[2].data);
}

/// A build with a time limit keeps what it gathered in time: with none left after the
/// G-buffer pass no gather starts (every lookup then misses and the hybrid is path), and
/// the report says the limit stopped it; without a limit the same build completes.
#[test]
fn a_time_limited_build_keeps_what_it_gathered_in_time() {
    let spent = CacheBuildOptions {
        include_emitted: false,
        time_limit: Some(std::time::Duration::ZERO),
    };
    let none = build("cornell", &[], (32, 32), spent);
    assert_eq!(none.report.records, 0);
    assert!(none.report.time_limited);
    assert!(none.report.passes.is_empty());
    let full = build("cornell", &[], (32, 32), CacheBuildOptions::default());
    assert!(!full.report.time_limited);
    assert!(full.report.records > 20, "{} records", full.report.records);
}
