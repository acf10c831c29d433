//! `lights.sampler = "bvh"`: importance-based light selection from a light BVH
//! (kernels/src/light_bvh.rs), at a point with or without the receiver's normal. Its pmfs
//! are those `select` draws with and sum to one (less the probability that no light can
//! reach the point), a light that cannot reach the point is never chosen, the one-sample direct-light estimator agrees with the power sampler's
//! and is less noisy in the Conference room, the WGSL twin picks the same light with the
//! same pmf, and a GPU path render with it agrees with the CPU's.

mod common;
mod gpu_common;

use std::sync::Arc;

use rayflow::accel::{build_accel, AccelKind};
use rayflow::config::LightSamplerKind;
use rayflow::config::Variant;
use rayflow::kernels::frame::{pack_normal, selection_normal, unpack_normal};
use rayflow::kernels::gpu::SceneTables;
use rayflow::kernels::lights::{LightRef, LightSampler};
use rayflow::kernels::{KernelSettings, SceneResources};
use rayflow::pipeline::gpu::bytemuck;
use rayflow::render::render;
use rayflow::scenes::{PointLight, Scene, SpotLight, Vec3};

use gpu_common::Rng;

/// The Cornell box with five more quad lights of five orientations (one floating, facing
/// down) and a point light: lights that face away from many points.
const MULTI_LIGHT_BOX: &str = r#"
[camera]
eye = [278, 273, -800]
target = [278, 273, -799]
up = [0, 1, 0]
vfov = 39.3
[film]
width = 32
height = 32
[[mesh]]
builtin = "cornell"
[[light]]
type = "quad"
corner = [1, 100, 200]
edge1 = [0, 60, 0]
edge2 = [0, 0, 60]
radiance = [20, 5, 5]
[[light]]
type = "quad"
corner = [554, 300, 100]
edge1 = [0, 0, 60]
edge2 = [0, 60, 0]
radiance = [5, 20, 5]
[[light]]
type = "quad"
corner = [400, 1, 400]
edge1 = [0, 0, 60]
edge2 = [60, 0, 0]
radiance = [5, 5, 20]
[[light]]
type = "quad"
corner = [300, 200, 558]
edge1 = [0, 60, 0]
edge2 = [60, 0, 0]
radiance = [10, 10, 10]
[[light]]
type = "quad"
corner = [120, 400, 300]
edge1 = [60, 0, 0]
edge2 = [0, 0, 60]
radiance = [15, 15, 5]
[[light]]
type = "point"
position = [100, 450, 100]
intensity = [20000, 20000, 20000]
"#;

fn multi_light_box() -> Scene {
    common::load_scene_text("light_bvh_multi_light_box", MULTI_LIGHT_BOX)
}

/// The Cornell box plus 200 random emissive triangles of random orientation, size and
/// radiance, and three point lights.
fn random_lights_scene() -> Scene {
    let mut s = rayflow::scenes::builtin("cornell").unwrap().unwrap();
    let emitter = s
        .materials
        .iter()
        .find(|m| m.is_emissive())
        .expect("cornell has a light")
        .clone();
    let mut rng = Rng(99);
    let v3 = |rng: &mut Rng, lo: f32, hi: f32| {
        Vec3::new(rng.unit(), rng.unit(), rng.unit()) * (hi - lo) + Vec3::splat(lo)
    };
    let object = s.geometry.tri_object[0];
    for _ in 0..200 {
        let c = v3(&mut rng, 20.0, 530.0);
        let size = 5.0 + 40.0 * rng.unit();
        let verts = [
            c,
            c + v3(&mut rng, -1.0, 1.0) * size,
            c + v3(&mut rng, -1.0, 1.0) * size,
        ];
        let mut m = emitter.clone();
        m.ke = v3(&mut rng, 0.5, 30.0);
        m.name = format!("random emitter {}", s.materials.len());
        s.materials.push(m);
        let base = s.geometry.positions.len() as u32;
        let g = &mut s.geometry;
        g.positions.extend(verts);
        if !g.normals.is_empty() {
            let n = (verts[1] - verts[0])
                .cross(verts[2] - verts[0])
                .normalize_or_zero();
            g.normals.extend([n; 3]);
        }
        g.triangles.push([base, base + 1, base + 2]);
        g.tri_material.push((s.materials.len() - 1) as u32);
        g.tri_object.push(object);
    }
    for k in 0..3 {
        s.point_lights.push(PointLight {
            position: v3(&mut rng, 50.0, 500.0),
            intensity: Vec3::splat(5000.0 * (k + 1) as f32),
        });
    }
    s
}

