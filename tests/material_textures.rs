//! glTF's metallic-roughness and emissive textures and `KHR_texture_transform`, each against
//! an untextured or untransformed twin at the same seed (CPU), and the GPU against the CPU:
//! a constant metallic-roughness texture renders as its factors multiplied in, a constant
//! emissive texture as its colour in `emissiveFactor` (light sampling and BSDF hits alike), a
//! transformed base colour and normal map (with a texCoord override to TEXCOORD_1) as the same
//! maps read at coordinates transformed beforehand; every integrator, the cache's included,
//! renders a scene with all of them on the GPU as on the CPU.

mod common;
#[path = "common/gltf_writer.rs"]
mod gltf_writer;
mod gpu_common;

use common::{max_rel_diff, write_png};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use gltf_writer::GltfWriter;
use rayflow::config::Backend;
use rayflow::render::{render, RenderReport};
use rayflow::scenes::{load_scene, srgb_to_linear, Scene};
use serde_json::{json, Value};

const SIZE: u32 = 32;

fn tmp_dir(name: &str) -> PathBuf {
    common::fresh_dir("mtex", name)
}

fn render_on(scene: &Scene, backend: Backend, spp: u32) -> RenderReport {
    let mut v = common::variant(&["integrator=path", "path.max_depth=4"]);
    v.backend = backend;
    render(
        Arc::new(scene.clone()),
        &v,
        &common::spp_options(SIZE, SIZE, spp),
    )
    .expect("render")
}

fn image_sum(r: &RenderReport) -> f64 {
    r.film
        .image()
        .data
        .iter()
        .map(|p| (p[0] + p[1] + p[2]) as f64)
        .sum()
}

const FLOOR: [[f32; 3]; 4] = [
    [-1.0, 0.0, -1.0],
    [-1.0, 0.0, 1.0],
    [1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0],
];
const FLOOR_UV: [[f32; 2]; 4] = [[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]];
const TRIS: [[u32; 3]; 2] = [[0, 1, 2], [0, 2, 3]];

/// A TOML scene around `floor.gltf`: the camera above, a point light to the side, and
/// `extra` (an environment, say).
fn scene_around(dir: &Path, extra: &str) -> Scene {
    let toml = format!(
        "[camera]\neye = [0, 3, 0.01]\ntarget = [0, 0, 0]\nvfov = 40\n[film]\nwidth = {SIZE}\nheight = {SIZE}\n\
         [[mesh]]\nfile = \"floor.gltf\"\n[[light]]\ntype = \"point\"\nposition = [1.5, 2, 0.5]\nintensity = [4, 4, 4]\n{extra}"
    );
    std::fs::write(dir.join("scene.toml"), toml).unwrap();
    load_scene(dir.join("scene.toml").to_str().unwrap()).expect("scene")
}

/// The floor quad with material `pbr` (its `pbrMetallicRoughness`), its metallic-roughness
/// texture `mr_png` where given.
fn glossy_floor(dir: &Path, mut pbr: Value, mr_png: Option<&str>) -> Scene {
    let mut w = GltfWriter::new();
    if let Some(uri) = mr_png {
        let t = w.texture(uri, 10497);
        pbr["metallicRoughnessTexture"] = json!({ "index": t });
    }
    let m = w.material(json!({ "name": "floor", "pbrMetallicRoughness": pbr }));
    let mesh = w.mesh_uv("floor", &FLOOR, &FLOOR_UV, &TRIS, Some(m));
    w.node(json!({ "mesh": mesh }), true);
    w.write_gltf(dir, "floor");
    scene_around(dir, "[environment]\nradiance = [0.5, 0.5, 0.5]\n")
}

