//! The renderer's spawned rays do not find the triangle they leave, also beside a triangle far
//! larger than the hit point's coordinates.
//!
//! Scene: one ground triangle 2e6 across (vertices at 1e6) under a 1×1 quad light at height
//! 3, seen from above; `direct` at 1 spp with one shadow ray per sample. Nothing can occlude
//! the light, so every pixel's one sample carries light: a black pixel is a shadow ray that
//! hit the ground it left. The shadow stage offsets by at least 32 ULPs of the triangle's
//! largest vertex coordinate (`offset_ray_origin_tri`, the scale `geo_normal.w` carries);
//! with the point-scaled offset alone (256 ULPs of |p| ≈ 1) about 15 % of these rays hit the
//! ground again (`rayflow stress`, scene `stress:huge-tiny`, offset method `int-ULP |p|`).

mod gpu_common;

use std::path::PathBuf;
use std::sync::Arc;

use gpu_common::render_on;
use rayflow::config::Variant;
use rayflow::pipeline::gpu::GpuOptions;
use rayflow::render::{render, Budget, RenderOptions, RenderReport};

const SIZE: u32 = 64;

/// Writes the scene (an OBJ with the ground and a TOML naming it) into a fresh folder.
fn huge_ground_scene() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rayflow_self_hit_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("ground.obj"),
        "v -1000000 0 -1000000\nv 0 0 1000000\nv 1000000 0 -1000000\nf 1 2 3\n",
    )
    .unwrap();
    let toml = dir.join("scene.toml");
    std::fs::write(
        &toml,
        r#"name = "huge-ground"
[camera]
eye = [0.0, 2.0, 3.0]
target = [0.0, 0.0, 0.0]
vfov = 40
[film]
width = 64
height = 64
[[mesh]]
file = "ground.obj"
[[light]]
type = "quad"
corner = [-0.5, 3.0, -0.5]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, 0.0, 1.0]
radiance = [10.0, 10.0, 10.0]
"#,
    )
    .unwrap();
    toml
}

fn setup() -> (Arc<rayflow::scenes::Scene>, Variant, RenderOptions) {
    let scene =
        Arc::new(rayflow::scenes::load_scene(huge_ground_scene().to_str().unwrap()).unwrap());
    let variant = Variant::default()
        .with_overrides(&["integrator=direct".to_string(), "shadow.rays=1".to_string()])
        .unwrap();
    let opts = RenderOptions {
        width: SIZE,
        height: SIZE,
        budget: Budget::Spp(1),
        progress: false,
        tile: 16,
        part: None,
    };
    (scene, variant, opts)
}

/// Pixels whose one sample carried no light.
fn black_pixels(r: &RenderReport) -> usize {
    let img = r.film.image();
    img.data
        .iter()
        .filter(|c| c.iter().all(|&v| v <= 0.0))
        .count()
}

#[test]
fn shadow_rays_leave_a_huge_triangle_cpu() {
    let (scene, variant, opts) = setup();
    let r = render(scene, &variant, &opts).unwrap();
    assert_eq!(r.bad_samples, 0);
    let black = black_pixels(&r);
    assert_eq!(
        black,
        0,
        "{black} of {} pixels black: shadow rays hit the ground they left",
        SIZE * SIZE
    );
}

#[test]
fn shadow_rays_leave_a_huge_triangle_gpu() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let (scene, variant, opts) = setup();
    let (r, _) = render_on(ctx, scene, &variant, &opts, &GpuOptions::default()).unwrap();
    assert_eq!(r.backend, "gpu");
    let black = black_pixels(&r);
    assert_eq!(
        black,
        0,
        "{black} of {} pixels black on the GPU: shadow rays hit the ground they left",
        SIZE * SIZE
    );
}
