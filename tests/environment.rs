//! The environment light: a white-furnace sphere (diffuse, albedo a, convex, so every
//! reflected ray escapes) under an environment of radiance L reads L·a and the background
//! reads L, within a bound from the sample variance, for a constant environment and for an
//! equirectangular map of the same radiance (sampled through its 2D distribution), on the CPU
//! and on the GPU; the GPU agrees with the CPU for the same seed, and a scene without an
//! environment compiles no environment code.

mod common;
mod gpu_common;

use std::path::PathBuf;
use std::sync::Arc;

use rayflow::config::{Backend, Variant};
use rayflow::image_io::{write_exr, RgbImage};
use rayflow::render::{render, RenderReport};
use rayflow::scenes::{load_scene, Scene};

const SIZE: u32 = 32;
const ALBEDO: f32 = 0.6;
const L: [f32; 3] = [0.8, 1.0, 1.3];

fn tmp_dir(name: &str) -> PathBuf {
    common::fresh_dir("env", name)
}

/// The furnace scene: a unit sphere seen from 4 units away, `environment` its TOML table.
fn furnace(name: &str, environment: &str) -> Scene {
    let dir = tmp_dir(name);
    let map = RgbImage {
        width: 24,
        height: 12,
        data: vec![L; 24 * 12],
    };
    write_exr(&dir.join("uniform.exr"), &map).unwrap();
    let text = format!(
        r#"
[camera]
eye = [0, 0, 4]
target = [0, 0, 0]
vfov = 40
[film]
width = {SIZE}
height = {SIZE}
[[mesh]]
shape = "sphere"
radius = 1
segments = 96
rings = 48
material = "white"
[material.white]
kd = [{ALBEDO}, {ALBEDO}, {ALBEDO}]
[environment]
{environment}
"#
    );
    let p = dir.join("furnace.toml");
    std::fs::write(&p, text).unwrap();
    load_scene(p.to_str().unwrap()).expect("scene")
}

fn variant(backend: Backend) -> Variant {
    let mut v = common::variant(&["integrator=path", "path.max_depth=8"]);
    v.backend = backend;
    v
}

fn render_on(scene: &Scene, backend: Backend, spp: u32) -> RenderReport {
    render(
        Arc::new(scene.clone()),
        &variant(backend),
        &common::spp_options(SIZE, SIZE, spp),
    )
    .expect("render")
}

/// Per channel, the mean over `pixels` of (value − expected) is within 4.5 sigma of 0, the
/// sigma from the odd/even sample sums' spread.
fn assert_reads(what: &str, r: &RenderReport, pixels: &[usize], expected: [f32; 3]) {
    let img = r.film.image();
    let (odd, even) = r.film.odd_even_images();
    for (c, &e) in expected.iter().enumerate() {
        let n = pixels.len() as f64;
        let mean: f64 = pixels.iter().map(|&i| img.data[i][c] as f64).sum::<f64>() / n;
        let var: f64 = pixels
            .iter()
            .map(|&i| (odd.data[i][c] as f64 - even.data[i][c] as f64).powi(2) / 4.0)
            .sum::<f64>()
            / (n * n);
        let sigma = var.sqrt();
        let e = e as f64;
        eprintln!(
            "{what} channel {c}: mean {mean:.5} expected {e:.5} (diff {:+.2e}, sigma {sigma:.2e})",
            mean - e
        );
        assert!(
            (mean - e).abs() <= 4.5 * sigma + 1e-5 * e,
            "{what} channel {c}: mean {mean} vs {e} (sigma {sigma:.3e})"
        );
    }
}

/// Pixels well inside the sphere's disk and well outside it.
fn sphere_and_background() -> (Vec<usize>, Vec<usize>) {
    // The sphere's disk: tan(asin(1/4)) / tan(20°) of the half height, 11.3 pixels of 16.
    let c = SIZE as f32 / 2.0;
    let (mut inside, mut outside) = (Vec::new(), Vec::new());
    for y in 0..SIZE {
        for x in 0..SIZE {
            let r = ((x as f32 + 0.5 - c).powi(2) + (y as f32 + 0.5 - c).powi(2)).sqrt();
            let i = (y * SIZE + x) as usize;
            if r < 9.0 {
                inside.push(i);
            } else if r > 13.5 {
                outside.push(i);
            }
        }
    }
    (inside, outside)
}