#[test]
fn a_constant_metallic_roughness_texture_renders_as_its_factors() {
    // G = roughness, B = metallic (R unused), linear.
    let code = [90u8, 51, 153];
    let (metallic_f, roughness_f) = (0.8f32, 0.9f32);
    let metallic = metallic_f * (code[2] as f32 / 255.0);
    let roughness = roughness_f * (code[1] as f32 / 255.0);
    let base = [0.8, 0.5, 0.3, 1.0];
    let dir = tmp_dir("mr");
    write_png(&dir.join("mr.png"), 4, 4, |_, _| code);
    let textured = glossy_floor(
        &dir,
        json!({ "baseColorFactor": base, "metallicFactor": metallic_f, "roughnessFactor": roughness_f }),
        Some("mr.png"),
    );
    assert!(textured.materials.iter().any(|m| m.metal_rough.is_some()));
    assert!(
        !textured
            .warnings
            .iter()
            .any(|w| w.contains("metallicRoughnessTexture")),
        "{:?}",
        textured.warnings
    );
    let twin = glossy_floor(
        &tmp_dir("mr-twin"),
        json!({ "baseColorFactor": base, "metallicFactor": metallic, "roughnessFactor": roughness }),
        None,
    );
    let factors_only = glossy_floor(
        &tmp_dir("mr-factors"),
        json!({ "baseColorFactor": base, "metallicFactor": metallic_f, "roughnessFactor": roughness_f }),
        None,
    );
    let spp = 16;
    let (t, p, f) = (
        render_on(&textured, Backend::Cpu, spp),
        render_on(&twin, Backend::Cpu, spp),
        render_on(&factors_only, Backend::Cpu, spp),
    );
    let d = max_rel_diff(&t, &p);
    eprintln!(
        "cpu metallic-roughness texture vs its factors: largest relative pixel difference {d:.2e}; sums {:.4} / {:.4}, the factors alone {:.4}",
        image_sum(&t),
        image_sum(&p),
        image_sum(&f)
    );
    assert!(d < 1e-3, "textured and factors differ by {d}");
    assert!(
        (image_sum(&t) - image_sum(&f)).abs() > 0.02 * image_sum(&f),
        "the texture changes nothing"
    );
    let Some(_ctx) = gpu_or_skip!() else { return };
    let g = render_on(&textured, Backend::Gpu, spp);
    gpu_common::compare_renders("gpu vs cpu, constant metallic-roughness", &t, &g);
    // A varying texture: metal and rough dielectric in a checker.
    let dir = tmp_dir("mr-checker");
    write_png(&dir.join("mr.png"), 4, 4, |x, y| {
        if (x + y).is_multiple_of(2) {
            [0, 40, 255]
        } else {
            [0, 255, 0]
        }
    });
    let checker = glossy_floor(
        &dir,
        json!({ "baseColorFactor": base, "metallicFactor": 1.0, "roughnessFactor": 1.0 }),
        Some("mr.png"),
    );
    let (c, g) = (
        render_on(&checker, Backend::Cpu, spp),
        render_on(&checker, Backend::Gpu, spp),
    );
    gpu_common::compare_renders("gpu vs cpu, metallic-roughness checker", &c, &g);
}

