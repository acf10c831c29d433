//! glTF 2.0 scenes, written by the tests themselves (tests/common/gltf_writer.rs): the node
//! hierarchy's transforms, instancing, camera, lights and materials render as the same scene
//! written as TOML does; `.gltf` (external and embedded buffers) and `.glb` load the same;
//! bad files are errors naming the file and what is wrong, through the library and the CLI.

mod common;
#[path = "common/gltf_writer.rs"]
mod gltf_writer;

use common::assert_same_image;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use glam::{Quat, Vec3};
use gltf_writer::{cube, obj_text, write_json, GltfWriter};
use rayflow::render::{render, RenderReport};
use rayflow::scenes::{load_scene, MaterialKind, Scene};
use serde_json::json;

fn tmp_dir(name: &str) -> PathBuf {
    common::fresh_dir("gltf", name)
}

/// The first cube's pose: under a parent translated by (-1, 0, 0).
const A_TRANSLATE: [f32; 3] = [0.0, 0.5, 0.0];
const A_EULER_DEG: [f32; 3] = [10.0, 35.0, -20.0];
const A_SCALE: [f32; 3] = [0.8, 1.0, 0.6];
const PARENT_TRANSLATE: [f32; 3] = [-1.0, 0.0, 0.0];
/// The second cube's pose.
const B_TRANSLATE: [f32; 3] = [1.0, 0.4, 0.3];
const B_EULER_DEG: [f32; 3] = [0.0, 30.0, 0.0];
const B_SCALE: f32 = 0.8;
const CAMERA_EYE: [f32; 3] = [0.0, 1.5, 5.0];
const CAMERA_PITCH_DEG: f32 = -15.0;
const CAMERA_YFOV_DEG: f32 = 45.0;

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

/// A downward-facing emitter at y = 3: corner, edge1, edge2 as a TOML quad light.
const LIGHT_CORNER: [f32; 3] = [-0.5, 3.0, -0.5];
const LIGHT_E1: [f32; 3] = [1.0, 0.0, 0.0];
const LIGHT_E2: [f32; 3] = [0.0, 0.0, 1.0];
const LIGHT_STRENGTH: f32 = 4.0;

fn light_quad() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let (c, e1, e2) = (
        Vec3::from(LIGHT_CORNER),
        Vec3::from(LIGHT_E1),
        Vec3::from(LIGHT_E2),
    );
    (
        [c, c + e1, c + e1 + e2, c + e2]
            .iter()
            .map(|v| v.to_array())
            .collect(),
        vec![[0, 1, 2], [0, 2, 3]],
    )
}