/// [`random_lights_scene`] with four spot lights of random positions, axes and cones (some
/// hard-edged), which the BVH holds with pbrt-v4's spot bounds.
fn spot_lights_scene() -> Scene {
    let mut s = random_lights_scene();
    let mut rng = Rng(7);
    for k in 0..4 {
        let position = Vec3::new(
            25.0 + 500.0 * rng.unit(),
            100.0 + 440.0 * rng.unit(),
            25.0 + 500.0 * rng.unit(),
        );
        let direction =
            Vec3::new(rng.unit() - 0.5, -0.2 - rng.unit(), rng.unit() - 0.5).normalize();
        let outer = 0.15 + 1.3 * rng.unit();
        let inner = if k % 2 == 0 {
            outer
        } else {
            outer * rng.unit()
        };
        s.spot_lights.push(SpotLight {
            position,
            direction,
            intensity: Vec3::splat(20000.0 * (k + 1) as f32),
            inner_angle: inner,
            outer_angle: outer,
        });
    }
    s
}

fn conference() -> Option<Scene> {
    let dir = common::shared_file("scenes/conference")?;
    Some(rayflow::scenes::load_scene(dir.to_str().unwrap()).expect("conference"))
}

/// Shading points on the scene's non-emissive surfaces: (point, geometric normal).
fn surface_points(scene: &Scene, count: usize, seed: u64) -> Vec<(Vec3, Vec3)> {
    let g = &scene.geometry;
    let mut rng = Rng(seed);
    let mut out = Vec::new();
    while out.len() < count {
        let i = (rng.next_u32() as usize) % g.triangles.len();
        if scene.materials[g.tri_material[i] as usize].is_emissive() {
            continue;
        }
        let [a, b, c] = scene.triangle(i);
        let n = (b - a).cross(c - a);
        // Degenerate (zero or NaN area): not a point to sample.
        if n.length().is_nan() || n.length() <= 0.0 {
            continue;
        }
        let (u, v) = (rng.unit(), rng.unit());
        let (u, v) = if u + v > 1.0 {
            (1.0 - u, 1.0 - v)
        } else {
            (u, v)
        };
        out.push((a + (b - a) * u + (c - a) * v, n.normalize()));
    }
    out
}

fn triangle_normal(scene: &Scene, t: u32) -> ([Vec3; 3], Vec3) {
    let v = scene.triangle(t as usize);
    (v, (v[1] - v[0]).cross(v[2] - v[0]).normalize())
}

/// The pmf checks at `p` with receiver normal `nrm` (zero: none): the bit-trail pmf equals
/// the tree enumerated in f64, the pmfs and the no-sample probability sum to 1, `select`
/// over 20000 strata of u_sel picks each light as often as its pmf says, and every light it
/// cannot pick is one that cannot reach `p`.
fn check_pmfs_at(what: &str, scene: &Scene, lights: &LightSampler, p: Vec3, nrm: Vec3) -> f64 {
    let bvh = lights.bvh().expect("bvh sampler");
    let (exact, none) = bvh.enumerate(p, nrm);
    let n = lights.len();
    let mut sum = 0.0f64;
    for (k, &e) in exact.iter().enumerate() {
        let pmf = lights.selection_pmf(p, nrm, k as u32) as f64;
        assert!(
            (pmf - e).abs() <= 1e-5 * e + 1e-12,
            "{what} at {p} n {nrm}: light {k}: bit-trail pmf {pmf} vs enumerated {e}"
        );
        sum += pmf;
    }
    assert!(
        (sum + none - 1.0).abs() < 1e-4,
        "{what} at {p} n {nrm}: pmfs sum to {sum} + no-sample {none}"
    );
    const STRATA: usize = 20000;
    let mut count = vec![0usize; n];
    let mut misses = 0usize;
    for s in 0..STRATA {
        let u = (s as f32 + 0.5) / STRATA as f32;
        match lights.select(p, nrm, u) {
            Some((k, pmf)) => {
                let e = exact[k as usize];
                assert!(
                    (pmf as f64 - e).abs() <= 1e-5 * e,
                    "{what} at {p} n {nrm}: select's pmf {pmf} for light {k} vs {e}"
                );
                count[k as usize] += 1;
            }
            None => misses += 1,
        }
    }
    let tol = 1.5 / STRATA as f64 + 1e-5;
    for (k, &c) in count.iter().enumerate() {
        let freq = c as f64 / STRATA as f64;
        assert!(
            (freq - exact[k]).abs() <= tol,
            "{what} at {p} n {nrm}: light {k} picked with frequency {freq}, pmf {}",
            exact[k]
        );
        if exact[k] == 0.0 {
            assert_eq!(c, 0, "{what}: a light of pmf 0 was picked");
            assert_cannot_reach(what, scene, lights.lights()[k], p);
        }
    }
    // (Misses fall in one interval of u_sel per dead end, so only their presence is checked.)
    assert_eq!(
        misses > 0,
        none > tol,
        "{what} at {p} n {nrm}: {misses} misses, no-sample {none}"
    );
    none
}

