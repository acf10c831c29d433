//! Spot and directional lights end to end: a glTF file with a spot light (smooth falloff,
//! on a scaled and turned node) and a directional light renders as the same scene written in
//! TOML (same seed, float tolerance), and the GPU agrees with the CPU under both light
//! samplers; a scene without them compiles none of their code; bad values (cone angles out
//! of order or range, a zero direction, a negative intensity) are errors naming the file
//! and the light, from TOML and from glTF. The conformance suite (tests/conformance.rs)
//! holds both against Mitsuba 3, and kernels/src/lights.rs tests the falloff's formula.

mod common;
#[path = "common/gltf_writer.rs"]
mod gltf_writer;
mod gpu_common;

use common::assert_same_image;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Quat, Vec3};
use gltf_writer::{cube, obj_text, write_json, GltfWriter};
use rayflow::accel::{build_accel, AccelKind};
use rayflow::config::Backend;
use rayflow::kernels::{KernelSettings, SceneResources};
use rayflow::render::{render, RenderReport};
use rayflow::scenes::{load_scene, Scene};
use serde_json::json;

fn tmp_dir(name: &str) -> PathBuf {
    common::fresh_dir("lights", name)
}

const SPOT_POSITION: [f32; 3] = [0.4, 2.5, 1.0];
/// The spot's node turns −z onto its axis: down and a little back and to the left.
const SPOT_EULER_DEG: [f32; 3] = [-75.0, 12.0, 0.0];
const SPOT_INNER_DEG: f32 = 15.0;
const SPOT_OUTER_DEG: f32 = 35.0;
const SPOT_COLOR: [f32; 3] = [1.0, 0.8, 0.6];
const SPOT_INTENSITY: f32 = 8.0;
/// The directional light's node turns −z onto the way the light travels.
const SUN_EULER_DEG: [f32; 3] = [-55.0, -30.0, 0.0];
const SUN_COLOR: [f32; 3] = [0.6, 0.7, 1.0];
const SUN_LUX: f32 = 1.5;
const CAMERA_EYE: [f32; 3] = [0.0, 1.6, 5.0];
const CAMERA_PITCH_DEG: f32 = -15.0;

/// As a TOML `rotate = [x, y, z]`: x first, then y, then z.
fn euler(d: [f32; 3]) -> Quat {
    Quat::from_rotation_z(d[2].to_radians())
        * Quat::from_rotation_y(d[1].to_radians())
        * Quat::from_rotation_x(d[0].to_radians())
}