/// The test scene as glTF: a floor, one cube mesh placed by two nodes (one under a
/// translated parent), an emissive quad, a point light and a camera.
fn test_scene() -> GltfWriter {
    let mut w = GltfWriter::new();
    let m_floor = w.material(json!({
        "name": "floor",
        "pbrMetallicRoughness": { "baseColorFactor": [0.7, 0.7, 0.7, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 }
    }));
    let m_cube = w.material(json!({
        "name": "cube",
        "pbrMetallicRoughness": { "baseColorFactor": [0.8, 0.3, 0.2, 1.0], "metallicFactor": 0.5, "roughnessFactor": 0.5 }
    }));
    let m_light = w.material(json!({
        "name": "lamp",
        "pbrMetallicRoughness": { "baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 },
        "emissiveFactor": [1.0, 1.0, 1.0],
        "extensions": { "KHR_materials_emissive_strength": { "emissiveStrength": LIGHT_STRENGTH } }
    }));
    let (fp, ft) = floor();
    let floor_mesh = w.mesh("floor", &fp, None, &ft, Some(m_floor));
    let (cp, ct) = cube();
    let cube_mesh = w.mesh("cube", &cp, None, &ct, Some(m_cube));
    let (lp, lt) = light_quad();
    let light_mesh = w.mesh("lamp", &lp, None, &lt, Some(m_light));
    let cam = w.camera("main", CAMERA_YFOV_DEG.to_radians(), Some(1.0));
    let light = w.light(
        json!({ "type": "point", "color": [1.0, 0.9, 0.8], "intensity": 3.0, "name": "bulb" }),
    );

    w.node(json!({ "name": "floor", "mesh": floor_mesh }), true);
    let child = w.nodes.len() + 1;
    w.node(
        json!({ "name": "group", "translation": PARENT_TRANSLATE, "children": [child] }),
        true,
    );
    w.node(
        json!({ "name": "cubeA", "mesh": cube_mesh, "translation": A_TRANSLATE,
                "rotation": euler(A_EULER_DEG).to_array(), "scale": A_SCALE }),
        false,
    );
    w.node(
        json!({ "name": "cubeB", "mesh": cube_mesh, "translation": B_TRANSLATE,
                "rotation": euler(B_EULER_DEG).to_array(), "scale": [B_SCALE, B_SCALE, B_SCALE] }),
        true,
    );
    w.node(json!({ "name": "lamp", "mesh": light_mesh }), true);
    w.node(
        json!({ "name": "bulb", "translation": [0.0, 2.5, 1.5],
                "extensions": { "KHR_lights_punctual": { "light": light } } }),
        true,
    );
    w.node(
        json!({ "name": "camera", "camera": cam, "translation": CAMERA_EYE,
                "rotation": Quat::from_rotation_x(CAMERA_PITCH_DEG.to_radians()).to_array() }),
        true,
    );
    w
}

/// The same scene in rayflow's TOML, its meshes as OBJ files (same vertices and triangles,
/// same order), the metallic-roughness materials written as the mapping of docs/scenes.md.
fn toml_twin(dir: &Path) -> PathBuf {
    let (fp, ft) = floor();
    std::fs::write(dir.join("floor.obj"), obj_text(&fp, &ft)).unwrap();
    let (cp, ct) = cube();
    std::fs::write(dir.join("cube.obj"), obj_text(&cp, &ct)).unwrap();
    let cam_rot = Quat::from_rotation_x(CAMERA_PITCH_DEG.to_radians());
    let eye = Vec3::from(CAMERA_EYE);
    let target = eye + cam_rot * Vec3::NEG_Z;
    let up = cam_rot * Vec3::Y;
    let a_t = Vec3::from(PARENT_TRANSLATE) + Vec3::from(A_TRANSLATE);
    let v = |v: Vec3| format!("[{:?}, {:?}, {:?}]", v.x, v.y, v.z);
    // glossy: kd = base (1 - m), ks = mix(0.04, base, m), alpha = roughness² = 0.25, ns = 30
    let base = Vec3::new(0.8, 0.3, 0.2);
    let kd = base * 0.5;
    let ks = Vec3::splat(0.04).lerp(base, 0.5);
    let text = format!(
        r#"
[camera]
eye = {eye}
target = {target}
up = {up}
vfov = {CAMERA_YFOV_DEG:?}
[film]
width = 512
height = 512
[[mesh]]
file = "floor.obj"
material = "floor"
[[mesh]]
file = "cube.obj"
name = "cube"
prototype = true
material = "cube"
[[instance]]
mesh = "cube"
translate = {a_t}
rotate = {a_r:?}
scale = {a_s:?}
[[instance]]
mesh = "cube"
translate = {b_t:?}
rotate = {b_r:?}
scale = {B_SCALE:?}
[[light]]
type = "quad"
corner = {LIGHT_CORNER:?}
edge1 = {LIGHT_E1:?}
edge2 = {LIGHT_E2:?}
radiance = {rad:?}
[[light]]
type = "point"
position = [0.0, 2.5, 1.5]
intensity = [3.0, 2.7, 2.4]
[material.floor]
kd = [0.7, 0.7, 0.7]
kind = "diffuse"
[material.cube]
kd = {kd}
ks = {ks}
ns = 30
kind = "glossy"
"#,
        eye = v(eye),
        target = v(target),
        up = v(up),
        a_t = v(a_t),
        a_r = A_EULER_DEG,
        a_s = A_SCALE,
        b_t = B_TRANSLATE,
        b_r = B_EULER_DEG,
        rad = [LIGHT_STRENGTH; 3],
        kd = v(kd),
        ks = v(ks),
    );
    let p = dir.join("twin.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn assert_same_bits(what: &str, a: &RenderReport, b: &RenderReport) {
    let bits = |r: &RenderReport| -> Vec<u32> {
        r.film
            .sum
            .iter()
            .flat_map(|v| v.to_array().map(f32::to_bits))
            .collect()
    };
    assert!(bits(a) == bits(b), "{what}: the films differ");
}

fn render_small(scene: Scene, spp: u32) -> RenderReport {
    let v = common::variant(&["integrator=path", "path.max_depth=4"]);
    render(Arc::new(scene), &v, &common::spp_options(40, 40, spp)).expect("render")
}

#[test]
fn gltf_scene_loads_its_hierarchy_instances_camera_lights_and_materials() {
    let dir = tmp_dir("structure");
    let w = test_scene();
    let s = load_scene(w.write_gltf(&dir, "scene").to_str().unwrap()).expect("load");
    let g = &s.geometry;
    assert_eq!(g.triangles.len(), 2 + 12 + 12 + 2);
    assert_eq!(g.instancing.meshes.len(), 1, "the cube is one mesh");
    assert_eq!(g.instancing.instances.len(), 2, "placed twice");
    let a = &g.instancing.instances[0];
    let want_a = Vec3::from(PARENT_TRANSLATE) + Vec3::from(A_TRANSLATE);
    assert!(a.open.translate.abs_diff_eq(want_a, 1e-6), "{:?}", a.open);
    assert!(a.open.scale.abs_diff_eq(Vec3::from(A_SCALE), 1e-5));
    assert!(a.open.rotate.abs_diff_eq(euler(A_EULER_DEG), 1e-5));
    assert_eq!(s.point_lights.len(), 1);
    assert!(s.point_lights[0]
        .intensity
        .abs_diff_eq(Vec3::new(3.0, 2.7, 2.4), 1e-6));
    assert!((s.camera.vfov_deg - CAMERA_YFOV_DEG).abs() < 1e-4);
    assert!(s.camera.eye.abs_diff_eq(Vec3::from(CAMERA_EYE), 1e-6));
    assert_eq!((s.width, s.height), (512, 512));
    let lamp = s.materials.iter().find(|m| m.name == "lamp").unwrap();
    assert_eq!(lamp.ke, Vec3::splat(LIGHT_STRENGTH));
    let cube = s.materials.iter().find(|m| m.name == "cube").unwrap();
    assert_eq!(cube.kind, MaterialKind::Glossy);
    assert!((cube.alpha - 0.25).abs() < 1e-6);
    assert_eq!(
        s.materials.iter().find(|m| m.name == "floor").unwrap().kind,
        MaterialKind::Diffuse
    );
    assert_eq!(s.features().instances, 2);
    assert!(
        s.warnings.iter().any(|w| w.contains("approximated")),
        "the glossy mapping is reported: {:?}",
        s.warnings
    );
}

#[test]
fn gltf_renders_as_its_toml_twin_and_glb_and_embedded_as_gltf() {
    let dir = tmp_dir("twin");
    let w = test_scene();
    let gltf = load_scene(w.write_gltf(&dir, "scene").to_str().unwrap()).unwrap();
    let twin = load_scene(toml_twin(&dir).to_str().unwrap()).unwrap();
    assert_eq!(gltf.geometry.triangles.len(), twin.geometry.triangles.len());
    assert_eq!(gltf.features(), twin.features(), "same features");
    let spp = 16;
    let r_gltf = render_small(gltf, spp);
    let r_twin = render_small(twin, spp);
    assert_same_image("glTF vs TOML twin", &r_twin, &r_gltf);

    let glb = load_scene(w.write_glb(&dir, "scene").to_str().unwrap()).unwrap();
    let embedded = load_scene(w.write_embedded(&dir, "embedded").to_str().unwrap()).unwrap();
    assert_same_bits("glb vs gltf", &render_small(glb, spp), &r_gltf);
    assert_same_bits("embedded vs gltf", &render_small(embedded, spp), &r_gltf);

    // The glTF as a [[mesh]] of a TOML scene: its camera, lights and instances come along.
    std::fs::write(
        dir.join("wrap.toml"),
        "[film]\nwidth = 512\nheight = 512\n[[mesh]]\nfile = \"scene.gltf\"\ncamera = \"main\"\n",
    )
    .unwrap();
    let wrapped = load_scene(dir.join("wrap.toml").to_str().unwrap()).unwrap();
    assert_eq!(wrapped.geometry.instancing.instances.len(), 2);
    assert_same_bits(
        "TOML [[mesh]] vs gltf",
        &render_small(wrapped, spp),
        &r_gltf,
    );
}

#[test]
fn a_toml_transform_of_a_gltf_mesh_moves_its_instances_too() {
    let dir = tmp_dir("moved");
    test_scene().write_gltf(&dir, "scene");
    std::fs::write(
        dir.join("moved.toml"),
        "[[mesh]]\nfile = \"scene.gltf\"\ntranslate = [0, 2, 0]\nmaterial = \"grey\"\n[material.grey]\nkd = [0.5, 0.5, 0.5]\n",
    )
    .unwrap();
    let plain = load_scene(dir.join("scene.gltf").to_str().unwrap()).unwrap();
    let moved = load_scene(dir.join("moved.toml").to_str().unwrap()).unwrap();
    for (a, b) in plain
        .geometry
        .instancing
        .instances
        .iter()
        .zip(&moved.geometry.instancing.instances)
    {
        assert!(b
            .open
            .translate
            .abs_diff_eq(a.open.translate + Vec3::new(0.0, 2.0, 0.0), 1e-5));
    }
    for t in 0..plain.geometry.triangles.len() {
        let (p, q) = (plain.triangle(t), moved.triangle(t));
        for k in 0..3 {
            assert!(q[k].abs_diff_eq(p[k] + Vec3::new(0.0, 2.0, 0.0), 1e-5));
        }
    }
    // `material = ...` reaches the instanced mesh as well.
    let grey = moved
        .materials
        .iter()
        .position(|m| m.name == "grey")
        .unwrap() as u32;
    assert!(moved.geometry.tri_material.iter().all(|&m| m == grey));
    assert!(moved.geometry.instancing.meshes[0]
        .tri_material
        .iter()
        .all(|&m| m == grey));
}

#[test]
fn a_mesh_placed_with_a_mirroring_transform_is_flattened() {
    let dir = tmp_dir("mirror");
    let mut w = GltfWriter::new();
    let (cp, ct) = cube();
    let m = w.mesh("cube", &cp, None, &ct, None);
    w.node(json!({ "mesh": m, "translation": [-1.0, 0.0, 0.0] }), true);
    w.node(
        json!({ "mesh": m, "scale": [-1.0, 1.0, 1.0], "translation": [1.0, 0.0, 0.0] }),
        true,
    );
    let s = load_scene(w.write_glb(&dir, "mirror").to_str().unwrap()).unwrap();
    assert!(s.geometry.instancing.is_empty(), "a mirror is not a pose");
    assert_eq!(s.geometry.triangles.len(), 24);
    // The mirrored cube keeps its faces outward: winding flipped with the determinant.
    for t in 12..24 {
        let [a, b, c] = s.triangle(t);
        let n = (b - a).cross(c - a);
        let centre = (a + b + c) / 3.0 - Vec3::new(1.0, 0.0, 0.0);
        assert!(n.dot(centre) > 0.0, "triangle {t} faces inward");
    }
}

/// A load of `doc` (written as name.gltf beside the writer's buffer) fails naming the file
/// and every one of `needles`.
fn expect_load_error(path: &Path, needles: &[&str]) {
    let e = match load_scene(path.to_str().unwrap()) {
        Ok(_) => panic!("{} loaded", path.display()),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains(&path.display().to_string()),
        "names the file: {e}"
    );
    for n in needles {
        assert!(e.contains(n), "error lacks {n:?}: {e}");
    }
}

fn small_scene() -> GltfWriter {
    let mut w = GltfWriter::new();
    let (fp, ft) = floor();
    let m = w.mesh("floor", &fp, None, &ft, None);
    w.node(json!({ "mesh": m }), true);
    w
}

#[test]
fn bad_gltf_files_are_errors_naming_the_file_and_what_is_wrong() {
    let dir = tmp_dir("bad");
    let w = small_scene();

    // A missing buffer file.
    let p = w.write_gltf(&dir, "nobuffer");
    std::fs::remove_file(dir.join("nobuffer.bin")).unwrap();
    expect_load_error(&p, &["buffer 0 (nobuffer.bin) cannot be read"]);

    // A buffer shorter than it claims.
    let p = w.write_gltf(&dir, "short");
    std::fs::write(dir.join("short.bin"), &w.bin[..10]).unwrap();
    expect_load_error(&p, &["buffer 0", "holds 10 bytes where byteLength is"]);

    // An accessor past its buffer view.
    let mut doc = w.json(Some("ok.bin"));
    std::fs::write(dir.join("ok.bin"), &w.bin).unwrap();
    doc["accessors"][0]["count"] = json!(1000);
    let p = write_json(&dir, "accessor.gltf", &doc);
    expect_load_error(
        &p,
        &[
            "accessor 0 (POSITION of mesh 'floor' primitive 0)",
            "reads bytes up to",
        ],
    );

    // An index past the vertices.
    let mut v = GltfWriter::new();
    let (fp, _) = floor();
    let m = v.mesh("floor", &fp, None, &[[0, 1, 9]], None);
    v.node(json!({ "mesh": m }), true);
    let p = v.write_glb(&dir, "index");
    expect_load_error(
        &p,
        &[
            "accessor 1 (indices of mesh 'floor' primitive 0)",
            "is 9, out of range (4 vertices)",
        ],
    );

    // A primitive of lines.
    let mut doc = w.json(Some("ok.bin"));
    doc["meshes"][0]["primitives"][0]["mode"] = json!(1);
    let p = write_json(&dir, "lines.gltf", &doc);
    expect_load_error(
        &p,
        &[
            "mesh 'floor' primitive 0 has mode Lines",
            "only triangle lists",
        ],
    );

    // A missing image, and an image that is not one.
    let mut doc = w.json(Some("ok.bin"));
    doc["images"] = json!([{ "uri": "missing.png" }]);
    doc["textures"] = json!([{ "source": 0 }]);
    doc["materials"] = json!([{ "pbrMetallicRoughness": { "baseColorTexture": { "index": 0 } } }]);
    doc["meshes"][0]["primitives"][0]["material"] = json!(0);
    let p = write_json(&dir, "noimage.gltf", &doc);
    expect_load_error(&p, &["image 0 (missing.png) cannot be read"]);
    std::fs::write(dir.join("missing.png"), "this is text, not a picture").unwrap();
    expect_load_error(&p, &["image 0 (missing.png) is not an image"]);

    // Not JSON at all.
    let p = dir.join("garbage.gltf");
    std::fs::write(&p, "{ not json").unwrap();
    expect_load_error(&p, &[]);

    // Positions of the wrong type.
    let mut doc = w.json(Some("ok.bin"));
    doc["accessors"][0]["componentType"] = json!(5123);
    let p = write_json(&dir, "u16pos.gltf", &doc);
    expect_load_error(&p, &["accessor 0 (POSITION", "expected F32 Vec3"]);
}

#[test]
fn unsupported_extensions_are_named_in_warnings() {
    let dir = tmp_dir("warn");
    let mut w = small_scene();
    let spot = w.light(json!({ "type": "spot", "name": "torch", "intensity": 1.0, "spot": {} }));
    w.node(
        json!({ "extensions": { "KHR_lights_punctual": { "light": spot } } }),
        true,
    );
    let mut doc = w.json(Some("w.bin"));
    std::fs::write(dir.join("w.bin"), &w.bin).unwrap();
    doc["extensionsUsed"]
        .as_array_mut()
        .unwrap()
        .push(json!("KHR_materials_sheen"));
    let p = write_json(&dir, "w.gltf", &doc);
    let s = load_scene(p.to_str().unwrap()).unwrap();
    let all = s.warnings.join("\n");
    assert!(all.contains("KHR_materials_sheen"), "{all}");
    // A spot light is a light now (tests/lights.rs), with glTF's default cone.
    assert!(!all.contains("torch"), "{all}");
    assert!(s.point_lights.is_empty());
    assert_eq!(s.spot_lights.len(), 1);
    assert_eq!(s.spot_lights[0].outer_angle, std::f32::consts::FRAC_PI_4);
}

fn rayflow(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rayflow"))
        .args(args)
        .output()
        .expect("run rayflow")
}

#[test]
fn cli_renders_a_glb_and_refuses_a_broken_one() {
    let dir = tmp_dir("cli");
    let p = test_scene().write_glb(&dir, "ok");
    let out = dir.join("ok.png");
    let o = rayflow(&[
        "render",
        p.to_str().unwrap(),
        "--spp",
        "1",
        "--size",
        "16x16",
        "--quiet",
        "-o",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "stderr:\n{err}");
    assert!(out.is_file());
    assert!(
        err.contains("warning:"),
        "the material approximation is reported:\n{err}"
    );

    let mut doc = small_scene().json(None);
    doc["meshes"][0]["primitives"][0]["mode"] = json!(0);
    let bad = gltf_writer::write_glb(&dir, "bad", &doc, &small_scene().bin);
    let o = rayflow(&[
        "render",
        bad.to_str().unwrap(),
        "--spp",
        "1",
        "--size",
        "8x8",
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr:\n{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains(&bad.display().to_string()), "{err}");
    assert!(err.contains("has mode Points"), "{err}");
}
