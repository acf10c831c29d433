//! The GPU two-level walk (kernels/src/two_level.wgsl) against the CPU's TwoLevel on a
//! scene of moving instances (translation, rotation by slerp, scale) over static geometry:
//! * closest and any hit on random rays at random shutter times: the same hit/miss and prim,
//!   t within 1e-5 relative. The rays aim at triangle interiors at the time of the ray
//!   (at least 5% of the barycentric range from two edges); the poses at mid-shutter use
//!   glam's slerp polynomials on both sides (pose.wgsl) but may round differently, so a ray
//!   may still land on the other side of an edge: at most 0.1% of the rays may disagree
//!   (on lavapipe none, and every t is bit-identical).
//! * a moving-scene render on the GPU agrees with the CPU render of the same seed within
//!   the statistical bound of tests/gpu_render.rs.

mod common;
mod gpu_common;

use std::sync::Arc;

use rayflow::accel::Ray;
use rayflow::config::Variant;
use rayflow::kernels::gpu::SceneTables;
use rayflow::pipeline::gpu::{bytemuck, GpuOptions};
use rayflow::render::render;
use rayflow::scenes::{Scene, Vec3};

use gpu_common::{relative_diff, Rng};

const MOVING: &str = r#"
[camera]
eye = [0, 2, 8]
target = [0, 0.5, 0]
vfov = 40
shutter = [0.25, 1.25]
[film]
width = 32
height = 32
[material.floor]
kd = [0.6, 0.6, 0.6]
[material.red]
kd = [0.8, 0.2, 0.2]
[material.blue]
kd = [0.2, 0.3, 0.8]
[[mesh]]
shape = "box"
min = [-5, -1, -5]
max = [5, 0, 5]
material = "floor"
[[mesh]]
shape = "sphere"
radius = 0.6
segments = 24
rings = 12
smooth = false
name = "ball"
material = "red"
prototype = true
[[mesh]]
shape = "box"
min = [-0.5, -0.5, -0.5]
max = [0.5, 0.5, 0.5]
name = "cube"
material = "blue"
prototype = true
[[instance]]
mesh = "ball"
translate = [-2, 0.6, 0]
[instance.close]
translate = [-0.5, 1.2, 0.5]
[[instance]]
mesh = "cube"
translate = [1.5, 0.6, 0]
[instance.close]
translate = [1.5, 0.9, 0]
rotate = [30, 120, 0]
scale = [1.5, 0.7, 1]
[[instance]]
mesh = "ball"
translate = [0, 0.5, -2]
scale = 0.7
[[light]]
type = "point"
position = [0, 5, 3]
intensity = [30, 30, 30]
"#;

/// The scene, from a file of its own per caller (the tests run in parallel).
fn moving_scene(name: &str) -> Scene {
    common::load_scene_text(name, MOVING)
}

const PROBE: &str = r#"
// #import accel_at
@group(0) @binding(0) var<storage, read> rays: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> times: array<f32>;
@group(0) @binding(2) var<storage, read_write> output: array<vec4<u32>>;
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&times) { return; }
    let o = rays[2u * i];
    let d = rays[2u * i + 1u];
    let h = bvh_closest_at(o.xyz, o.w, d.xyz, d.w, times[i]);
    let occ = bvh_occluded_at(o.xyz, o.w, d.xyz, d.w, times[i]);
    output[i] = vec4<u32>(bitcast<u32>(h.t), h.prim, select(0u, 1u, occ), 0u);
}
"#;