fn floor() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    (
        vec![
            [-3.0, 0.0, -3.0],
            [-3.0, 0.0, 3.0],
            [3.0, 0.0, 3.0],
            [3.0, 0.0, -3.0],
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
}

/// A floor, a cube, a camera, a spot light and a directional light, as glTF.
fn lit_scene() -> GltfWriter {
    let mut w = GltfWriter::new();
    let m_floor = w.material(json!({
        "name": "floor",
        "pbrMetallicRoughness": { "baseColorFactor": [0.7, 0.7, 0.7, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 }
    }));
    let m_cube = w.material(json!({
        "name": "cube",
        "pbrMetallicRoughness": { "baseColorFactor": [0.3, 0.5, 0.8, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 }
    }));
    let (fp, ft) = floor();
    let floor_mesh = w.mesh("floor", &fp, None, &ft, Some(m_floor));
    let (cp, ct) = cube();
    let cube_mesh = w.mesh("cube", &cp, None, &ct, Some(m_cube));
    let cam = w.camera("main", 45f32.to_radians(), Some(1.0));
    let spot = w.light(json!({
        "type": "spot", "name": "torch", "color": SPOT_COLOR, "intensity": SPOT_INTENSITY,
        "spot": { "innerConeAngle": SPOT_INNER_DEG.to_radians(), "outerConeAngle": SPOT_OUTER_DEG.to_radians() }
    }));
    let sun = w.light(
        json!({ "type": "directional", "name": "sun", "color": SUN_COLOR, "intensity": SUN_LUX }),
    );
    w.node(json!({ "name": "floor", "mesh": floor_mesh }), true);
    w.node(
        json!({ "name": "cube", "mesh": cube_mesh, "translation": [0.0, 0.5, 0.0] }),
        true,
    );
    // Scale does not shape the cone: the node's scale leaves the light as it is.
    w.node(
        json!({ "name": "torch", "translation": SPOT_POSITION,
                "rotation": euler(SPOT_EULER_DEG).to_array(), "scale": [2.0, 0.5, 3.0],
                "extensions": { "KHR_lights_punctual": { "light": spot } } }),
        true,
    );
    w.node(
        json!({ "name": "sun", "rotation": euler(SUN_EULER_DEG).to_array(),
                "extensions": { "KHR_lights_punctual": { "light": sun } } }),
        true,
    );
    w.node(
        json!({ "name": "camera", "camera": cam, "translation": CAMERA_EYE,
                "rotation": Quat::from_rotation_x(CAMERA_PITCH_DEG.to_radians()).to_array() }),
        true,
    );
    w
}

/// The same scene in TOML: the lights' directions are the nodes' −z, intensity and
/// irradiance the colour times glTF's candela and lux.
fn toml_twin(dir: &Path) -> PathBuf {
    let (fp, ft) = floor();
    std::fs::write(dir.join("floor.obj"), obj_text(&fp, &ft)).unwrap();
    let (cp, ct) = cube();
    std::fs::write(dir.join("cube.obj"), obj_text(&cp, &ct)).unwrap();
    let cam_rot = Quat::from_rotation_x(CAMERA_PITCH_DEG.to_radians());
    let eye = Vec3::from(CAMERA_EYE);
    let v = |v: Vec3| format!("[{:?}, {:?}, {:?}]", v.x, v.y, v.z);
    let spot_dir = euler(SPOT_EULER_DEG) * Vec3::NEG_Z;
    let sun_dir = euler(SUN_EULER_DEG) * Vec3::NEG_Z;
    let text = format!(
        r#"
[camera]
eye = {eye}
target = {target}
up = {up}
vfov = 45.0
[film]
width = 512
height = 512
[[mesh]]
file = "floor.obj"
material = "floor"
[[mesh]]
file = "cube.obj"
translate = [0.0, 0.5, 0.0]
material = "cube"
[[light]]
type = "spot"
name = "torch"
position = {spot_pos:?}
direction = {spot_dir}
intensity = {spot_i}
inner_angle = {SPOT_INNER_DEG:?}
outer_angle = {SPOT_OUTER_DEG:?}
[[light]]
type = "directional"
name = "sun"
direction = {sun_dir}
irradiance = {sun_e}
[material.floor]
kd = [0.7, 0.7, 0.7]
kind = "diffuse"
[material.cube]
kd = [0.3, 0.5, 0.8]
kind = "diffuse"
"#,
        eye = v(eye),
        target = v(eye + cam_rot * Vec3::NEG_Z),
        up = v(cam_rot * Vec3::Y),
        spot_pos = SPOT_POSITION,
        spot_dir = v(spot_dir),
        spot_i = v(Vec3::from(SPOT_COLOR) * SPOT_INTENSITY),
        sun_dir = v(sun_dir),
        sun_e = v(Vec3::from(SUN_COLOR) * SUN_LUX),
    );
    let p = dir.join("twin.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn render_on(scene: &Scene, backend: Backend, sampler: &str, spp: u32) -> RenderReport {
    let mut v = common::variant(&[
        "integrator=path",
        "path.max_depth=4",
        &format!("lights.sampler={sampler}"),
    ]);
    v.backend = backend;
    render(
        Arc::new(scene.clone()),
        &v,
        &common::spp_options(40, 40, spp),
    )
    .expect("render")
}

#[test]
fn gltf_spot_and_directional_lights_load_as_their_toml_twins() {
    let dir = tmp_dir("load");
    let gltf = load_scene(lit_scene().write_gltf(&dir, "scene").to_str().unwrap()).unwrap();
    let twin = load_scene(toml_twin(&dir).to_str().unwrap()).unwrap();
    // Nothing about the lights is skipped or approximated (the only warning is the
    // materials' mapping).
    assert!(
        gltf.warnings
            .iter()
            .all(|w| w.contains("materials approximated")),
        "{:?}",
        gltf.warnings
    );
    assert_eq!(gltf.spot_lights.len(), 1);
    assert_eq!(gltf.directional_lights.len(), 1);
    assert_eq!(gltf.features(), twin.features());
    let (a, b) = (gltf.spot_lights[0], twin.spot_lights[0]);
    assert!(a.position.abs_diff_eq(b.position, 1e-6));
    assert!(a.direction.abs_diff_eq(b.direction, 1e-6), "{a:?} vs {b:?}");
    assert!(a.intensity.abs_diff_eq(b.intensity, 1e-6));
    assert!((a.inner_angle - b.inner_angle).abs() < 1e-6);
    assert!((a.outer_angle - b.outer_angle).abs() < 1e-6);
    let (a, b) = (gltf.directional_lights[0], twin.directional_lights[0]);
    assert!(a.direction.abs_diff_eq(b.direction, 1e-6), "{a:?} vs {b:?}");
    assert!(a.irradiance.abs_diff_eq(b.irradiance, 1e-6));
}

#[test]
fn gltf_spot_and_directional_lights_render_as_the_toml_twin_on_cpu_and_gpu() {
    let dir = tmp_dir("render");
    let gltf = load_scene(lit_scene().write_gltf(&dir, "scene").to_str().unwrap()).unwrap();
    let twin = load_scene(toml_twin(&dir).to_str().unwrap()).unwrap();
    let spp = 16;
    for sampler in ["power", "bvh"] {
        let cpu = render_on(&gltf, Backend::Cpu, sampler, spp);
        assert_same_image(
            &format!("{sampler}: glTF vs TOML twin"),
            &render_on(&twin, Backend::Cpu, sampler, spp),
            &cpu,
        );
        let Some(_ctx) = gpu_or_skip!() else { continue };
        let gpu = render_on(&gltf, Backend::Gpu, sampler, spp);
        gpu_common::compare_renders(&format!("{sampler}: gpu vs cpu"), &cpu, &gpu);
    }
}

/// The scene's lights alone: each one lights the scene (the image is not black) on the CPU
/// and the GPU alike, so neither kernel drops a kind.
#[test]
fn each_light_alone_lights_the_scene_on_cpu_and_gpu() {
    let dir = tmp_dir("alone");
    let twin = load_scene(toml_twin(&dir).to_str().unwrap()).unwrap();
    let mut spot = twin.clone();
    spot.directional_lights.clear();
    let mut sun = twin;
    sun.spot_lights.clear();
    for (what, s) in [("spot", spot), ("directional", sun)] {
        for sampler in ["power", "bvh"] {
            let cpu = render_on(&s, Backend::Cpu, sampler, 8);
            let mean = cpu
                .film
                .image()
                .data
                .iter()
                .map(|p| p[1] as f64)
                .sum::<f64>()
                / 1600.0;
            assert!(mean > 1e-2, "{what} {sampler}: mean {mean}");
            let Some(_ctx) = gpu_or_skip!() else { continue };
            let gpu = render_on(&s, Backend::Gpu, sampler, 8);
            gpu_common::compare_renders(&format!("{what} {sampler}: gpu vs cpu"), &cpu, &gpu);
        }
    }
}

/// The library's SPOT_LIGHTS and DIRECTIONAL_LIGHTS flags are on only for a scene with such
/// lights, so a scene without them compiles none of their code.
#[test]
fn only_scenes_with_spot_or_directional_lights_compile_their_code() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let dir = tmp_dir("flags");
    let twin = load_scene(toml_twin(&dir).to_str().unwrap()).unwrap();
    let mut spot = twin.clone();
    spot.directional_lights.clear();
    let mut none = spot.clone();
    none.spot_lights.clear();
    let flags = |s: &Scene| {
        let v = common::variant(&[]);
        let scene = Arc::new(s.clone());
        let accel = build_accel(
            AccelKind::Bvh2Fast,
            &scene.geometry.positions,
            &scene.geometry.triangles,
        )
        .expect("accel");
        let res = SceneResources::new(scene, accel, 40, 40, KernelSettings::from_variant(&v));
        let tables = rayflow::kernels::gpu::upload::SceneTables::build(&res).unwrap();
        let set = tables.upload(&ctx).unwrap();
        let f = set.library.flags().to_vec();
        (
            f.iter().any(|f| f == "SPOT_LIGHTS"),
            f.iter().any(|f| f == "DIRECTIONAL_LIGHTS"),
        )
    };
    assert_eq!(flags(&twin), (true, true));
    assert_eq!(flags(&spot), (true, false));
    assert_eq!(flags(&none), (false, false));
}

/// A TOML scene with `light` as its only [[light]]: loading fails naming the file, the light
/// and every one of `needles`.
fn expect_toml_error(name: &str, light: &str, needles: &[&str]) {
    let text = format!(
        "[[mesh]]\nshape = \"box\"\nmin = [0, 0, 0]\nmax = [1, 1, 1]\n[[light]]\n{light}\n"
    );
    let path = common::write_temp_scene(name, &text);
    let e = match load_scene(path.to_str().unwrap()) {
        Ok(_) => panic!("{name}: loaded"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains(&path.display().to_string()),
        "{name}: names the file: {e}"
    );
    for n in needles {
        assert!(e.contains(n), "{name}: error lacks {n:?}: {e}");
    }
}

#[test]
fn bad_toml_spot_and_directional_lights_are_errors_naming_the_file_and_the_light() {
    let spot = |extra: &str| {
        format!(
            "type = \"spot\"\nname = \"torch\"\nposition = [0, 3, 0]\ndirection = [0, -1, 0]\n{extra}"
        )
    };
    let cases = [
        (
            "order",
            spot("intensity = [1, 1, 1]\ninner_angle = 40\nouter_angle = 30"),
            vec!["light 'torch'", "inner angle must not exceed the outer angle"],
        ),
        (
            "wide",
            spot("intensity = [1, 1, 1]\nouter_angle = 120"),
            vec!["light 'torch'", "outer_angle 120", "(0, 90]"],
        ),
        (
            "zero-cone",
            spot("intensity = [1, 1, 1]\nouter_angle = 0"),
            vec!["light 'torch'", "outer angle must be in (0, 90]"],
        ),
        (
            "negative-inner",
            spot("intensity = [1, 1, 1]\ninner_angle = -5"),
            vec!["light 'torch'", "inner angle must be >= 0"],
        ),
        (
            "negative-intensity",
            spot("intensity = [1, -1, 1]"),
            vec!["light 'torch'", "intensity must be finite and >= 0"],
        ),
        (
            "no-intensity",
            spot(""),
            vec!["light 'torch'", "needs position, direction and intensity"],
        ),
        (
            "stray-key",
            spot("intensity = [1, 1, 1]\nirradiance = [1, 1, 1]"),
            vec!["a spot light takes", "not irradiance"],
        ),
        (
            "zero-direction",
            "type = \"spot\"\nposition = [0, 3, 0]\ndirection = [0, 0, 0]\nintensity = [1, 1, 1]"
                .to_string(),
            vec!["light 0", "direction [0, 0, 0] must be finite and not zero"],
        ),
        (
            "sun-zero-direction",
            "type = \"directional\"\nname = \"sun\"\ndirection = [0, 0, 0]\nirradiance = [1, 1, 1]"
                .to_string(),
            vec!["light 'sun'", "must be finite and not zero"],
        ),
        (
            "sun-negative",
            "type = \"directional\"\nname = \"sun\"\ndirection = [0, -1, 0]\nirradiance = [-1, 1, 1]"
                .to_string(),
            vec!["light 'sun'", "irradiance must be finite and >= 0"],
        ),
        (
            "sun-position",
            "type = \"directional\"\ndirection = [0, -1, 0]\nirradiance = [1, 1, 1]\nposition = [0, 1, 0]"
                .to_string(),
            vec!["a directional light takes direction, irradiance only", "not position"],
        ),
    ];
    for (name, light, needles) in cases {
        expect_toml_error(&format!("bad-light-{name}.toml"), &light, &needles);
    }
}

#[test]
fn bad_gltf_spot_and_directional_lights_are_errors_naming_the_file_and_the_light() {
    let dir = tmp_dir("bad");
    let base = |light: serde_json::Value, node: serde_json::Value| {
        let mut w = GltfWriter::new();
        let (fp, ft) = floor();
        let m = w.mesh("floor", &fp, None, &ft, None);
        w.node(json!({ "mesh": m }), true);
        let l = w.light(light);
        let mut n = node;
        n["extensions"] = json!({ "KHR_lights_punctual": { "light": l } });
        w.node(n, true);
        w
    };
    let cases = [
        (
            "order",
            json!({ "type": "spot", "name": "torch", "spot": { "innerConeAngle": 0.6, "outerConeAngle": 0.4 } }),
            json!({ "name": "t" }),
            vec![
                "light 'torch'",
                "innerConeAngle 0.6",
                "must not exceed the outer angle",
            ],
        ),
        (
            "wide",
            json!({ "type": "spot", "name": "torch", "spot": { "outerConeAngle": 2.0 } }),
            json!({ "name": "t" }),
            vec!["light 'torch'", "outerConeAngle 2", "(0, 90]"],
        ),
        (
            "negative",
            json!({ "type": "spot", "name": "torch", "intensity": -2.0, "spot": {} }),
            json!({ "name": "t" }),
            vec!["light 'torch'", "intensity -2 must be finite and >= 0"],
        ),
        (
            "flat-node",
            json!({ "type": "directional", "name": "sun" }),
            json!({ "name": "s", "scale": [1.0, 1.0, 0.0] }),
            vec!["light 'sun'", "node 's'", "no direction"],
        ),
    ];
    for (name, light, node, needles) in cases {
        let w = base(light, node);
        let mut doc = w.json(Some(&format!("{name}.bin")));
        std::fs::write(dir.join(format!("{name}.bin")), &w.bin).unwrap();
        doc["extensionsUsed"] = json!(["KHR_lights_punctual"]);
        let p = write_json(&dir, &format!("{name}.gltf"), &doc);
        let e = match load_scene(p.to_str().unwrap()) {
            Ok(_) => panic!("{name}: loaded"),
            Err(e) => e.to_string(),
        };
        assert!(
            e.contains(&p.display().to_string()),
            "{name}: names the file: {e}"
        );
        for n in &needles {
            assert!(e.contains(n), "{name}: error lacks {n:?}: {e}");
        }
    }
}

/// With an emitter beside them (MIS at its hits weighs the light sample's pmf, which with
/// the BVH leaves the directional lights' share out), the BVH and the power CDF render the
/// same image in expectation on the CPU, and the GPU agrees with the CPU under the BVH.
#[test]
fn with_an_emitter_beside_them_bvh_and_power_agree_and_the_gpu_agrees_with_the_cpu() {
    let dir = tmp_dir("emitter");
    let twin = toml_twin(&dir);
    let mut text = std::fs::read_to_string(&twin).unwrap();
    text.push_str(
        "[[light]]\ntype = \"quad\"\ncorner = [-1.5, 2.0, -0.5]\nedge1 = [1.0, 0.0, 0.0]\n\
         edge2 = [0.0, 0.0, 1.0]\nradiance = [3.0, 3.0, 3.0]\n",
    );
    let path = dir.join("with_quad.toml");
    std::fs::write(&path, text).unwrap();
    let s = load_scene(path.to_str().unwrap()).unwrap();
    let f = s.features();
    assert!(f.emissive_triangles > 0 && f.spot_lights == 1 && f.directional_lights == 1);
    // The quad faces down (cross(edge1, edge2) = −y), onto the floor.
    let mean = |r: &RenderReport| {
        let img = r.film.image();
        img.data
            .iter()
            .map(|p| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64)
            .sum::<f64>()
            / img.data.len() as f64
    };
    let spp = 64;
    let power = render_on(&s, Backend::Cpu, "power", spp);
    let bvh = render_on(&s, Backend::Cpu, "bvh", spp);
    let sigma = common::mean_luminance_stderr(&power).hypot(common::mean_luminance_stderr(&bvh));
    let (mp, mb) = (mean(&power), mean(&bvh));
    eprintln!("power {mp:.6}, bvh {mb:.6}, sigma {sigma:.2e}");
    assert!(mp > 1e-2, "the image is black");
    assert!(
        (mp - mb).abs() <= 4.0 * sigma,
        "power {mp} and bvh {mb} differ by more than 4 sigma ({sigma})"
    );
    let Some(_ctx) = gpu_or_skip!() else { return };
    let gpu = render_on(&s, Backend::Gpu, "bvh", spp);
    gpu_common::compare_renders("emitter, bvh: gpu vs cpu", &bvh, &gpu);
}
