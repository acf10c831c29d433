//! Mip levels from the ray footprint (`texture.mip`): a texture seen fronto-parallel at one
//! texel per pixel reads level 0 (and at two texels per pixel level 1); a checkerboard
//! plane seen at grazing angles, 8 spp, is closer to a 1,024-spp supersampled render of the
//! same renderer (level 0 only, so the pixel integral of the texture itself) with mips than
//! without (a consistency test of the filter: at equal low spp the mips trade aliasing noise
//! for blur); the GPU renders the mip-mapped plane as the CPU does.

mod common;
#[path = "common/gltf_writer.rs"]
mod gltf_writer;
mod gpu_common;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use gltf_writer::GltfWriter;
use rayflow::config::Backend;
use rayflow::kernels::camera::CameraModel;
use rayflow::kernels::texture::{level_of_detail, lod_base};
use rayflow::metrics::rel_mse;
use rayflow::render::{render, RenderReport};
use rayflow::scenes::{load_scene, Scene};
use serde_json::json;

fn tmp_dir(name: &str) -> PathBuf {
    common::fresh_dir("mips", name)
}

/// A quad with an emissive checker texture (`n` × `n` texels, squares of `check` texels) and
/// no reflection: what the camera sees is the texture itself, with no lighting noise.
fn checker_quad(
    dir: &Path,
    corners: [[f32; 3]; 4],
    repeat: f32,
    n: u32,
    check: u32,
    camera: &str,
    (width, height): (u32, u32),
) -> Scene {
    let img = image::RgbImage::from_fn(n, n, |x, y| {
        if (x / check + y / check).is_multiple_of(2) {
            image::Rgb([255, 255, 255])
        } else {
            image::Rgb([90, 90, 90])
        }
    });
    img.save(dir.join("checker.png")).unwrap();
    let mut w = GltfWriter::new();
    let t = w.texture("checker.png", 10497);
    let m = w.material(json!({
        "name": "checker",
        "pbrMetallicRoughness": { "baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 },
        "emissiveFactor": [1.0, 1.0, 1.0],
        "emissiveTexture": { "index": t }
    }));
    let uv = [[0.0, 0.0], [0.0, repeat], [repeat, repeat], [repeat, 0.0]];
    let mesh = w.mesh_uv("quad", &corners, &uv, &[[0, 1, 2], [0, 2, 3]], Some(m));
    w.node(json!({ "mesh": mesh }), true);
    w.write_gltf(dir, "quad");
    let toml = format!(
        "{camera}\n[film]\nwidth = {width}\nheight = {height}\n[[mesh]]\nfile = \"quad.gltf\"\n"
    );
    std::fs::write(dir.join("scene.toml"), toml).unwrap();
    load_scene(dir.join("scene.toml").to_str().unwrap()).expect("scene")
}

fn render_on(scene: &Scene, backend: Backend, spp: u32, mip: bool, seed: u64) -> RenderReport {
    let mip = format!("texture.mip={mip}");
    let seed = format!("seed={seed}");
    let mut v = common::variant(&["integrator=path", "path.max_depth=2", &mip, &seed]);
    v.backend = backend;
    render(
        Arc::new(scene.clone()),
        &v,
        &common::spp_options(scene.width, scene.height, spp),
    )
    .expect("render")
}

/// The level of detail at the image centre's camera ray hit, for the scene's one texture.
fn centre_level(scene: &Scene, distance: f32) -> f32 {
    let cam = CameraModel::new(&scene.camera, scene.width, scene.height);
    let spread = 2.0 * cam.tan_half_y / cam.height as f32;
    // The centre ray runs along the view axis onto the quad (its triangle 0 or 1: both carry
    // the same uv density).
    let base = lod_base(scene, 0, distance, cam.forward, spread);
    level_of_detail(&scene.textures[0], base)
}

#[test]
fn a_fronto_parallel_texture_at_one_texel_per_pixel_reads_level_0() {
    // A 64-texel texture across a quad that fills a 64-pixel-high film exactly: the camera
    // at distance d with vfov 2·atan(1/d) sees a 2 × 2 quad at d.
    let d = 4.0f32;
    let vfov = 2.0 * (1.0f32 / d).atan().to_degrees();
    let corners = [
        [-1.0, 1.0, 0.0],
        [-1.0, -1.0, 0.0],
        [1.0, -1.0, 0.0],
        [1.0, 1.0, 0.0],
    ];
    let camera = format!("[camera]\neye = [0, 0, {d}]\ntarget = [0, 0, 0]\nvfov = {vfov}");
    let one = checker_quad(&tmp_dir("one"), corners, 1.0, 64, 4, &camera, (64, 64));
    assert_eq!(one.textures[0].levels(), 7);
    let lod = centre_level(&one, d);
    eprintln!("one texel per pixel: level of detail {lod:.2e}");
    assert!(lod < 1e-3, "level {lod} at one texel per pixel");
    // The same quad on a 32-pixel film: two texels per pixel, level 1.
    let two = checker_quad(&tmp_dir("two"), corners, 1.0, 64, 4, &camera, (32, 32));
    let lod2 = centre_level(&two, d);
    eprintln!("two texels per pixel: level of detail {lod2:.4}");
    assert!(
        (lod2 - 1.0).abs() < 1e-3,
        "level {lod2} at two texels per pixel"
    );
    // The texture repeated four times each way: four times the texels per pixel, level 2.
    let four = checker_quad(&tmp_dir("four"), corners, 4.0, 64, 4, &camera, (64, 64));
    let lod4 = centre_level(&four, d);
    assert!(
        (lod4 - 2.0).abs() < 1e-3,
        "level {lod4} with the texture repeated 4×4"
    );
}

#[test]
fn mips_bring_a_grazing_checkerboard_closer_to_its_supersampled_image() {
    // A long floor seen at grazing angles towards the horizon, a checker of one-texel squares
    // repeated so that a pixel covers one texel or more everywhere: minified, where level 0
    // aliases. (Squares of eight texels, several pixels across in the foreground, come out
    // the other way round: the isotropic cone over-blurs a footprint that is long only along
    // the view, relMSE 0.280 with mips against 0.021 without.)
    let corners = [
        [-20.0, 0.0, -60.0],
        [-20.0, 0.0, 2.0],
        [20.0, 0.0, 2.0],
        [20.0, 0.0, -60.0],
    ];
    let camera = "[camera]\neye = [0, 0.6, 2]\ntarget = [0, 0.25, -6]\nvfov = 50";
    let scene = checker_quad(&tmp_dir("grazing"), corners, 40.0, 64, 1, camera, (48, 48));
    let reference = render_on(&scene, Backend::Cpu, 1024, false, 11);
    let reference = common::image(&reference);
    let (mut with, mut without) = (0.0, 0.0);
    for seed in [1, 2, 3] {
        let m = rel_mse(
            &common::image(&render_on(&scene, Backend::Cpu, 8, true, seed)),
            &reference,
        );
        let n = rel_mse(
            &common::image(&render_on(&scene, Backend::Cpu, 8, false, seed)),
            &reference,
        );
        eprintln!("seed {seed}, 8 spp: relMSE with mips {m:.3e}, without {n:.3e}");
        with += m / 3.0;
        without += n / 3.0;
    }
    eprintln!("8 spp, mean of 3 seeds: relMSE with mips {with:.3e}, without {without:.3e} (1,024-spp supersampled reference)");
    assert!(
        with < without,
        "mips {with} are no closer than level 0 {without}"
    );
    let Some(_ctx) = gpu_or_skip!() else { return };
    let cpu = render_on(&scene, Backend::Cpu, 8, true, 1);
    let gpu = render_on(&scene, Backend::Gpu, 8, true, 1);
    gpu_common::compare_renders("gpu vs cpu, mip-mapped grazing checker", &cpu, &gpu);
}