#[test]
fn two_level_walk_matches_cpu_at_random_times() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(moving_scene("walk"));
    assert!(scene.features().has_motion);
    let (res, _) =
        rayflow::render_cache::scene_resources(scene.clone(), &Variant::default(), 32, 32).unwrap();
    let tl = res.accel.as_two_level().expect("a two-level accel");
    assert!(tl.instances().iter().any(|i| i.motion.is_moving()));
    let tables = SceneTables::build(&res).unwrap();
    assert!(tables.two_level_layout.is_some());
    let set = tables.upload(&ctx).unwrap();
    let ntri = scene.geometry.triangles.len() as u32;
    let shutter = scene.camera.shutter;
    let mut rng = Rng(9);
    let (mut rays, mut times) = (Vec::new(), Vec::new());
    for i in 0..6000u32 {
        let time = shutter[0] + (shutter[1] - shutter[0]) * rng.unit();
        let prim = rng.next_u32() % ntri;
        let (u, v) = (0.05 + 0.45 * rng.unit(), 0.05 + 0.45 * rng.unit());
        let (target, ..) = rayflow::kernels::motion::surface_at_time(&scene, prim, u, v, time);
        let origin = match i % 3 {
            0 => scene.camera.eye,
            _ => Vec3::new(
                rng.unit() * 12.0 - 6.0,
                rng.unit() * 4.0 - 0.5,
                rng.unit() * 12.0 - 6.0,
            ),
        };
        let tmax = if i % 7 == 0 {
            0.3 + rng.unit()
        } else {
            f32::INFINITY
        };
        rays.push(Ray {
            origin,
            tmin: 0.0,
            dir: target - origin,
            tmax,
        });
        times.push(time);
    }
    let times_in: &[u8] = bytemuck::cast_slice(&times);
    let out = gpu_common::run_ray_probe(&ctx, &set, PROBE, &rays, &[times_in], 1);
    let (mut bad, mut hits, mut moving_hits, mut occluded) = (Vec::new(), 0, 0, 0);
    let mut worst_t = 0.0f32;
    for (i, (r, &time)) in rays.iter().zip(&times).enumerate() {
        let cpu = res.accel.intersect_at(r, time);
        let cpu_occ = res.accel.occluded_at(r, time);
        let (gt, gprim, gocc) = (f32::from_bits(out[i][0]), out[i][1], out[i][2] != 0);
        occluded += cpu_occ as u32;
        if cpu_occ != gocc {
            bad.push(format!(
                "ray {i} at {time}: occluded cpu {cpu_occ} gpu {gocc}"
            ));
        }
        if cpu.is_hit() != (gprim != u32::MAX) || (cpu.is_hit() && cpu.prim != gprim) {
            bad.push(format!(
                "ray {i} at {time}: cpu prim {} t {} gpu prim {gprim} t {gt}",
                cpu.prim, cpu.t
            ));
        } else if cpu.is_hit() {
            hits += 1;
            let inst = &scene.geometry.instancing;
            if inst
                .instance_of(cpu.prim)
                .is_some_and(|k| inst.instances[k].is_moving())
            {
                moving_hits += 1;
            }
            worst_t = worst_t.max(relative_diff(cpu.t, gt));
            if relative_diff(cpu.t, gt) > 1e-5 {
                bad.push(format!("ray {i}: t cpu {} gpu {gt}", cpu.t));
            }
        }
    }
    eprintln!(
        "{} rays: {hits} closest hits ({moving_hits} on moving instances), {occluded} occluded, {} disagree, worst relative t difference {worst_t:.2e}",
        rays.len(),
        bad.len()
    );
    for b in bad.iter().take(10) {
        eprintln!("  {b}");
    }
    assert!(
        hits > 3000 && moving_hits > 500,
        "the rays do not test the walk"
    );
    assert!(
        bad.len() * 1000 <= rays.len(),
        "{} of {} rays disagree",
        bad.len(),
        rays.len()
    );
}

#[test]
fn moving_scene_render_matches_cpu() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(moving_scene("render"));
    let o = common::spp_options(32, 32, 16);
    let variant = Variant::default();
    let cpu = render(scene.clone(), &variant, &o).unwrap();
    let (gpu, _) =
        gpu_common::render_on(ctx, scene.clone(), &variant, &o, &GpuOptions::default()).unwrap();
    assert_eq!(gpu.backend, "gpu");
    gpu_common::assert_images_agree("moving scene", &cpu, &gpu);
    // The bound has power: the same scene at rest (shutter closed at open) differs.
    let mut still = (*scene).clone();
    still.camera.shutter = [still.camera.shutter[0]; 2];
    let at_rest = render(Arc::new(still), &variant, &o).unwrap();
    let off =
        gpu_common::pixels_outside_bound(&gpu_common::stats(&at_rest), &gpu_common::stats(&gpu));
    assert!(
        off > 10,
        "only {off} pixels tell the moving scene from the still one"
    );
}

#[test]
fn other_walks_refuse_an_instanced_scene_naming_the_accels() {
    let scene = Arc::new(moving_scene("layouts"));
    let (res, _) =
        rayflow::render_cache::scene_resources(scene, &Variant::default(), 32, 32).unwrap();
    for accel in [
        rayflow::config::Accel::Bvh2Stackless,
        rayflow::config::Accel::Cwbvh,
    ] {
        let err = SceneTables::build_with(&res, accel)
            .err()
            .expect("an error");
        assert!(
            err.contains("instances")
                && err.contains("bvh2 or bvh2-hq")
                && err.contains(accel.name()),
            "{err}"
        );
    }
}
