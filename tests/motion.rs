//! Motion blur and instancing through the CPU path integrator:
//! * a moving black sphere before an emissive wall: each pixel's mean equals one minus the
//!   analytic fraction of (pixel area × shutter time) in which the sphere covers it, within a
//!   confidence bound from the sample variance;
//! * a moving sphere's shadow on a floor under a point light (the shadow rays use the path's
//!   time), against the analytic time-averaged visibility;
//! * static scenes are bit-identical whether a mesh is placed directly or by an identity
//!   instance (two-level accel, time column) and whatever the shutter;
//! * bad scene files (unknown mesh, NaN transform, close < open) are errors naming file and
//!   line.

mod common;

use std::sync::Arc;

use glam::Vec3;
use rayflow::kernels::camera::CameraModel;
use rayflow::render::{render, RenderReport};
use rayflow::scenes::{load_scene, Scene};

fn render_spp(scene: Scene, sets: &[&str], spp: u32) -> RenderReport {
    let opts = common::spp_options(scene.width, scene.height, spp);
    render(Arc::new(scene), &common::variant(sets), &opts).expect("render")
}

/// Shutter-time fraction s ∈ [0, 1] during which the line `o + λ d` (unit d, λ > 0 side)
/// passes within `r` of a centre moving from `c0` to `c1`: a quadratic inequality in s.
fn covered_fraction(o: Vec3, d: Vec3, c0: Vec3, c1: Vec3, r: f32, lambda_max: f32) -> f64 {
    let (o, d) = (o.as_dvec3(), d.as_dvec3());
    let (w0, v) = ((c0.as_dvec3() - o), (c1 - c0).as_dvec3());
    let r = r as f64;
    let a = v.length_squared() - v.dot(d).powi(2);
    let b = 2.0 * (w0.dot(v) - w0.dot(d) * v.dot(d));
    let c = w0.length_squared() - w0.dot(d).powi(2) - r * r;
    let (lo, hi) = if a.abs() < 1e-12 {
        if c < 0.0 {
            (0.0, 1.0)
        } else {
            return 0.0;
        }
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc <= 0.0 {
            return 0.0;
        }
        let q = disc.sqrt();
        ((-b - q) / (2.0 * a), (-b + q) / (2.0 * a))
    };
    // The sphere must lie ahead of the origin and before lambda_max (centre's projection
    // as the test: the spheres here are far from both ends).
    let (lo, hi) = (lo.max(0.0), hi.min(1.0));
    if hi <= lo {
        return 0.0;
    }
    let mid = (lo + hi) / 2.0;
    let along = (w0 + v * mid).dot(d);
    if along <= 0.0 || along >= lambda_max as f64 {
        return 0.0;
    }
    hi - lo
}

/// Per pixel: (estimate, exact, half-width of the bound).
fn check_pixels(name: &str, est: &[f64], exact: &[f64], spp: u32, quad_err: f64) {
    let n = spp as f64;
    let mut worst: (f64, usize) = (0.0, 0);
    let mut z2 = 0.0;
    let mut blurred = 0;
    for (i, (&m, &e)) in est.iter().zip(exact).enumerate() {
        // Samples are 0 or 1 (scaled): the sample variance of a Bernoulli mean.
        let var = (m * (1.0 - m)).max(0.0) * n / (n - 1.0);
        let bound = 5.0 * (var / n).sqrt() + 2.0 / n + quad_err;
        let d = (m - e).abs();
        if e > 0.02 && e < 0.98 {
            blurred += 1;
        }
        if d / bound > worst.0 {
            worst = (d / bound, i);
        }
        if var > 0.0 {
            z2 += (m - e).powi(2) / (var / n);
        }
    }
    let (ratio, i) = worst;
    assert!(
        ratio <= 1.0,
        "{name}: pixel {i}: estimate {} vs analytic {} (bound exceeded {ratio:.2}x)",
        est[i],
        exact[i]
    );
    assert!(
        blurred >= 20,
        "{name}: only {blurred} blurred pixels: the scene does not test motion"
    );
    let mean_z2 = z2 / est.len() as f64;
    assert!(mean_z2 < 4.0, "{name}: mean squared z-score {mean_z2:.2}");
    eprintln!(
        "{name}: worst |error|/bound {ratio:.3}, mean z² {mean_z2:.3}, {blurred} blurred pixels"
    );
}

const SPHERE: &str = r#"
[camera]
eye = [0, 0, 10]
target = [0, 0, 0]
vfov = 18.2
shutter = [0.5, 1.5]
[film]
width = 48
height = 16
[material.black]
kd = [0, 0, 0]
[[mesh]]
shape = "sphere"
radius = 1
segments = 512
rings = 256
smooth = false
name = "ball"
material = "black"
prototype = true
[[instance]]
mesh = "ball"
translate = [-2, 0.3, 0]
[instance.close]
translate = [2, -0.2, 0]
[[light]]
type = "quad"
corner = [-20, -20, -5]
edge1 = [40, 0, 0]
edge2 = [0, 40, 0]
radiance = [1, 1, 1]
"#;