/// A light of pmf 0 at `p` must give nothing there: an emissive triangle whose front `p`
/// cannot see (every point of it sees `p` behind its plane), or a spot light whose cone
/// leaves `p` out. Point and directional lights always can.
fn assert_cannot_reach(what: &str, scene: &Scene, light: LightRef, p: Vec3) {
    match light {
        LightRef::Point(i) => panic!("{what}: point light {i} has pmf 0 at {p}"),
        LightRef::Directional(i) => panic!("{what}: directional light {i} has pmf 0 at {p}"),
        LightRef::Spot(i) => {
            let s = &scene.spot_lights[i as usize];
            let cos = (p - s.position).normalize().dot(s.direction);
            assert!(
                cos <= s.outer_angle.cos() + 1e-4,
                "{what}: spot light {i} has pmf 0 at {p} but shines towards it"
            );
        }
        LightRef::Triangle(t) => {
            let (v, n) = triangle_normal(scene, t);
            let mut rng = Rng(t as u64);
            for _ in 0..64 {
                let (a, b) = (rng.unit(), rng.unit());
                let (a, b) = if a + b > 1.0 {
                    (1.0 - a, 1.0 - b)
                } else {
                    (a, b)
                };
                let q = v[0] + (v[1] - v[0]) * a + (v[2] - v[0]) * b;
                assert!(
                    (p - q).dot(n) <= 1e-4 * (p - q).length(),
                    "{what}: triangle {t} has pmf 0 at {p} but emits towards it"
                );
            }
        }
    }
}

fn check_pmfs(what: &str, scene: &Scene, points: usize) {
    let lights = LightSampler::with_kind(scene, LightSamplerKind::Bvh);
    let bvh = lights.bvh().unwrap();
    eprintln!(
        "{what}: {} lights, light BVH depth {}",
        lights.len(),
        bvh.depth()
    );
    let mut none_sum = [0.0; 3];
    let mut pts = surface_points(scene, points, 5);
    // Points on the lights themselves (and their centres) too.
    for (k, l) in lights.lights().iter().enumerate().step_by(7).take(6) {
        if let LightRef::Triangle(t) = l {
            let (v, n) = triangle_normal(scene, *t);
            pts.push(((v[0] + v[1] + v[2]) / 3.0, n));
            pts.push((v[k % 3], -n));
        }
    }
    // Each point without a normal, with its surface's (as the shadow stage quantises it)
    // and with a random one.
    let mut rng = Rng(31);
    for (p, n) in &pts {
        let random = Vec3::new(rng.unit(), rng.unit(), rng.unit()) - Vec3::splat(0.5);
        for (j, nrm) in [Vec3::ZERO, selection_normal(*n), selection_normal(random)]
            .into_iter()
            .enumerate()
        {
            none_sum[j] += check_pmfs_at(what, scene, &lights, *p, nrm);
        }
    }
    eprintln!(
        "{what}: mean probability of no sample {:.4} (no normal), {:.4} (surface), {:.4} (random)",
        none_sum[0] / pts.len() as f64,
        none_sum[1] / pts.len() as f64,
        none_sum[2] / pts.len() as f64
    );
}