fn check_furnace(what: &str, r: &RenderReport) {
    let (inside, outside) = sphere_and_background();
    assert_eq!(r.bad_samples, 0, "{what}: non-finite samples");
    assert_reads(&format!("{what} sphere"), r, &inside, L.map(|l| l * ALBEDO));
    assert_reads(&format!("{what} background"), r, &outside, L);
}

const CONSTANT: &str = "radiance = [0.8, 1.0, 1.3]";
const MAP: &str = "map = \"uniform.exr\"\nrotation = 30";

#[test]
fn furnace_under_a_constant_environment_on_the_cpu() {
    let s = furnace("const-cpu", CONSTANT);
    assert!(s.features().has_environment);
    check_furnace("cpu constant", &render_on(&s, Backend::Cpu, 64));
}

#[test]
fn furnace_under_a_uniform_map_on_the_cpu() {
    let s = furnace("map-cpu", MAP);
    check_furnace("cpu map", &render_on(&s, Backend::Cpu, 64));
}

#[test]
fn environment_with_an_area_light_keeps_both_under_mis() {
    // Adding a black (non-emitting) quad light leaves the environment alone; adding an
    // emitter splits light sampling between the two, and the furnace still holds where the
    // emitter is out of view of the measured pixels (it sits behind the camera, facing away).
    let s = furnace(
        "mis",
        "radiance = [0.8, 1.0, 1.3]\n[[light]]\ntype = \"quad\"\ncorner = [-1, -1, 1000]\nedge1 = [2, 0, 0]\nedge2 = [0, 2, 0]\nradiance = [5, 5, 5]",
    );
    assert!(s.features().emissive_triangles > 0 && s.features().has_environment);
    check_furnace("cpu env + area light", &render_on(&s, Backend::Cpu, 64));
}

#[test]
fn a_scene_without_an_environment_compiles_no_environment_code() {
    let s = furnace("none", CONSTANT);
    let mut plain = s.clone();
    plain.environment = None;
    assert!(!plain.features().has_environment);
    let graph = rayflow::integrators::build_graph(&plain.features(), &variant(Backend::Cpu))
        .expect("graph")
        .to_text();
    assert!(
        graph.contains("no environment"),
        "the pruned graph says why shadow went:\n{graph}"
    );
    // Without lights or environment, nothing lights the sphere: the image is black.
    let r = render_on(&plain, Backend::Cpu, 4);
    assert!(r.film.image().data.iter().all(|p| *p == [0.0; 3]));
}

#[test]
fn gpu_furnace_agrees_with_the_cpu() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    for (what, env) in [("constant", CONSTANT), ("map", MAP)] {
        let s = furnace(&format!("gpu-{what}"), env);
        let gpu = render_on(&s, Backend::Gpu, 64);
        check_furnace(&format!("gpu {what}"), &gpu);
        let cpu = render_on(&s, Backend::Cpu, 64);
        gpu_common::compare_renders(&format!("gpu vs cpu {what}"), &cpu, &gpu);
    }
}

/// The hybrid integrator lights the sphere by light sampling (the environment included) and
/// takes the indirect light from the irradiance cache, whose gathers see the environment but
/// must not count it at their first hit (the renderer light-samples that): on a convex sphere
/// the indirect light is zero, so the furnace holds only if the environment is counted once.
#[test]
fn hybrid_furnace_counts_the_environment_once_on_cpu_and_gpu() {
    let s = furnace("hybrid", CONSTANT);
    let hybrid = |backend: Backend| {
        let mut v = common::variant(&["integrator=hybrid", "path.max_depth=8"]);
        v.backend = backend;
        render(
            Arc::new(s.clone()),
            &v,
            &common::spp_options(SIZE, SIZE, 64),
        )
        .expect("render")
    };
    check_furnace("cpu hybrid", &hybrid(Backend::Cpu));
    let Some(_ctx) = gpu_or_skip!() else { return };
    check_furnace("gpu hybrid", &hybrid(Backend::Gpu));
}