#[test]
fn moving_sphere_matches_analytic_coverage() {
    let scene = common::load_scene_text("sphere", SPHERE);
    let f = scene.features();
    assert!(f.has_motion && f.instances == 1, "{f:?}");
    let (w, h) = (scene.width, scene.height);
    let cam = CameraModel::new(&scene.camera, w, h);
    let spp = 256;
    let r = render_spp(scene, &["integrator=path"], spp);
    let img = common::image(&r);
    let est: Vec<f64> = img.data.iter().map(|p| 1.0 - p[0] as f64).collect();
    let (c0, c1) = (Vec3::new(-2.0, 0.3, 0.0), Vec3::new(2.0, -0.2, 0.0));
    let coverage = |c1: Vec3| -> Vec<f64> {
        const G: u32 = 24;
        (0..w * h)
            .map(|i| {
                let (px, py) = (i % w, i / w);
                let mut sum = 0.0;
                for gy in 0..G {
                    for gx in 0..G {
                        let j = [(gx as f32 + 0.5) / G as f32, (gy as f32 + 0.5) / G as f32];
                        let (o, d) = cam.pinhole_ray(px, py, j);
                        sum += covered_fraction(o, d, c0, c1, 1.0, 100.0);
                    }
                }
                sum / (G * G) as f64
            })
            .collect()
    };
    let exact = coverage(c1);
    check_pixels("moving sphere", &est, &exact, spp, 4e-3);
    // The test has power: the sphere at rest (shutter open) is far off in many pixels.
    let at_rest = coverage(c0);
    let off = est
        .iter()
        .zip(&at_rest)
        .filter(|(m, e)| (*m - *e).abs() > 0.2)
        .count();
    assert!(off > 50, "only {off} pixels tell motion from rest");
}

const SHADOW: &str = r#"
[camera]
eye = [0, 2, 0]
target = [0, 0, 0]
up = [0, 0, -1]
vfov = 50
shutter = [0, 1]
[film]
width = 32
height = 32
[material.floor]
kd = [0.5, 0.5, 0.5]
[material.black]
kd = [0, 0, 0]
[[mesh]]
shape = "box"
min = [-20, -1, -20]
max = [20, 0, 20]
material = "floor"
[[mesh]]
shape = "sphere"
radius = 0.4
segments = 256
rings = 128
smooth = false
name = "ball"
material = "black"
prototype = true
[[instance]]
mesh = "ball"
translate = [-1, 4, 0]
[instance.close]
translate = [1, 4, 0.5]
[[light]]
type = "point"
position = [0, 8, 0]
intensity = [10, 10, 10]
"#;

#[test]
fn moving_shadow_matches_analytic_visibility() {
    let scene = common::load_scene_text("shadow", SHADOW);
    let (w, h) = (scene.width, scene.height);
    let cam = CameraModel::new(&scene.camera, w, h);
    let spp = 256;
    // direct: one bounce, a point light: each sample is visibility × f(x), f known.
    let r = render_spp(scene, &["integrator=direct"], spp);
    let img = common::image(&r);
    let light = Vec3::new(0.0, 8.0, 0.0);
    let (c0, c1) = (Vec3::new(-1.0, 4.0, 0.0), Vec3::new(1.0, 4.0, 0.5));
    const G: u32 = 16;
    let mut est = Vec::new();
    let mut exact = Vec::new();
    for i in 0..w * h {
        let (px, py) = (i % w, i / w);
        // Unoccluded radiance and occluded-time fraction over the pixel (the sphere is
        // outside the camera's view, so camera rays meet the floor y = 0 only).
        let (mut lit, mut vis) = (0.0, 0.0);
        for gy in 0..G {
            for gx in 0..G {
                let j = [(gx as f32 + 0.5) / G as f32, (gy as f32 + 0.5) / G as f32];
                let (o, d) = cam.pinhole_ray(px, py, j);
                let x = o + d * (-o.y / d.y);
                let to_l = light - x;
                let dist = to_l.length();
                let radiance = 0.5 / std::f64::consts::PI * 10.0 * (to_l.y / dist) as f64
                    / (dist * dist) as f64;
                let blocked = covered_fraction(x, to_l / dist, c0, c1, 0.4, dist);
                lit += radiance;
                vis += radiance * (1.0 - blocked);
            }
        }
        let lit = lit / (G * G) as f64;
        // Normalised to [0, 1]: the samples are 0 or ≈ 1 (f varies little in a pixel).
        est.push(img.data[i as usize][0] as f64 / lit);
        exact.push(vis / (G * G) as f64 / lit);
    }
    check_pixels("moving shadow", &est, &exact, spp, 6e-3);
}