#[test]
fn pmfs_match_select_in_a_scene_of_random_emitters() {
    check_pmfs("random emitters", &random_lights_scene(), 40);
}

#[test]
fn pmfs_match_select_with_spot_lights() {
    check_pmfs("spot lights", &spot_lights_scene(), 40);
}

#[test]
fn pmfs_match_select_in_the_conference_room() {
    let Some(scene) = conference() else { return };
    check_pmfs("conference", &scene, 40);
}

/// One light sample, unoccluded, Lambertian (albedo 1) at (p, n): E[Le f cos / pdf]; the
/// light is selected with `n` as the shadow stage quantises it.
fn direct_estimate(
    scene: &Scene,
    lights: &LightSampler,
    p: Vec3,
    n: Vec3,
    samples: usize,
    seed: u64,
) -> (f64, f64) {
    let mut rng = Rng(seed);
    let (mut sum, mut sum2) = (0.0f64, 0.0f64);
    let n_sel = selection_normal(n);
    for _ in 0..samples {
        let (us, u0, u1) = (rng.unit(), rng.unit(), rng.unit());
        let mut c = 0.0f64;
        if let Some(ls) = lights.sample(scene, p, n_sel, us, [u0, u1]) {
            let cos = ls.wi.dot(n);
            if cos > 0.0 {
                let le = gpu_common::lum(ls.radiance.to_array());
                let f = 1.0 / std::f64::consts::PI;
                c = if ls.delta {
                    le * f * cos as f64
                } else {
                    le * f * cos as f64 / ls.pdf as f64
                };
            }
        }
        assert!(c.is_finite(), "non-finite sample at {p}");
        sum += c;
        sum2 += c * c;
    }
    let mean = sum / samples as f64;
    let var = (sum2 / samples as f64 - mean * mean).max(0.0);
    (mean, var)
}

/// bvh and power agree within 4 sigma at each point; returns the mean over points of
/// var(power) / var(bvh) (points with light).
fn compare_estimators(what: &str, scene: &Scene, points: usize, samples: usize) -> f64 {
    let power = LightSampler::with_kind(scene, LightSamplerKind::Power);
    let bvh = LightSampler::with_kind(scene, LightSamplerKind::Bvh);
    let mut ratios = Vec::new();
    for (i, (p, n)) in surface_points(scene, points, 11).into_iter().enumerate() {
        // Off the surface by a hair, on the side of its normal.
        let p = p + n * 1e-3 * (1.0 + p.abs().max_element());
        let (mp, vp) = direct_estimate(scene, &power, p, n, samples, 1000 + i as u64);
        let (mb, vb) = direct_estimate(scene, &bvh, p, n, samples, 2000 + i as u64);
        let sigma = ((vp + vb) / samples as f64).sqrt();
        assert!(
            (mp - mb).abs() <= 4.0 * sigma + 1e-9 * mp.abs(),
            "{what} point {i} {p}: power {mp:.6e} vs bvh {mb:.6e} (sigma {sigma:.3e})"
        );
        if vp > 0.0 && vb > 0.0 {
            ratios.push(vp / vb);
        }
    }
    let mean = ratios.iter().sum::<f64>() / ratios.len().max(1) as f64;
    eprintln!(
        "{what}: variance power / bvh over {} lit points: mean {mean:.2}, min {:.2}, max {:.2}",
        ratios.len(),
        ratios.iter().cloned().fold(f64::INFINITY, f64::min),
        ratios.iter().cloned().fold(0.0, f64::max)
    );
    mean
}

#[test]
fn bvh_estimator_agrees_with_power_in_a_scene_of_random_emitters() {
    compare_estimators("random emitters", &random_lights_scene(), 16, 20000);
}

#[test]
fn bvh_estimator_agrees_with_power_with_spot_lights() {
    compare_estimators("spot lights", &spot_lights_scene(), 16, 20000);
}

#[test]
fn bvh_estimator_agrees_with_power_and_is_less_noisy_in_the_conference_room() {
    let Some(scene) = conference() else { return };
    let ratio = compare_estimators("conference", &scene, 24, 20000);
    assert!(
        ratio >= VARIANCE_GAIN_BOUND,
        "conference: bvh variance only {ratio:.2}x lower than power's"
    );
}

