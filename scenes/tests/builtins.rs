mod common;

use rayflow_scenes::{builtin, builtin_names, load_scene, MaterialKind, SceneFeatures, Vec3};

fn camera_json(rel: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(common::data(rel)).unwrap()).unwrap()
}

fn v3(v: &serde_json::Value) -> Vec3 {
    let a: Vec<f32> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect();
    Vec3::new(a[0], a[1], a[2])
}

fn check_camera(name: &str, json: &str) {
    let s = load_scene(name).unwrap();
    let j = camera_json(json);
    assert_eq!(s.camera.eye, v3(&j["eye"]));
    assert_eq!(s.camera.target, v3(&j["target"]));
    assert_eq!(s.camera.up, v3(&j["up"]));
    assert_eq!(s.camera.vfov_deg, j["vfov_deg"].as_f64().unwrap() as f32);
    assert_eq!(
        (s.width, s.height),
        (
            j["width"].as_u64().unwrap() as u32,
            j["height"].as_u64().unwrap() as u32
        )
    );
    assert_eq!((s.width, s.height), (256, 256));
    assert_eq!(s.camera.aperture, 0.0);
    assert_eq!(s.camera.shutter, [0.0, 0.0]);
    assert!((s.camera.focus_distance - (s.camera.target - s.camera.eye).length()).abs() < 1e-6);
}

#[test]
fn names() {
    assert_eq!(builtin_names(), &["cornell", "cornell-teapot", "furnace"]);
    for n in builtin_names() {
        let s = builtin(n).expect("listed built-in exists").unwrap();
        s.validate().unwrap();
    }
    assert!(builtin("nope").is_none());
    assert!(load_scene("nope").unwrap_err().to_string().contains("nope"));
}

#[test]
fn cornell() {
    let s = load_scene("cornell").unwrap();
    assert_eq!(s.name, "cornell");
    assert_eq!(s.geometry.triangles.len(), 46);
    check_camera("cornell", "cornell/camera.json");
    let light = s.materials.iter().find(|m| m.name == "light").unwrap();
    assert_eq!(light.ke, Vec3::new(17.0, 12.0, 4.0));
    assert_eq!(light.kd, Vec3::splat(0.78));
    let white = s.materials.iter().find(|m| m.name == "white").unwrap();
    assert_eq!(white.kd, Vec3::new(0.725, 0.71, 0.68));
    assert!(s.materials.iter().all(|m| m.kind == MaterialKind::Diffuse));
    assert!(s.objects.iter().all(|o| o.source == "builtin"));
    assert!(s.objects.iter().any(|o| o.name == "tall_block"));
    // The light faces down (front face, counter-clockwise).
    for i in 0..s.geometry.triangles.len() {
        if s.triangle_material(i).is_emissive() {
            let [a, b, c] = s.triangle(i);
            assert!((b - a).cross(c - a).normalize().dot(Vec3::NEG_Y) > 0.999);
        }
    }
    assert_eq!(
        s.features(),
        SceneFeatures {
            triangle_count: 46,
            emissive_triangles: 2,
            point_lights: 0,
            spot_lights: 0,
            directional_lights: 0,
            has_diffuse: true,
            has_glossy: false,
            has_mirror: false,
            has_dielectric: false,
            has_aperture: false,
            has_motion: false,
            instances: 0,
            has_shading_normals: false,
            has_environment: false,
            has_cutouts: false,
        }
    );
}

#[test]
fn cornell_teapot() {
    let s = load_scene("cornell-teapot").unwrap();
    assert_eq!(s.geometry.triangles.len(), 16282);
    check_camera("cornell-teapot", "cornell_teapot/camera.json");
    let f = s.features();
    assert_eq!(f.triangle_count, 16282);
    assert_eq!(f.emissive_triangles, 2);
    assert!(
        f.has_diffuse
            && !f.has_glossy
            && !f.has_mirror
            && !f.has_dielectric
            && !f.has_shading_normals
    );
    assert!(s.objects.iter().any(|o| o.name == "teapot"));
    assert_eq!(load_scene("cornell_teapot").unwrap().geometry, s.geometry);
}

#[test]
fn builtins_equal_the_shared_files() {
    let Some(shared) = common::shared_scenes() else {
        return;
    };
    for (b, folder) in [("cornell", "cornell"), ("cornell-teapot", "cornell_teapot")] {
        let a = load_scene(b).unwrap();
        let f = load_scene(shared.join(folder).to_str().unwrap()).unwrap();
        assert_eq!(a.geometry, f.geometry, "{b}");
        assert_eq!(a.materials, f.materials, "{b}");
        assert_eq!(a.camera, f.camera, "{b}");
        assert_eq!((a.width, a.height), (f.width, f.height));
    }
}

#[test]
fn furnace_features_and_params() {
    let s = load_scene("furnace").unwrap();
    let f = s.features();
    assert!(f.triangle_count >= 2000);
    assert_eq!(f.emissive_triangles, f.triangle_count);
    assert!(f.has_diffuse && !f.has_glossy && !f.has_aperture && !f.has_shading_normals);
    assert_eq!((s.width, s.height), (32, 32));
    assert_eq!(s.camera.vfov_deg, 60.0);
    assert_eq!(s.camera.eye, Vec3::ZERO);
    assert_eq!(s.materials[0].kd, Vec3::splat(0.5));
    assert_eq!(s.materials[0].ke, Vec3::splat(1.0));

    let s = load_scene("furnace:0.25:2.5").unwrap();
    assert_eq!(s.materials.len(), 1);
    assert_eq!(s.materials[0].kd, Vec3::splat(0.25));
    assert_eq!(s.materials[0].ke, Vec3::splat(2.5));
    assert_eq!(s.materials[0].kind, MaterialKind::Diffuse);

    for bad in [
        "furnace:abc:1",
        "furnace:0.5:x",
        "furnace:1.0:1",
        "furnace:0.5:1:3",
        "furnace:-0.1:1",
        "furnace:nan:1",
    ] {
        let e = load_scene(bad).unwrap_err().to_string();
        assert!(e.contains(bad), "{bad}: {e}");
    }
}
