//! Base-colour textures from glTF (sRGB decoded, bilinear, the sampler's wrap mode): a quad
//! whose texture holds one colour renders as the same quad with that colour, linear, as its
//! factor (CPU, and the GPU against the CPU); a checker texture under repeat renders the same
//! on the GPU as on the CPU; a texture's memory is counted beside the accel's.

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
use serde_json::json;

const SIZE: u32 = 32;

fn tmp_dir(name: &str) -> PathBuf {
    common::fresh_dir("tex", name)
}

/// A floor quad (texture coordinates 0..`repeat`) seen from above, as glTF, inside a TOML
/// scene with a constant environment and the camera.
fn floor_scene(dir: &Path, base: [f32; 3], texture: Option<(&str, u32)>, repeat: f32) -> Scene {
    let mut w = GltfWriter::new();
    let mut pbr = json!({ "baseColorFactor": [base[0], base[1], base[2], 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 });
    if let Some((uri, wrap)) = texture {
        let t = w.texture(uri, wrap);
        pbr["baseColorTexture"] = json!({ "index": t });
    }
    let m = w.material(json!({ "name": "floor", "pbrMetallicRoughness": pbr }));
    let p = [
        [-1.0, 0.0, -1.0],
        [-1.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 0.0, -1.0],
    ];
    let uv = [[0.0, 0.0], [0.0, repeat], [repeat, repeat], [repeat, 0.0]];
    let mesh = w.mesh_uv("floor", &p, &uv, &[[0, 1, 2], [0, 2, 3]], Some(m));
    w.node(json!({ "mesh": mesh }), true);
    w.write_gltf(dir, "floor");
    let toml = format!(
        "[camera]\neye = [0, 3, 0.01]\ntarget = [0, 0, 0]\nvfov = 40\n[film]\nwidth = {SIZE}\nheight = {SIZE}\n\
         [[mesh]]\nfile = \"floor.gltf\"\n[environment]\nradiance = [1, 1, 1]\n"
    );
    std::fs::write(dir.join("scene.toml"), toml).unwrap();
    load_scene(dir.join("scene.toml").to_str().unwrap()).expect("scene")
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

#[test]
fn a_one_colour_texture_renders_as_its_linear_colour() {
    let srgb = [200u8, 120, 40];
    let linear = srgb.map(|c| srgb_to_linear(c as f32 / 255.0));
    let factor = [0.9, 0.8, 0.7];
    let dir = tmp_dir("flat");
    write_png(&dir.join("flat.png"), 4, 4, |_, _| srgb);
    let textured = floor_scene(&dir, factor, Some(("flat.png", 10497)), 1.0);
    assert_eq!(textured.textures.len(), 1);
    assert!(textured.materials.iter().any(|m| m.kd_texture.is_some()));
    let dir2 = tmp_dir("flat-plain");
    let plain = floor_scene(
        &dir2,
        [
            factor[0] * linear[0],
            factor[1] * linear[1],
            factor[2] * linear[2],
        ],
        None,
        1.0,
    );
    let spp = 16;
    let (t, p) = (
        render_on(&textured, Backend::Cpu, spp),
        render_on(&plain, Backend::Cpu, spp),
    );
    let d = max_rel_diff(&t, &p);
    eprintln!("cpu textured vs factor: largest relative pixel difference {d:.2e}");
    assert!(d < 1e-4, "textured and plain differ by {d}");
    let Some(_ctx) = gpu_or_skip!() else { return };
    let g = render_on(&textured, Backend::Gpu, spp);
    gpu_common::compare_renders("gpu vs cpu, one-colour texture", &t, &g);
    let d = max_rel_diff(&t, &g);
    eprintln!("gpu vs cpu textured: largest relative pixel difference {d:.2e}");
}

#[test]
fn a_checker_texture_under_repeat_renders_the_same_on_gpu_and_cpu() {
    let dir = tmp_dir("checker");
    write_png(&dir.join("checker.png"), 8, 8, |x, y| {
        if (x + y) % 2 == 0 {
            [230, 230, 230]
        } else {
            [20, 60, 200]
        }
    });
    let s = floor_scene(&dir, [1.0, 1.0, 1.0], Some(("checker.png", 10497)), 3.0);
    let cpu = render_on(&s, Backend::Cpu, 16);
    // The checker shows: the image is not one colour (a texture lookup that fell back to
    // the factor would be uniform under the constant environment).
    let img = cpu.film.image();
    let lum: Vec<f32> = img.data.iter().map(|p| p[0] + p[1] + p[2]).collect();
    let (lo, hi) = lum
        .iter()
        .fold((f32::MAX, 0.0f32), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(hi > 2.0 * lo, "no checker visible: luminance {lo}..{hi}");
    let Some(_ctx) = gpu_or_skip!() else { return };
    let gpu = render_on(&s, Backend::Gpu, 16);
    gpu_common::compare_renders("gpu vs cpu, checker", &cpu, &gpu);
}

/// The floor quad lit by a point light off to the side: with a normal map (`normal_map`:
/// its PNG), or with `normal` as every vertex's shading normal, or flat.
fn lit_floor(dir: &Path, normal_map: Option<&str>, normal: Option<[f32; 3]>) -> Scene {
    let mut w = GltfWriter::new();
    let mut mat = json!({
        "name": "floor",
        "pbrMetallicRoughness": { "baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 }
    });
    if let Some(uri) = normal_map {
        let t = w.texture(uri, 10497);
        mat["normalTexture"] = json!({ "index": t });
    }
    let m = w.material(mat);
    let p = [
        [-1.0, 0.0, -1.0],
        [-1.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 0.0, -1.0],
    ];
    let uv = [[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]];
    let tris = [[0, 1, 2], [0, 2, 3]];
    let mesh = match normal {
        Some(n) => w.mesh("floor", &p, Some(&[n; 4]), &tris, Some(m)),
        None => w.mesh_uv("floor", &p, &uv, &tris, Some(m)),
    };
    w.node(json!({ "mesh": mesh }), true);
    w.write_gltf(dir, "floor");
    let toml = format!(
        "[camera]\neye = [0, 3, 0.01]\ntarget = [0, 0, 0]\nvfov = 40\n[film]\nwidth = {SIZE}\nheight = {SIZE}\n\
         [[mesh]]\nfile = \"floor.gltf\"\n[[light]]\ntype = \"point\"\nposition = [2, 1.5, 0.5]\nintensity = [6, 6, 6]\n"
    );
    std::fs::write(dir.join("scene.toml"), toml).unwrap();
    load_scene(dir.join("scene.toml").to_str().unwrap()).expect("scene")
}

#[test]
fn a_normal_mapped_plane_renders_as_its_geometric_equivalent() {
    // One tangent-space normal everywhere: tilted towards +u (+x here) and, along -v
    // (the map's +y), towards -z.
    let code = [180u8, 150, 220];
    let local = code.map(|c| c as f32 / 255.0 * 2.0 - 1.0);
    // Tangent +x (increasing u), bitangent -z (decreasing v), normal +y.
    let n = glam::Vec3::new(local[0], local[2], -local[1]).normalize();
    let dir = tmp_dir("normal-map");
    write_png(&dir.join("normal.png"), 4, 4, |_, _| code);
    let mapped = lit_floor(&dir, Some("normal.png"), None);
    assert!(mapped.materials.iter().any(|m| m.normal_texture.is_some()));
    let twin = lit_floor(&tmp_dir("normal-twin"), None, Some(n.to_array()));
    let flat = lit_floor(&tmp_dir("normal-flat"), None, None);
    let spp = 16;
    let (rm, rt, rf) = (
        render_on(&mapped, Backend::Cpu, spp),
        render_on(&twin, Backend::Cpu, spp),
        render_on(&flat, Backend::Cpu, spp),
    );
    let d = max_rel_diff(&rm, &rt);
    let mean = |r: &RenderReport| r.film.image().data.iter().map(|p| p[1] as f64).sum::<f64>();
    eprintln!(
        "normal map vs shading normals: largest relative pixel difference {d:.2e}; sums {:.4} / {:.4}, flat {:.4}",
        mean(&rm),
        mean(&rt),
        mean(&rf)
    );
    assert!(
        d < 1e-4,
        "the normal-mapped plane differs from its twin by {d}"
    );
    assert!(
        (mean(&rm) - mean(&rf)).abs() > 0.05 * mean(&rf),
        "the normal map changes nothing"
    );
    let Some(_ctx) = gpu_or_skip!() else { return };
    let g = render_on(&mapped, Backend::Gpu, spp);
    gpu_common::compare_renders("gpu vs cpu, normal map", &rm, &g);
}

/// The same textured quad as OBJ/MTL (`map_Kd`, its `vt` in OBJ's v-up convention) and as
/// glTF renders the same image; a `map_Kd` file that is missing or not an image is an error
/// naming the OBJ, the material and the file.
#[test]
fn obj_map_kd_renders_as_the_gltf_texture_and_bad_maps_are_named() {
    let dir = tmp_dir("obj");
    // Four distinct texels: any flip or swap of u and v changes the image.
    write_png(&dir.join("quad.png"), 2, 2, |x, y| match (x, y) {
        (0, 0) => [250, 30, 30],
        (1, 0) => [30, 250, 30],
        (0, 1) => [30, 30, 250],
        _ => [250, 250, 30],
    });
    let gltf = floor_scene(&dir, [1.0, 1.0, 1.0], Some(("quad.png", 33071)), 1.0);
    let obj = "mtllib quad.mtl\nusemtl floor\n\
               v -1 0 -1\nv -1 0 1\nv 1 0 1\nv 1 0 -1\n\
               vt 0 1\nvt 0 0\nvt 1 0\nvt 1 1\n\
               f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n";
    std::fs::write(dir.join("quad.obj"), obj).unwrap();
    std::fs::write(
        dir.join("quad.mtl"),
        "newmtl floor\nKd 1 1 1\nmap_Kd quad.png\n",
    )
    .unwrap();
    let toml = format!(
        "[camera]\neye = [0, 3, 0.01]\ntarget = [0, 0, 0]\nvfov = 40\n[film]\nwidth = {SIZE}\nheight = {SIZE}\n\
         [[mesh]]\nfile = \"quad.obj\"\n[environment]\nradiance = [1, 1, 1]\n"
    );
    std::fs::write(dir.join("obj.toml"), toml).unwrap();
    let mut objs = load_scene(dir.join("obj.toml").to_str().unwrap()).expect("scene");
    assert_eq!(objs.textures.len(), 1);
    // OBJ repeats where the glTF sampler clamps: the same at texel centres, not at the
    // quad's border, so clamp here too.
    objs.textures[0].wrap = gltf.textures[0].wrap;
    let (a, b) = (
        render_on(&gltf, Backend::Cpu, 8),
        render_on(&objs, Backend::Cpu, 8),
    );
    let d = max_rel_diff(&a, &b);
    eprintln!("OBJ map_Kd vs glTF baseColorTexture: largest relative pixel difference {d:.2e}");
    assert!(d < 1e-4, "the OBJ and glTF quads differ by {d}");

    std::fs::write(
        dir.join("quad.mtl"),
        "newmtl floor\nKd 1 1 1\nmap_Kd gone.png\n",
    )
    .unwrap();
    let e = load_scene(dir.join("obj.toml").to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("quad.obj") && e.contains("material 'floor'") && e.contains("gone.png"),
        "{e}"
    );
    std::fs::write(dir.join("gone.png"), "not a picture").unwrap();
    let e = load_scene(dir.join("obj.toml").to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("gone.png") && e.contains("is not an image"),
        "{e}"
    );
}

/// A black quad (glTF, `alpha_mode` and base colour alpha `opacity`, `texture` its base
/// texture) facing +z at z = 0 across [-1, 1]², its texture's u along +x and v down.
fn cutout_quad(dir: &Path, alpha_mode: &str, opacity: f32, texture: Option<&str>) {
    let mut w = GltfWriter::new();
    let mut pbr = json!({ "baseColorFactor": [0.0, 0.0, 0.0, opacity], "metallicFactor": 0.0, "roughnessFactor": 1.0 });
    if let Some(uri) = texture {
        let t = w.texture(uri, 33071);
        pbr["baseColorTexture"] = json!({ "index": t });
    }
    let m = w.material(json!({ "name": "leaf", "pbrMetallicRoughness": pbr, "alphaMode": alpha_mode, "doubleSided": true }));
    let p = [
        [-1.0, -1.0, 0.0],
        [1.0, -1.0, 0.0],
        [1.0, 1.0, 0.0],
        [-1.0, 1.0, 0.0],
    ];
    let uv = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
    let mesh = w.mesh_uv("leaf", &p, &uv, &[[0, 1, 2], [0, 2, 3]], Some(m));
    w.node(json!({ "mesh": mesh }), true);
    w.write_gltf(dir, "leaf");
}

/// The quad fills the view exactly (90° at distance 1) before a constant environment of 1.
fn cutout_view(dir: &Path) -> Scene {
    let toml = format!(
        "[camera]\neye = [0, 0, 1]\ntarget = [0, 0, 0]\nvfov = 90\n[film]\nwidth = {SIZE}\nheight = {SIZE}\n\
         [[mesh]]\nfile = \"leaf.gltf\"\n[environment]\nradiance = [1, 1, 1]\n"
    );
    std::fs::write(dir.join("view.toml"), toml).unwrap();
    load_scene(dir.join("view.toml").to_str().unwrap()).expect("scene")
}

/// The mean and its standard error of channel 1 over the whole image, from the odd/even
/// sample sums.
fn mean_and_sigma(r: &RenderReport) -> (f64, f64) {
    let img = r.film.image();
    let (odd, even) = r.film.odd_even_images();
    let n = img.data.len() as f64;
    let mean = img.data.iter().map(|p| p[1] as f64).sum::<f64>() / n;
    let var = odd
        .data
        .iter()
        .zip(&even.data)
        .map(|(o, e)| (o[1] as f64 - e[1] as f64).powi(2) / 4.0)
        .sum::<f64>()
        / (n * n);
    (mean, var.sqrt())
}

#[test]
fn a_masked_quad_lets_through_exactly_its_cut_out_half() {
    let dir = tmp_dir("mask");
    // Alpha 0 on the left texel, 1 on the right: bilinear under clamp is below 0.5 exactly
    // on the left half of the quad.
    let img = image::RgbaImage::from_fn(2, 1, |x, _| {
        image::Rgba([0, 0, 0, if x == 0 { 0 } else { 255 }])
    });
    img.save(dir.join("half.png")).unwrap();
    cutout_quad(&dir, "MASK", 1.0, Some("half.png"));
    let s = cutout_view(&dir);
    assert!(s.features().has_cutouts);
    let r = render_on(&s, Backend::Cpu, 4);
    let img = r.film.image();
    for y in 0..SIZE {
        for x in 0..SIZE {
            let v = img.data[(y * SIZE + x) as usize][1];
            let want = if x < SIZE / 2 { 1.0 } else { 0.0 };
            assert_eq!(v, want, "pixel ({x}, {y})");
        }
    }
    let Some(_ctx) = gpu_or_skip!() else { return };
    let g = render_on(&s, Backend::Gpu, 4);
    assert_eq!(
        g.film.image().data,
        img.data,
        "GPU and CPU cut the same half"
    );
}

#[test]
fn a_blended_quad_lets_through_one_minus_its_opacity_to_camera_and_shadow_rays() {
    let opacity = 0.25;
    // Camera rays: the environment through the quad, 1 - opacity of it on average.
    let dir = tmp_dir("blend");
    cutout_quad(&dir, "BLEND", opacity, None);
    let s = cutout_view(&dir);
    let r = render_on(&s, Backend::Cpu, 16);
    let (mean, sigma) = mean_and_sigma(&r);
    eprintln!(
        "blend, camera rays: mean {mean:.5} (expected {}, sigma {sigma:.2e})",
        1.0 - opacity
    );
    assert!(
        (mean - (1.0 - opacity) as f64).abs() <= 4.5 * sigma,
        "mean {mean}, sigma {sigma}"
    );

    // Shadow rays (and BSDF-sampled ones): a floor lit by a quad light through the quad,
    // laid flat between them, against the same floor without it.
    let lit = |with_quad: bool, name: &str| {
        let d = tmp_dir(name);
        cutout_quad(&d, "BLEND", opacity, None);
        let quad = if with_quad {
            "[[mesh]]\nfile = \"leaf.gltf\"\nrotate = [-90, 0, 0]\nscale = 8\ntranslate = [0, 1, 0]\n"
        } else {
            ""
        };
        let toml = format!(
            "[camera]\neye = [0, 0.5, 0.01]\ntarget = [0, 0, 0]\nvfov = 60\n[film]\nwidth = {SIZE}\nheight = {SIZE}\n\
             [[mesh]]\nshape = \"box\"\nmin = [-4, -0.1, -4]\nmax = [4, 0, 4]\nmaterial = \"floor\"\n{quad}\
             [material.floor]\nkd = [0.8, 0.8, 0.8]\n\
             [[light]]\ntype = \"quad\"\ncorner = [-0.5, 2, -0.5]\nedge1 = [1, 0, 0]\nedge2 = [0, 0, 1]\nradiance = [4, 4, 4]\n"
        );
        std::fs::write(d.join("lit.toml"), toml).unwrap();
        load_scene(d.join("lit.toml").to_str().unwrap()).expect("scene")
    };
    let (shaded, open) = (lit(true, "blend-lit"), lit(false, "blend-open"));
    let (rs, ro) = (
        render_on(&shaded, Backend::Cpu, 64),
        render_on(&open, Backend::Cpu, 64),
    );
    let ((ms, ss), (mo, so)) = (mean_and_sigma(&rs), mean_and_sigma(&ro));
    let want = (1.0 - opacity) as f64 * mo;
    let sigma = (ss * ss + ((1.0 - opacity) as f64 * so).powi(2)).sqrt();
    eprintln!(
        "blend, shadow rays: floor {ms:.5} vs {want:.5} = 0.75 x unshaded (sigma {sigma:.2e})"
    );
    assert!(
        (ms - want).abs() <= 4.5 * sigma,
        "floor {ms} vs {want}, sigma {sigma}"
    );
    let Some(_ctx) = gpu_or_skip!() else { return };
    gpu_common::compare_renders(
        "gpu vs cpu, blended quad",
        &r,
        &render_on(&s, Backend::Gpu, 16),
    );
    gpu_common::compare_renders(
        "gpu vs cpu, blended shadow",
        &rs,
        &render_on(&shaded, Backend::Gpu, 64),
    );
}

/// The glTF cut-out quad of [`cutout_quad`] as OBJ/MTL (`map_d`, or `d`) in [`cutout_view`].
fn obj_cutout_quad(dir: &Path, mtl: &str) -> Scene {
    let obj = "mtllib leaf.mtl\nusemtl leaf\n\
               v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n\
               vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
               f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n";
    std::fs::write(dir.join("leaf.obj"), obj).unwrap();
    std::fs::write(dir.join("leaf.mtl"), mtl).unwrap();
    let toml = format!(
        "[camera]\neye = [0, 0, 1]\ntarget = [0, 0, 0]\nvfov = 90\n[film]\nwidth = {SIZE}\nheight = {SIZE}\n\
         [[mesh]]\nfile = \"leaf.obj\"\n[environment]\nradiance = [1, 1, 1]\n"
    );
    std::fs::write(dir.join("view.toml"), toml).unwrap();
    load_scene(dir.join("view.toml").to_str().unwrap()).expect("scene")
}

/// OBJ's `map_d` cuts out like glTF's `MASK` (a grey mask, black on its left texel: the
/// left half of the quad lets the environment through, exactly), on the CPU and the GPU;
/// `d` below 1 is a stochastic cut-out of that opacity; a `d` out of range or a missing
/// `map_d` is an error naming the file.
#[test]
fn obj_map_d_and_d_cut_out_like_gltf_mask_and_blend() {
    let dir = tmp_dir("obj-map-d");
    write_png(&dir.join("half.png"), 2, 1, |x, _| {
        if x == 0 {
            [0, 0, 0]
        } else {
            [255, 255, 255]
        }
    });
    let mut s = obj_cutout_quad(&dir, "newmtl leaf\nKd 0 0 0\nmap_d half.png\n");
    assert!(s.features().has_cutouts);
    assert_eq!(s.textures.len(), 1, "the mask is the base texture's alpha");
    // OBJ repeats; the glTF quad of the MASK test clamps, which puts the cut exactly at
    // the middle.
    s.textures[0].wrap = [rayflow::scenes::Wrap::Clamp; 2];
    let r = render_on(&s, Backend::Cpu, 4);
    let img = r.film.image();
    for y in 0..SIZE {
        for x in 0..SIZE {
            let v = img.data[(y * SIZE + x) as usize][1];
            let want = if x < SIZE / 2 { 1.0 } else { 0.0 };
            assert_eq!(v, want, "map_d: pixel ({x}, {y})");
        }
    }

    let dir_d = tmp_dir("obj-d");
    let s_d = obj_cutout_quad(&dir_d, "newmtl leaf\nKd 0 0 0\nd 0.25\n");
    let r_d = render_on(&s_d, Backend::Cpu, 16);
    let (mean, sigma) = mean_and_sigma(&r_d);
    eprintln!("OBJ d 0.25: mean {mean:.5} (expected 0.75, sigma {sigma:.2e})");
    assert!(
        (mean - 0.75).abs() <= 4.5 * sigma,
        "mean {mean}, sigma {sigma}"
    );

    std::fs::write(dir_d.join("leaf.mtl"), "newmtl leaf\nKd 0 0 0\nd 1.5\n").unwrap();
    let e = load_scene(dir_d.join("view.toml").to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("leaf.mtl") && e.contains("d 1.5"), "{e}");
    std::fs::write(
        dir_d.join("leaf.mtl"),
        "newmtl leaf\nKd 0 0 0\nmap_d gone.png\n",
    )
    .unwrap();
    let e = load_scene(dir_d.join("view.toml").to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("leaf.obj")
            && e.contains("material 'leaf'")
            && e.contains("map_d")
            && e.contains("gone.png"),
        "{e}"
    );

    let Some(_ctx) = gpu_or_skip!() else { return };
    assert_eq!(
        render_on(&s, Backend::Gpu, 4).film.image().data,
        img.data,
        "GPU and CPU cut the same half"
    );
    gpu_common::compare_renders(
        "gpu vs cpu, OBJ d",
        &r_d,
        &render_on(&s_d, Backend::Gpu, 16),
    );
}