/// Set below what was measured: a mean ratio of 5.47 over the 20 lit points of 24 with the
/// receiver's cosine bound in the importance (3.39 without it); a few points still do worse
/// than power (the smallest ratio was 0.19).
const VARIANCE_GAIN_BOUND: f64 = 2.0;

#[test]
fn unknown_sampler_is_an_error_naming_the_key() {
    assert_eq!(Variant::default().lights.sampler, LightSamplerKind::Bvh);
    let v = common::variant(&["lights.sampler=power"]);
    assert_eq!(v.lights.sampler, LightSamplerKind::Power);
    assert_eq!(
        KernelSettings::from_variant(&v).light_sampler,
        LightSamplerKind::Power
    );
    let err = Variant::default()
        .with_overrides(&["lights.sampler=nearest".to_string()])
        .unwrap_err()
        .to_string();
    assert!(err.contains("lights.sampler"), "{err}");
    assert!(err.contains("nearest") || err.contains("power"), "{err}");
    let err = Variant::from_toml("[lights]\nsampler = \"bvh\"\nsplit = 2\n", "v.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("split"), "{err}");
}

fn bvh_resources(scene: Scene) -> SceneResources {
    let scene = Arc::new(scene);
    let accel = build_accel(
        AccelKind::Bvh2Fast,
        &scene.geometry.positions,
        &scene.geometry.triangles,
    )
    .expect("accel");
    let variant = common::variant(&["lights.sampler=bvh"]);
    SceneResources::new(scene, accel, 16, 16, KernelSettings::from_variant(&variant))
}

const SELECT_PROBE: &str = r#"
// #import lights
@group(0) @binding(0) var<storage, read> input: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> trails: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read> normals: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> output: array<vec4<u32>>;
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&input) { return; }
    let q = input[i];
    // trails[i].y: the normal packed on the CPU (0: none), as shade reads prev_normal.
    let n = unpack_normal(trails[i].y);
    let c = light_select(q.xyz, n, q.w);
    let walked = light_bvh_pmf(q.xyz, n, trails[i].x);
    output[2u * i] = vec4<u32>(select(0u, 1u, c.ok), c.light, bitcast<u32>(c.pmf), bitcast<u32>(walked));
    output[2u * i + 1u] = vec4<u32>(pack_normal(normals[i].xyz), bitcast<vec3<u32>>(n));
}
"#;

