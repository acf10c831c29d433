//! TOML scene files: a Cornell box with a glossy sphere, a quad light, a point light and a
//! material override, loaded and checked field by field.
mod common;

use rayflow_scenes::{load_obj, load_scene, MaterialKind, Vec3};

const SCENE: &str = r#"
name = "cornell_sphere"

[camera]
eye = [278, 273, -800]
target = [278, 273, -799]
up = [0, 1, 0]
vfov = 39.3
aperture = 2.5

[film]
width = 64
height = 48

[[mesh]]
file = "box/scene.obj"

[[mesh]]
shape = "sphere"
center = [370, 100, 170]
radius = 100
segments = 32
rings = 16
material = "glossy_red"

[[mesh]]
shape = "box"
min = [0, 0, 0]
max = [1, 2, 3]
translate = [10, 20, 30]
scale = [2, 1, -1]

[material.glossy_red]
kd = [0.6, 0.1, 0.1]
ks = [0.3, 0.3, 0.3]
ns = 200

[material.white]
kd = [0.5, 0.5, 0.5]

[[light]]
type = "point"
position = [0, 5, 0]
intensity = [10, 10, 10]

[[light]]
type = "quad"
corner = [213, 548.7, 227]
edge1 = [130, 0, 0]
edge2 = [0, 0, 105]
radiance = [17, 12, 4]
"#;

fn setup() -> (common::TempDir, std::path::PathBuf) {
    let dir = common::temp_dir("toml");
    std::fs::create_dir_all(dir.join("box")).unwrap();
    common::write(
        &dir,
        "box/scene.obj",
        include_str!("../data/cornell/scene.obj"),
    );
    common::write(
        &dir,
        "box/scene.mtl",
        include_str!("../data/cornell/scene.mtl"),
    );
    let p = common::write(&dir, "scene.toml", SCENE);
    (dir, p)
}

#[test]
fn sphere_quad_light_and_override() {
    let (_dir, p) = setup();
    let s = load_scene(p.to_str().unwrap()).unwrap();
    let sphere_tris = 2 * 32 * 15;
    assert_eq!(s.name, "cornell_sphere");
    assert_eq!(s.geometry.triangles.len(), 46 + sphere_tris + 12 + 2);
    assert_eq!((s.width, s.height), (64, 48));
    let c = &s.camera;
    assert_eq!(
        (c.eye, c.target, c.up, c.vfov_deg, c.aperture),
        (
            Vec3::new(278.0, 273.0, -800.0),
            Vec3::new(278.0, 273.0, -799.0),
            Vec3::Y,
            39.3,
            2.5
        )
    );
    assert_eq!(c.focus_distance, 1.0);
    assert_eq!(c.shutter, [0.0, 0.0]);
    assert_eq!(s.point_lights.len(), 1);
    assert_eq!(
        (s.point_lights[0].position, s.point_lights[0].intensity),
        (Vec3::new(0.0, 5.0, 0.0), Vec3::splat(10.0))
    );

    // The override replaced kd of the MTL's white and kept it diffuse.
    let white: Vec<_> = s.materials.iter().filter(|m| m.name == "white").collect();
    assert_eq!(white.len(), 1);
    assert_eq!(
        (white[0].kd, white[0].kind),
        (Vec3::splat(0.5), MaterialKind::Diffuse)
    );
    // The sphere's triangles use glossy_red.
    let sphere_obj = s.objects.iter().position(|o| o.name == "sphere1").unwrap() as u32;
    let mut n_sphere = 0;
    for i in 0..s.geometry.triangles.len() {
        if s.geometry.tri_object[i] == sphere_obj {
            n_sphere += 1;
            let m = s.triangle_material(i);
            assert_eq!(
                (m.name.as_str(), m.kind, m.kd, m.ks, m.ns),
                (
                    "glossy_red",
                    MaterialKind::Glossy,
                    Vec3::new(0.6, 0.1, 0.1),
                    Vec3::splat(0.3),
                    200.0
                )
            );
            assert!((m.alpha - (2.0f32 / 202.0).sqrt()).abs() < 1e-7);
            // Smooth normals: radial and outward.
            for &v in &s.geometry.triangles[i] {
                let p = s.geometry.positions[v as usize];
                let n = s.geometry.normals[v as usize];
                assert!((n - (p - Vec3::new(370.0, 100.0, 170.0)).normalize()).length() < 1e-4);
            }
        }
    }
    assert_eq!(n_sphere, sphere_tris);

    // Quad light: two triangles facing -y with the given radiance.
    let quad: Vec<usize> = (0..s.geometry.triangles.len())
        .filter(|&i| {
            s.triangle_material(i).ke == Vec3::new(17.0, 12.0, 4.0) && s.triangle(i)[0].y == 548.7
        })
        .collect();
    assert_eq!(quad.len(), 2);
    let area: f32 = quad
        .iter()
        .map(|&i| {
            let [a, b, c] = s.triangle(i);
            let n = (b - a).cross(c - a);
            assert!(
                n.normalize().dot(Vec3::NEG_Y) > 0.9999,
                "quad light faces {n}"
            );
            n.length() / 2.0
        })
        .sum();
    assert!((area - 130.0 * 105.0).abs() < 1e-2);

    // The mirrored box (scale z = -1) still faces outward.
    let box_obj = s.objects.iter().position(|o| o.name == "box2").unwrap() as u32;
    let tris: Vec<usize> = (0..s.geometry.triangles.len())
        .filter(|&i| s.geometry.tri_object[i] == box_obj)
        .collect();
    assert_eq!(tris.len(), 12);
    let centre = Vec3::new(10.0 + 1.0, 20.0 + 1.0, 30.0 - 1.5);
    for &i in &tris {
        let [a, b, c] = s.triangle(i);
        assert!(a.x >= 10.0 && a.x <= 12.0 && a.z <= 30.0 && a.z >= 27.0);
        assert!((b - a).cross(c - a).dot((a + b + c) / 3.0 - centre) > 0.0);
    }

    let f = s.features();
    assert_eq!(f.triangle_count, s.geometry.triangles.len());
    assert_eq!(f.emissive_triangles, 4);
    assert_eq!(f.point_lights, 1);
    assert!(f.has_diffuse && f.has_glossy && !f.has_mirror && !f.has_dielectric);
    assert!(f.has_aperture && !f.has_motion && f.has_shading_normals);
    assert_eq!(s.geometry.normals.len(), s.geometry.positions.len());
    s.validate().unwrap();
}

