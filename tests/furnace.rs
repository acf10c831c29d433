//! Furnace: inside a closed sphere of albedo a emitting Le everywhere, radiance is
//! Le/(1−a) in every direction. The renderer must agree within a confidence bound derived
//! from the sample variance, with Russian roulette on and off.

mod common;

fn check(albedo: f32, le: f32, sets: &[&str], spp: u32) {
    let spec = format!("furnace:{albedo}:{le}");
    let r = common::render_scene(&spec, sets, None, spp);
    let img = common::image(&r);
    assert_eq!(r.bad_samples, 0);
    let expected = le as f64 / (1.0 - albedo as f64);
    // Pixels are independent estimates of the same value (each pixel has its own
    // scramble): the standard error of the image mean comes from their spread.
    for c in 0..3 {
        let v: Vec<f64> = img.data.iter().map(|p| p[c] as f64).collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
        let se = (var / n).sqrt();
        let bound = 4.0 * se + 1e-5 * expected;
        println!("furnace a={albedo} Le={le} {sets:?} channel {c}: mean {mean:.6} expected {expected:.6} ± {bound:.2e} (se {se:.2e})");
        assert!(
            (mean - expected).abs() <= bound,
            "furnace a={albedo} {sets:?}: mean {mean} vs expected {expected}, bound {bound}"
        );
        // The bound must be tight enough to mean something.
        assert!(
            bound < 0.02 * expected,
            "bound {bound} too loose for {expected}"
        );
    }
}

#[test]
fn furnace_with_roulette() {
    for a in [0.3, 0.5, 0.8] {
        check(a, 1.0, &[], 16);
    }
}

#[test]
fn furnace_without_roulette() {
    // a^max_depth must be negligible: 0.8^200 ≈ 4e-20.
    for a in [0.5, 0.8] {
        check(a, 0.5, &["path.rr=false", "path.max_depth=200"], 8);
    }
}

#[test]
fn furnace_with_several_shadow_rays_and_independent_sampler() {
    check(0.7, 1.0, &["shadow.rays=4", "sampler.kind=independent"], 32);
}