/// The WGSL selection at (p, n, u_sel) against the CPU's, a quarter of the points without a
/// normal, the others with their surface's or a random one: same light, pmf within 1e-5,
/// and the bit-trail walk for a random light within 1e-5. A pick may differ only where
/// u_sel falls within rounding of a child boundary: at most 0.2 % of the points. The WGSL
/// `pack_normal` gives the CPU's code for every normal, and `unpack_normal` its direction
/// within 1e-6.
fn gpu_select_matches_cpu(what: &str, scene: Scene, points: usize) {
    let Some(ctx) = gpu_or_skip!() else { return };
    let res = bvh_resources(scene);
    let tables = SceneTables::build(&res).unwrap();
    assert_eq!(tables.scene.light_sampler, 1);
    let set = tables.upload(&ctx).unwrap();
    let lights = &res.lights;
    let bvh = lights.bvh().unwrap();
    let mut rng = Rng(17);
    let mut input = Vec::new();
    let mut trail_of = Vec::new();
    let mut normals = Vec::new();
    let mut light_of = Vec::new();
    let pts = surface_points(&res.scene, points, 23);
    for (i, (p, n)) in pts.iter().enumerate() {
        let p = *p + *n * (rng.unit() - 0.5) * 10.0 * (i % 3) as f32;
        input.push([p.x, p.y, p.z, rng.unit()]);
        let k = rng.next_u32() % lights.len() as u32;
        light_of.push(k);
        let raw = match i % 4 {
            0 => Vec3::ZERO,
            1 => *n,
            2 => -*n * 3.0,
            _ => Vec3::new(rng.unit(), rng.unit(), rng.unit()) - Vec3::splat(0.5),
        };
        normals.push([raw.x, raw.y, raw.z, 0.0]);
        trail_of.push([bvh.trails[k as usize], pack_normal(raw), 0, 0]);
    }
    let out = gpu_common::run_scene_probe(
        &ctx,
        &set,
        SELECT_PROBE,
        vec![
            bytemuck::cast_slice(&input).to_vec(),
            bytemuck::cast_slice(&trail_of).to_vec(),
            bytemuck::cast_slice(&normals).to_vec(),
        ],
        input.len(),
        2,
    );
    let mut picks_differ = 0;
    let mut bad = Vec::new();
    for (i, q) in input.iter().enumerate() {
        let p = Vec3::new(q[0], q[1], q[2]);
        let code = trail_of[i][1];
        let nrm = unpack_normal(code);
        let [ok, light, pmf_bits, walked_bits] = out[2 * i];
        let [gpu_code, mx, my, mz] = out[2 * i + 1];
        if gpu_code != code {
            bad.push(format!(
                "normal {:?}: packed cpu {code:#x} gpu {gpu_code:#x}",
                normals[i]
            ));
        }
        let gpu_n = Vec3::new(f32::from_bits(mx), f32::from_bits(my), f32::from_bits(mz));
        if (gpu_n - nrm).abs().max_element() > 1e-6 {
            bad.push(format!("code {code:#x}: unpacked cpu {nrm} gpu {gpu_n}"));
        }
        let (gpu_pmf, gpu_walked) = (f32::from_bits(pmf_bits), f32::from_bits(walked_bits));
        let cpu_walked = lights.selection_pmf(p, nrm, light_of[i]);
        if gpu_common::relative_diff(cpu_walked, gpu_walked) > 1e-5 {
            bad.push(format!(
                "{p} n {nrm}: light {} walked pmf cpu {cpu_walked} gpu {gpu_walked}",
                light_of[i]
            ));
        }
        match lights.select(p, nrm, q[3]) {
            Some((k, pmf)) if ok == 1 && k == light => {
                if gpu_common::relative_diff(pmf, gpu_pmf) > 1e-5 {
                    bad.push(format!(
                        "{p} n {nrm}: light {k} pmf cpu {pmf} gpu {gpu_pmf}"
                    ));
                }
            }
            None if ok == 0 => {}
            cpu => {
                picks_differ += 1;
                eprintln!(
                    "{what}: {p} n {nrm} u {}: cpu {cpu:?}, gpu ok {ok} light {light} pmf {gpu_pmf}",
                    q[3]
                );
            }
        }
    }
    eprintln!(
        "{what}: {} points, {picks_differ} picks differ, {} mismatches",
        input.len(),
        bad.len()
    );
    assert!(
        bad.is_empty(),
        "{what}: {} mismatches, e.g.\n{}",
        bad.len(),
        bad[..bad.len().min(10)].join("\n")
    );
    assert!(
        picks_differ * 500 <= input.len(),
        "{what}: {picks_differ} picks differ"
    );
}

#[test]
fn gpu_selection_matches_cpu_random_emitters() {
    gpu_select_matches_cpu("random emitters", random_lights_scene(), 4000);
}

#[test]
fn gpu_selection_matches_cpu_with_spot_lights() {
    gpu_select_matches_cpu("spot lights", spot_lights_scene(), 4000);
}

#[test]
fn gpu_selection_matches_cpu_conference() {
    let Some(scene) = conference() else { return };
    gpu_select_matches_cpu("conference", scene, 3000);
}

fn options(size: u32, spp: u32) -> rayflow::render::RenderOptions {
    rayflow::render::RenderOptions {
        tile: 16,
        ..common::spp_options(size, size, spp)
    }
}

/// `path` with the bvh sampler on the GPU against the CPU (same seed), as
/// tests/gpu_render.rs compares renders.
#[test]
fn gpu_path_render_with_bvh_sampler_matches_cpu() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(multi_light_box());
    let variant = common::variant(&["lights.sampler=bvh", "seed=5"]);
    let o = options(32, 16);
    let cpu = render(scene.clone(), &variant, &o).unwrap();
    let (gpu, info) = gpu_common::render_on(ctx, scene, &variant, &o, &Default::default()).unwrap();
    eprintln!("bvh path: {}", rayflow::render_gpu::describe(&info, &gpu));
    assert_eq!(gpu.backend, "gpu");
    gpu_common::compare_renders("bvh path", &cpu, &gpu);
}