#[test]
fn transforms_and_builtin_mesh() {
    let dir = common::temp_dir("toml2");
    common::write(&dir, "scene.obj", include_str!("../data/cornell/scene.obj"));
    common::write(&dir, "scene.mtl", include_str!("../data/cornell/scene.mtl"));
    let p = common::write(
        &dir,
        "t.toml",
        "[[mesh]]\nbuiltin = \"cornell\"\n\n[[mesh]]\nfile = \"scene.obj\"\nrotate_y_deg = 90\nscale = 0.5\ntranslate = [1, 2, 3]\n\
         material = \"mirror\"\n\n[material.mirror]\nkind = \"mirror\"\n\n[material.light]\nke = [1, 1, 1]\n",
    );
    let s = load_scene(p.to_str().unwrap()).unwrap();
    // No [camera]/[film]: the built-in's.
    let cornell = load_scene("cornell").unwrap();
    assert_eq!(s.camera, cornell.camera);
    assert_eq!((s.width, s.height), (256, 256));
    assert_eq!(s.geometry.triangles.len(), 92);
    let (g, _, _) = load_obj(&dir.join("scene.obj")).unwrap();
    for i in 0..46 {
        let [a, ..] = s.triangle(46 + i);
        let q = g.positions[g.triangles[i][0] as usize] * 0.5;
        let expect = Vec3::new(q.z, q.y, -q.x) + Vec3::new(1.0, 2.0, 3.0); // +90° about y
        assert!((a - expect).length() < 1e-3, "{a} vs {expect}");
        let m = s.triangle_material(46 + i);
        assert_eq!(
            (m.name.as_str(), m.kind, m.ks),
            ("mirror", MaterialKind::Mirror, Vec3::ONE)
        );
    }
    // The override of "light" changed only ke, on the built-in's light.
    let light = s.materials.iter().find(|m| m.name == "light").unwrap();
    assert_eq!((light.ke, light.kd), (Vec3::ONE, Vec3::splat(0.78)));
    let f = s.features();
    assert!(f.has_mirror && f.has_diffuse && !f.has_glossy);
    assert_eq!(f.emissive_triangles, 2);
    assert!(s.objects[..cornell.objects.len()]
        .iter()
        .all(|o| o.source == "builtin"));
}

#[test]
fn toml_semantic_errors_name_the_line() {
    let dir = common::temp_dir("toml3");
    let cases = [
        ("[[mesh]]\nbuiltin = \"cornell\"\n[[mesh]]\nshape = \"sphere\"\nmaterial = \"nope\"\nradius = 1\n", 3, "nope"),
        ("[[mesh]]\nbuiltin = \"cornell\"\n\n[[mesh]]\nshape = \"cone\"\n", 4, "cone"),
        ("[[mesh]]\nbuiltin = \"cornel\"\n", 1, "cornel"),
        ("[[mesh]]\nbuiltin = \"cornell\"\nshape = \"box\"\n", 1, "exactly one"),
        ("[[mesh]]\nbuiltin = \"cornell\"\n[material.whtie]\nkd = [1, 1, 1]\n", 3, "whtie"),
        ("[[mesh]]\nbuiltin = \"cornell\"\n[[light]]\ntype = \"spot\"\n", 3, "spot"),
        ("[[mesh]]\nbuiltin = \"cornell\"\n[[light]]\ntype = \"quad\"\ncorner = [0,0,0]\n", 3, "needs"),
        ("[[mesh]]\nbuiltin = \"cornell\"\nradius = 3\n", 1, "radius"),
        ("[[mesh]]\nbuiltin = \"cornell\"\nscale = 0\n", 1, "scale"),
        ("[[mesh]]\nbuiltin = \"cornell\"\n[material.white]\nkd = [1, -1, 1]\n", 3, "kd"),
    ];
    for (i, (text, line, word)) in cases.iter().enumerate() {
        let name = format!("e{i}.toml");
        let p = common::write(&dir, &name, text);
        let e = load_scene(p.to_str().unwrap()).unwrap_err().to_string();
        assert!(
            e.contains(&format!("{name}:{line}:")) && e.contains(word),
            "case {i}: {e}"
        );
    }
}