/// A diffuse floor under an emissive quad facing down, its emission `emissive_factor` times
/// the texture `emissive_png` where given; both in view.
fn lit_by_emitter(dir: &Path, emissive_factor: [f32; 3], emissive_png: Option<&str>) -> Scene {
    let mut w = GltfWriter::new();
    let floor = w.material(json!({
        "name": "floor",
        "pbrMetallicRoughness": { "baseColorFactor": [0.7, 0.7, 0.7, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 }
    }));
    let mut light = json!({
        "name": "light",
        "pbrMetallicRoughness": { "baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 },
        "emissiveFactor": emissive_factor
    });
    if let Some(uri) = emissive_png {
        let t = w.texture(uri, 10497);
        light["emissiveTexture"] = json!({ "index": t });
    }
    let light = w.material(light);
    let fm = w.mesh_uv("floor", &FLOOR, &FLOOR_UV, &TRIS, Some(floor));
    // A quad at y = 1 facing down (its triangles counter-clockwise seen from below), off to
    // one side so the camera sees its front at an angle.
    let q = [
        [0.2, 1.0, -0.4],
        [0.8, 1.0, -0.4],
        [0.8, 1.0, 0.4],
        [0.2, 1.0, 0.4],
    ];
    let lm = w.mesh_uv("light", &q, &FLOOR_UV, &TRIS, Some(light));
    w.node(json!({ "mesh": fm }), true);
    w.node(json!({ "mesh": lm }), true);
    w.write_gltf(dir, "floor");
    let toml = format!(
        "[camera]\neye = [-1.2, 0.4, 1.6]\ntarget = [0.2, 0.4, 0]\nvfov = 60\n[film]\nwidth = {SIZE}\nheight = {SIZE}\n\
         [[mesh]]\nfile = \"floor.gltf\"\n"
    );
    std::fs::write(dir.join("scene.toml"), toml).unwrap();
    load_scene(dir.join("scene.toml").to_str().unwrap()).expect("scene")
}

#[test]
fn a_constant_emissive_texture_renders_as_its_colour_in_the_factor() {
    let srgb = [200u8, 120, 40];
    let linear = srgb.map(|c| srgb_to_linear(c as f32 / 255.0));
    let factor = [3.0, 2.0, 4.0];
    let dir = tmp_dir("emissive");
    write_png(&dir.join("glow.png"), 4, 4, |_, _| srgb);
    let textured = lit_by_emitter(&dir, factor, Some("glow.png"));
    assert!(textured
        .materials
        .iter()
        .any(|m| m.emissive_texture.is_some()));
    let product = [0, 1, 2].map(|c| factor[c] * linear[c]);
    let twin = lit_by_emitter(&tmp_dir("emissive-twin"), product, None);
    let spp = 16;
    let (t, p) = (
        render_on(&textured, Backend::Cpu, spp),
        render_on(&twin, Backend::Cpu, spp),
    );
    let d = max_rel_diff(&t, &p);
    eprintln!(
        "cpu emissive texture vs factor: largest relative pixel difference {d:.2e}; sums {:.4} / {:.4}",
        image_sum(&t),
        image_sum(&p)
    );
    assert!(image_sum(&t) > 0.0);
    assert!(d < 1e-4, "textured and plain emitters differ by {d}");
    let Some(_ctx) = gpu_or_skip!() else { return };
    let g = render_on(&textured, Backend::Gpu, spp);
    gpu_common::compare_renders("gpu vs cpu, constant emissive texture", &t, &g);
}

/// `KHR_texture_transform` as the test uses it: offset, rotation and scale, read at
/// TEXCOORD_1.
const OFFSET: [f32; 2] = [0.25, 0.1];
const ROTATION: f32 = 0.3;
const SCALE: [f32; 2] = [2.0, 1.5];

fn transformed(uv: [f32; 2]) -> [f32; 2] {
    let (s, c) = ROTATION.sin_cos();
    let (x, y) = (uv[0] * SCALE[0], uv[1] * SCALE[1]);
    [c * x + s * y + OFFSET[0], -s * x + c * y + OFFSET[1]]
}

/// The floor with a base colour texture and a normal map, lit by the point light: with
/// `transform`, both read through the transform at TEXCOORD_1 (TEXCOORD_0 all zero);
/// without, at TEXCOORD_0 = `uvs`.
fn mapped_floor(dir: &Path, transform: bool, uvs: [[f32; 2]; 4]) -> Scene {
    write_png(&dir.join("colour.png"), 4, 4, |x, y| {
        [
            (40 + 60 * x) as u8,
            (30 + 50 * y) as u8,
            ((x * 7 + y * 3) % 4 * 60) as u8,
        ]
    });
    write_png(&dir.join("normal.png"), 4, 4, |_, _| [180, 150, 220]);
    let mut w = GltfWriter::new();
    let colour = w.texture("colour.png", 10497);
    let normal = w.texture("normal.png", 10497);
    let (mut base_info, mut normal_info) = (json!({ "index": colour }), json!({ "index": normal }));
    if transform {
        w.use_extension("KHR_texture_transform");
        let ext = json!({ "KHR_texture_transform": {
            "offset": OFFSET, "rotation": ROTATION, "scale": SCALE, "texCoord": 1
        }});
        base_info["extensions"] = ext.clone();
        normal_info["extensions"] = ext;
    }
    let m = w.material(json!({
        "name": "floor",
        "pbrMetallicRoughness": {
            "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0,
            "baseColorTexture": base_info
        },
        "normalTexture": normal_info
    }));
    let mesh = if transform {
        let mesh = w.mesh_uv("floor", &FLOOR, &[[0.0, 0.0]; 4], &TRIS, Some(m));
        w.add_uv_set(mesh, 1, &FLOOR_UV);
        mesh
    } else {
        w.mesh_uv("floor", &FLOOR, &uvs, &TRIS, Some(m))
    };
    w.node(json!({ "mesh": mesh }), true);
    w.write_gltf(dir, "floor");
    scene_around(dir, "")
}

#[test]
fn a_transformed_texture_renders_as_the_texture_at_transformed_coordinates() {
    let t = mapped_floor(&tmp_dir("transform"), true, FLOOR_UV);
    assert!(
        !t.warnings
            .iter()
            .any(|w| w.contains("KHR_texture_transform")),
        "{:?}",
        t.warnings
    );
    let p = mapped_floor(&tmp_dir("transform-twin"), false, FLOOR_UV.map(transformed));
    let spp = 16;
    let (rt, rp) = (
        render_on(&t, Backend::Cpu, spp),
        render_on(&p, Backend::Cpu, spp),
    );
    let d = max_rel_diff(&rt, &rp);
    // The maps read at the untransformed coordinates: the transform must show.
    let u = mapped_floor(&tmp_dir("transform-none"), false, FLOOR_UV);
    let ru = render_on(&u, Backend::Cpu, spp);
    eprintln!(
        "cpu transformed vs pre-transformed coordinates: largest relative pixel difference {d:.2e}; sums {:.4} / {:.4}",
        image_sum(&rt),
        image_sum(&rp)
    );
    assert!(d < 1e-3, "transformed and pre-transformed differ by {d}");
    let du = max_rel_diff(&rt, &ru);
    assert!(du > 0.1, "the transform changes nothing ({du})");
    let Some(_ctx) = gpu_or_skip!() else { return };
    let g = render_on(&t, Backend::Gpu, spp);
    gpu_common::compare_renders("gpu vs cpu, KHR_texture_transform", &rt, &g);
}

#[test]
fn a_malformed_texture_transform_is_an_error_naming_it() {
    let dir = tmp_dir("transform-bad");
    write_png(&dir.join("normal.png"), 2, 2, |_, _| [128, 128, 255]);
    let mut w = GltfWriter::new();
    let normal = w.texture("normal.png", 10497);
    w.use_extension("KHR_texture_transform");
    let m = w.material(json!({
        "name": "floor",
        "normalTexture": { "index": normal, "extensions": { "KHR_texture_transform": { "scale": [1.0, "two"] } } }
    }));
    let mesh = w.mesh_uv("floor", &FLOOR, &FLOOR_UV, &TRIS, Some(m));
    w.node(json!({ "mesh": mesh }), true);
    let path = w.write_gltf(&dir, "floor");
    let err = load_scene(path.to_str().unwrap()).expect_err("a malformed transform loads");
    let msg = err.to_string();
    assert!(
        msg.contains("floor.gltf") && msg.contains("normalTexture") && msg.contains("scale"),
        "{msg}"
    );
}

/// Pixels whose values differ by more than float rounding (relative 1e-4 of the larger, plus
/// 1e-6 absolute), as tests/gpu_matrix.rs counts them.
fn pixels_beyond_rounding(a: &RenderReport, b: &RenderReport) -> usize {
    let (ia, ib) = (a.film.image(), b.film.image());
    ia.data
        .iter()
        .zip(&ib.data)
        .filter(|(p, q)| {
            p.iter()
                .zip(q.iter())
                .any(|(x, y)| (x - y).abs() > 1e-4 * x.abs().max(y.abs()) + 1e-6)
        })
        .count()
}

/// Every integrator reads every kind of texture on the GPU as on the CPU (the cache's lookup
/// takes the textured albedo, its gathers see the textured emitter): a floor with a base
/// colour, a metallic-roughness and a transformed texture under a checker emitter, a grey
/// wall behind.
#[test]
fn every_integrator_reads_the_textures_on_the_gpu_as_on_the_cpu() {
    let dir = tmp_dir("integrators");
    write_png(&dir.join("glow.png"), 4, 4, |x, y| {
        [(60 * x + 40) as u8, (60 * y + 40) as u8, 200]
    });
    write_png(&dir.join("colour.png"), 4, 4, |x, y| {
        [(40 + 60 * x) as u8, 180, (30 + 50 * y) as u8]
    });
    write_png(&dir.join("mr.png"), 4, 4, |x, _| {
        [0, 100 + 40 * x as u8, 120]
    });
    let mut w = GltfWriter::new();
    w.use_extension("KHR_texture_transform");
    let (colour, mr, glow) = (
        w.texture("colour.png", 10497),
        w.texture("mr.png", 10497),
        w.texture("glow.png", 10497),
    );
    let floor = w.material(json!({
        "name": "floor",
        "pbrMetallicRoughness": {
            "baseColorFactor": [0.9, 0.9, 0.9, 1.0], "metallicFactor": 0.5, "roughnessFactor": 1.0,
            "baseColorTexture": { "index": colour, "extensions": { "KHR_texture_transform": { "scale": [3.0, 2.0], "rotation": 0.4 } } },
            "metallicRoughnessTexture": { "index": mr }
        }
    }));
    let light = w.material(json!({
        "name": "light",
        "pbrMetallicRoughness": { "baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 },
        "emissiveFactor": [3.0, 3.0, 3.0],
        "emissiveTexture": { "index": glow }
    }));
    let fm = w.mesh_uv("floor", &FLOOR, &FLOOR_UV, &TRIS, Some(floor));
    let q = [
        [0.2, 1.0, -0.4],
        [0.8, 1.0, -0.4],
        [0.8, 1.0, 0.4],
        [0.2, 1.0, 0.4],
    ];
    let lm = w.mesh_uv("light", &q, &FLOOR_UV, &TRIS, Some(light));
    // A grey wall behind, so that the floor has indirect light for the cache to hold.
    let wall = w.material(json!({
        "name": "wall",
        "pbrMetallicRoughness": { "baseColorFactor": [0.7, 0.7, 0.7, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 }
    }));
    let back = [
        [-1.0, 0.0, -1.0],
        [1.0, 0.0, -1.0],
        [1.0, 1.5, -1.0],
        [-1.0, 1.5, -1.0],
    ];
    let wm = w.mesh_uv("wall", &back, &FLOOR_UV, &TRIS, Some(wall));
    w.node(json!({ "mesh": fm }), true);
    w.node(json!({ "mesh": lm }), true);
    w.node(json!({ "mesh": wm }), true);
    w.write_gltf(&dir, "floor");
    let toml = format!(
        "[camera]\neye = [-1.2, 0.6, 1.6]\ntarget = [0.2, 0.2, 0]\nvfov = 60\n[film]\nwidth = {SIZE}\nheight = {SIZE}\n\
         [[mesh]]\nfile = \"floor.gltf\"\n"
    );
    std::fs::write(dir.join("scene.toml"), toml).unwrap();
    let scene = load_scene(dir.join("scene.toml").to_str().unwrap()).expect("scene");
    let Some(_ctx) = gpu_or_skip!() else { return };
    for integrator in ["path", "direct", "direct+cache", "hybrid"] {
        let on = |backend: Backend| {
            let sets = [
                format!("integrator=\"{integrator}\""),
                "cache.sectors_theta=4".into(),
                "cache.sectors_phi=12".into(),
                "seed=5".into(),
            ];
            let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
            let mut v = common::variant(&sets);
            v.backend = backend;
            render(
                Arc::new(scene.clone()),
                &v,
                &common::spp_options(SIZE, SIZE, 8),
            )
            .unwrap_or_else(|e| panic!("{integrator} on {backend:?}: {e:#}"))
        };
        let (cpu, gpu) = (on(Backend::Cpu), on(Backend::Gpu));
        let apart = pixels_beyond_rounding(&cpu, &gpu);
        let pixels = (SIZE * SIZE) as usize;
        eprintln!(
            "{integrator}: {apart} of {pixels} pixels beyond float rounding; sums cpu {:.4} gpu {:.4}",
            image_sum(&cpu),
            image_sum(&gpu)
        );
        assert!(image_sum(&cpu) > 0.0, "{integrator}: a black image");
        assert!(
            apart <= pixels / 50,
            "{integrator}: {apart} pixels beyond float rounding of the CPU's"
        );
    }
}

/// Light selection weighs a textured emitter's triangles by the texture's mean over each: an
/// emitter of 8 × 8 cells whose texture is black over its two left columns of cells gives
/// those cells no light, so it renders as the same emitter without them (the same lights,
/// the same samples), which it would not if every cell took the texture's overall mean.
#[test]
fn light_selection_weighs_each_emitter_triangle_by_its_texture() {
    let emitter = |dir: &Path, cells: std::ops::Range<u32>| -> Scene {
        // Texels 0..6 of 16 black: u below 0.25 reads black alone (bilinear), cells 0 and 1.
        write_png(&dir.join("half.png"), 16, 16, |x, _| {
            if x < 6 {
                [0, 0, 0]
            } else {
                [255, 220, 180]
            }
        });
        let mut w = GltfWriter::new();
        let floor = w.material(json!({
            "name": "floor",
            "pbrMetallicRoughness": { "baseColorFactor": [0.7, 0.7, 0.7, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 }
        }));
        let t = w.texture("half.png", 33071);
        let light = w.material(json!({
            "name": "light",
            "pbrMetallicRoughness": { "baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 },
            "emissiveFactor": [2.0, 2.0, 2.0],
            "emissiveTexture": { "index": t }
        }));
        // Cells over x in [-0.5, 0.5], z in [-0.5, 0.5] at y = 1, facing down, u along x.
        let (mut p, mut uv, mut tris) = (Vec::new(), Vec::new(), Vec::new());
        for j in 0..8u32 {
            for i in cells.clone() {
                let k = p.len() as u32;
                for (di, dj) in [(0, 0), (1, 0), (1, 1), (0, 1)] {
                    let (x, z) = ((i + di) as f32 / 8.0, (j + dj) as f32 / 8.0);
                    p.push([x - 0.5, 1.0, z - 0.5]);
                    uv.push([x, z]);
                }
                tris.push([k, k + 1, k + 2]);
                tris.push([k, k + 2, k + 3]);
            }
        }
        let fm = w.mesh_uv("floor", &FLOOR, &FLOOR_UV, &TRIS, Some(floor));
        let lm = w.mesh_uv("light", &p, &uv, &tris, Some(light));
        w.node(json!({ "mesh": fm }), true);
        w.node(json!({ "mesh": lm }), true);
        w.write_gltf(dir, "floor");
        let toml = format!(
            "[camera]\neye = [0, 0.5, 2.5]\ntarget = [0, 0.3, 0]\nvfov = 50\n[film]\nwidth = {SIZE}\nheight = {SIZE}\n\
             [[mesh]]\nfile = \"floor.gltf\"\n"
        );
        std::fs::write(dir.join("scene.toml"), toml).unwrap();
        load_scene(dir.join("scene.toml").to_str().unwrap()).expect("scene")
    };
    let whole = emitter(&tmp_dir("proxy"), 0..8);
    let lit = emitter(&tmp_dir("proxy-lit"), 2..8);
    let lights = |s: &Scene| rayflow::kernels::lights::LightSampler::new(s).len();
    eprintln!(
        "lights: {} of 128 emitter triangles, {} of 96 without the black cells",
        lights(&whole),
        lights(&lit)
    );
    assert_eq!(lights(&whole), 96, "the black cells are no lights");
    assert_eq!(lights(&lit), 96);
    // Level 0 only: a camera ray's mip level would blend the lit texels into the black cells
    // it sees directly.
    let level0 = |s: &Scene| {
        let v = common::variant(&["integrator=path", "path.max_depth=4", "texture.mip=false"]);
        render(
            Arc::new(s.clone()),
            &v,
            &common::spp_options(SIZE, SIZE, 16),
        )
        .expect("render")
    };
    let (a, b) = (level0(&whole), level0(&lit));
    let d = max_rel_diff(&a, &b);
    eprintln!(
        "whole emitter vs its lit cells: largest relative pixel difference {d:.2e}; sums {:.4} / {:.4}",
        image_sum(&a),
        image_sum(&b)
    );
    assert!(image_sum(&a) > 0.0);
    assert!(d < 1e-4, "the emitter and its lit cells differ by {d}");
}

/// An OBJ emitter's `map_Ke` renders as the glTF `emissiveTexture` of the same quad (its
/// `vt` in OBJ's v-up convention turned over), and a `map_Ke` that is missing is an error
/// naming the OBJ, the material and the file.
#[test]
fn obj_map_ke_renders_as_the_gltf_emissive_texture_and_a_missing_map_is_named() {
    let dir = tmp_dir("map-ke");
    // Four distinct texels: any flip or swap of u and v changes the image.
    write_png(&dir.join("glow.png"), 2, 2, |x, y| match (x, y) {
        (0, 0) => [250, 30, 30],
        (1, 0) => [30, 250, 30],
        (0, 1) => [30, 30, 250],
        _ => [250, 250, 30],
    });
    // The glTF quad: z = 0 across [-1, 1]², facing +z, u along +x, v down.
    let mut w = GltfWriter::new();
    let t = w.texture("glow.png", 10497);
    let m = w.material(json!({
        "name": "glow",
        "pbrMetallicRoughness": { "baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 },
        "emissiveFactor": [2.0, 2.0, 2.0],
        "emissiveTexture": { "index": t }
    }));
    let p = [
        [-1.0, 1.0, 0.0],
        [-1.0, -1.0, 0.0],
        [1.0, -1.0, 0.0],
        [1.0, 1.0, 0.0],
    ];
    let uv = [[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]];
    let mesh = w.mesh_uv("glow", &p, &uv, &TRIS, Some(m));
    w.node(json!({ "mesh": mesh }), true);
    w.write_gltf(&dir, "glow");
    // The OBJ quad: the same vertices, vt = (u, 1 − v).
    let obj = "mtllib glow.mtl\nusemtl glow\n\
               v -1 1 0\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\n\
               vt 0 1\nvt 0 0\nvt 1 0\nvt 1 1\n\
               f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n";
    std::fs::write(dir.join("glow.obj"), obj).unwrap();
    std::fs::write(
        dir.join("glow.mtl"),
        "newmtl glow\nKd 0 0 0\nKe 2 2 2\nmap_Ke glow.png\n",
    )
    .unwrap();
    let scene = |file: &str| {
        let toml = format!(
            "[camera]\neye = [0.3, -0.2, 3]\ntarget = [0, 0, 0]\nvfov = 45\n[film]\nwidth = {SIZE}\nheight = {SIZE}\n\
             [[mesh]]\nfile = \"{file}\"\n"
        );
        let name = format!("{file}.toml");
        std::fs::write(dir.join(&name), toml).unwrap();
        load_scene(dir.join(&name).to_str().unwrap())
    };
    let gltf = scene("glow.gltf").expect("glTF scene");
    let objs = scene("glow.obj").expect("OBJ scene");
    assert!(objs.materials.iter().any(|m| m.emissive_texture.is_some()));
    let (a, b) = (
        render_on(&gltf, Backend::Cpu, 8),
        render_on(&objs, Backend::Cpu, 8),
    );
    let d = max_rel_diff(&a, &b);
    eprintln!("OBJ map_Ke vs glTF emissiveTexture: largest relative pixel difference {d:.2e}");
    assert!(image_sum(&a) > 0.0);
    assert!(d < 1e-4, "the OBJ and glTF emitters differ by {d}");
    std::fs::write(
        dir.join("glow.mtl"),
        "newmtl glow\nKd 0 0 0\nKe 2 2 2\nmap_Ke gone.png\n",
    )
    .unwrap();
    let e = scene("glow.obj").unwrap_err().to_string();
    assert!(
        e.contains("glow.obj")
            && e.contains("material 'glow'")
            && e.contains("map_Ke")
            && e.contains("gone.png"),
        "{e}"
    );
}