/// Whole images, MIS included: `path` with bvh against `path` with power (independent
/// noise, same expectation), on the CPU.
#[test]
fn bvh_path_render_agrees_with_power_on_the_cpu() {
    let scene = Arc::new(multi_light_box());
    let o = options(32, 64);
    let power = render(scene.clone(), &common::variant(&["seed=3"]), &o).unwrap();
    let bvh = render(
        scene,
        &common::variant(&["seed=4", "lights.sampler=bvh"]),
        &o,
    )
    .unwrap();
    assert_blocks_agree("path power vs bvh", &power, &bvh, 4);
}

/// Independent renders of one expectation: the image means within 4 sigma, and the means
/// of `b`×`b` pixel blocks too (at most one block of the 64 beyond 4 sigma, none beyond
/// 6). Per-pixel bounds do not suit independent noise: each pixel's variance estimate
/// from its odd/even halves has one degree of freedom, so a few percent of the pixels fall
/// outside any fixed multiple of it by chance.
fn assert_blocks_agree(
    what: &str,
    a: &rayflow::render::RenderReport,
    c: &rayflow::render::RenderReport,
    b: usize,
) {
    let (sa, sc) = (gpu_common::stats(a), gpu_common::stats(c));
    let w = a.film.image().width as usize;
    let h = sa.len() / w;
    let block = |s: &[(f64, f64)], bx: usize, by: usize| {
        let (mut m, mut v) = (0.0, 0.0);
        for y in by * b..(by + 1) * b {
            for x in bx * b..(bx + 1) * b {
                m += s[y * w + x].0;
                v += s[y * w + x].1;
            }
        }
        let n = (b * b) as f64;
        (m / n, v / (n * n))
    };
    let mut z = Vec::new();
    for by in 0..h / b {
        for bx in 0..w / b {
            let (ma, va) = block(&sa, bx, by);
            let (mc, vc) = block(&sc, bx, by);
            z.push((mc - ma) / (va + vc).sqrt().max(1e-12));
        }
    }
    let beyond4 = z.iter().filter(|z| z.abs() > 4.0).count();
    let worst = z.iter().fold(0.0f64, |m, z| m.max(z.abs()));
    eprintln!(
        "{what}: {} blocks, {beyond4} beyond 4 sigma, worst {worst:.2}",
        z.len()
    );
    let p = sa.len() as f64;
    let mean = |s: &[(f64, f64)]| s.iter().map(|x| x.0).sum::<f64>() / p;
    let sigma = (sa.iter().chain(&sc).map(|x| x.1).sum::<f64>() / (p * p)).sqrt();
    let (ma, mc) = (mean(&sa), mean(&sc));
    eprintln!("{what}: image means {ma:.6} vs {mc:.6}, sigma {sigma:.2e}");
    assert!((ma - mc).abs() <= 4.0 * sigma, "{what}: image means differ");
    assert!(beyond4 <= 1 && worst <= 6.0, "{what}: blocks differ");
    assert_eq!(c.bad_samples, 0, "{what}: non-finite samples");
}

/// A scene without lights (every emitter switched off) renders on the GPU as on the CPU:
/// the lights binding still holds one whole record (a 16-byte placeholder was refused by
/// validation against the 80-byte GpuLight, on the H200 with the dragon OBJ).
#[test]
fn gpu_renders_a_scene_without_lights() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let mut scene = rayflow::scenes::load_scene("cornell").expect("cornell");
    for m in &mut scene.materials {
        m.ke = Vec3::ZERO;
    }
    assert!(LightSampler::new(&scene).is_empty());
    let scene = Arc::new(scene);
    for sampler in ["power", "bvh"] {
        let variant = common::variant(&[&format!("lights.sampler={sampler}"), "seed=5"]);
        let o = options(16, 2);
        let cpu = render(scene.clone(), &variant, &o).unwrap();
        let (gpu, _) = gpu_common::render_on(
            ctx.clone(),
            scene.clone(),
            &variant,
            &o,
            &Default::default(),
        )
        .unwrap_or_else(|e| panic!("{sampler}: a scene without lights on the GPU: {e:#}"));
        assert_eq!(gpu.backend, "gpu");
        gpu_common::compare_renders(&format!("no lights, {sampler}"), &cpu, &gpu);
    }
}