const PLAIN: &str = r#"
[camera]
eye = [0, 1, 6]
target = [0, 0.5, 0]
shutter = [SHUTTER]
[film]
width = 40
height = 30
[material.red]
kd = [0.7, 0.2, 0.1]
ks = [0.2, 0.2, 0.2]
ns = 40
[[mesh]]
shape = "box"
min = [-3, -1, -3]
max = [3, 0, 3]
[[mesh]]
shape = "sphere"
radius = 1
center = [0.3, 1, 0]
material = "red"
MESH_TAIL
[[light]]
type = "quad"
corner = [-1, 4, -1]
edge1 = [2, 0, 0]
edge2 = [0, 0, 2]
radiance = [8, 8, 8]
[[light]]
type = "point"
position = [2, 3, 2]
intensity = [3, 3, 3]
"#;

fn plain_scene(shutter: &str, tail: &str) -> String {
    PLAIN.replace("SHUTTER", shutter).replace("MESH_TAIL", tail)
}

fn bits(r: &RenderReport) -> Vec<u32> {
    common::image(r)
        .data
        .iter()
        .flat_map(|p| p.map(f32::to_bits))
        .collect()
}

fn same_bits(what: &str, r: &RenderReport, reference: &[u32]) {
    let b = bits(r);
    let differ = b.iter().zip(reference).filter(|(x, y)| x != y).count();
    assert!(
        differ == 0 && b.len() == reference.len(),
        "{what}: {differ} of {} channel values differ from the plain static render",
        b.len()
    );
}

#[test]
fn static_scenes_render_bit_identically_with_motion_support() {
    let sets = ["shadow.rays=2"];
    let plain = common::load_scene_text("plain", &plain_scene("0, 0", ""));
    assert_eq!(plain.features().instances, 0);
    let flat = plain.geometry.clone();
    let reference = bits(&render_spp(plain, &sets, 6));
    // An open shutter changes nothing without motion.
    let shutter = common::load_scene_text("plain_shutter", &plain_scene("0, 1", ""));
    assert!(!shutter.features().has_motion);
    same_bits("open shutter", &render_spp(shutter, &sets, 6), &reference);
    // The sphere as a prototype placed by an identity instance: the two-level accel and
    // the instance path give the flat path's hits bit for bit.
    let inst = plain_scene(
        "0, 1",
        "prototype = true\nname = \"ball\"\n[[instance]]\nmesh = \"ball\"",
    );
    let inst = common::load_scene_text("plain_instance", &inst);
    assert_eq!(inst.features().instances, 1);
    assert!(!inst.features().has_motion);
    let g = &inst.geometry;
    assert!(
        g.positions == flat.positions
            && g.normals == flat.normals
            && g.triangles == flat.triangles
            && g.tri_material == flat.tri_material,
        "the instance's flattened triangles differ from the plain mesh"
    );
    same_bits("identity instance", &render_spp(inst, &sets, 6), &reference);
    // And the test can fail: a moved instance renders differently.
    let moved = plain_scene(
        "0, 1",
        "prototype = true\nname = \"ball\"\n[[instance]]\nmesh = \"ball\"\ntranslate = [0.1, 0, 0]",
    );
    assert_ne!(
        bits(&render_spp(
            common::load_scene_text("plain_moved", &moved),
            &sets,
            6
        )),
        reference
    );
}

fn load_err(name: &str, text: &str) -> String {
    let p = common::write_temp_scene(name, text);
    match load_scene(p.to_str().unwrap()) {
        Ok(_) => panic!("{name}: expected an error"),
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.contains(&format!("{name}.toml:")),
                "{name}: no file:line in '{msg}'"
            );
            msg
        }
    }
}

#[test]
fn bad_motion_input_names_file_and_line() {
    let e = load_err(
        "bad_mesh",
        &SPHERE.replace("mesh = \"ball\"", "mesh = \"bal\""),
    );
    assert!(
        e.contains("unknown mesh 'bal'") && e.contains("ball"),
        "{e}"
    );
    assert!(
        e.contains(":21:") || e.contains(":22:"),
        "line of the [[instance]]: {e}"
    );
    let e = load_err("bad_nan", &SPHERE.replace("[2, -0.2, 0]", "[2, nan, 0]"));
    assert!(e.contains("not finite"), "{e}");
    let e = load_err("bad_shutter", &SPHERE.replace("[0.5, 1.5]", "[1.5, 0.5]"));
    assert!(e.contains("shutter") && e.contains("close >= open"), "{e}");
    let e = load_err(
        "bad_scale",
        &SPHERE.replace("translate = [2, -0.2, 0]", "scale = -1"),
    );
    assert!(e.contains("scale must be > 0"), "{e}");
    let e = load_err(
        "bad_emitter",
        &SPHERE.replace(
            "[material.black]\nkd = [0, 0, 0]",
            "[material.black]\nke = [1, 1, 1]",
        ),
    );
    assert!(e.contains("moving emitters"), "{e}");
    let e = load_err("bad_proto", &SPHERE.replace("name = \"ball\"\n", ""));
    assert!(e.contains("needs a name"), "{e}");
}
