//! MTL → material mapping and OBJ loading details.
mod common;

use std::io::Write;

use rayflow_scenes::{load_obj, load_obj_str, load_scene, Material, MaterialKind, Vec3};

const MTL: &str = "\
newmtl diffuse
Kd 0.5 0.25 0.125
newmtl glossy
Kd 0.1 0.1 0.1
Ks 0.4 0.4 0.4
Ns 98
newmtl tiny_ks
Kd 0.5 0.5 0.5
Ks 0.01 0.01 0.01
Ns 198
illum 2
newmtl mirror
Ks 0 0 0
illum 3
newmtl mirror5
Ks 0.9 0.8 0.7
illum 5
newmtl glass
Ks 0.5 0.5 0.5
Ni 1.33
illum 7
newmtl glass_default
illum 7
newmtl emitter
Kd 0 0 0
Ke 1 2 3
newmtl grey_scalar
Kd 0.3   # one number means grey
";

fn quads(names: &[&str]) -> String {
    let mut s = String::from("mtllib m.mtl\n");
    for (i, n) in names.iter().enumerate() {
        let z = i as f32;
        s += &format!(
            "o obj_{n}\nusemtl {n}\nv 0 0 {z}\nv 1 0 {z}\nv 1 1 {z}\nv 0 1 {z}\nf -4 -3 -2 -1\n"
        );
    }
    s
}

fn find<'a>(ms: &'a [Material], name: &str) -> &'a Material {
    ms.iter()
        .find(|m| m.name == name)
        .unwrap_or_else(|| panic!("no material {name}"))
}

#[test]
fn mtl_mapping() {
    let names = [
        "diffuse",
        "glossy",
        "tiny_ks",
        "mirror",
        "mirror5",
        "glass",
        "glass_default",
        "emitter",
        "grey_scalar",
    ];
    let (g, ms, objs) = load_obj_str("t.obj", &quads(&names), &[("m.mtl", MTL)]).unwrap();
    assert_eq!(g.triangles.len(), 2 * names.len());
    assert_eq!(objs.len(), names.len());
    assert_eq!(objs[1].name, "obj_glossy");
    assert_eq!(objs[1].source, "t.obj");
    let d = find(&ms, "diffuse");
    assert_eq!(
        (d.kind, d.kd, d.ks),
        (
            MaterialKind::Diffuse,
            Vec3::new(0.5, 0.25, 0.125),
            Vec3::ZERO
        )
    );
    let gl = find(&ms, "glossy");
    assert_eq!(gl.kind, MaterialKind::Glossy);
    assert_eq!((gl.ks, gl.ns), (Vec3::splat(0.4), 98.0));
    assert!((gl.alpha - (2.0f32 / 100.0).sqrt()).abs() < 1e-7);
    assert_eq!(find(&ms, "tiny_ks").kind, MaterialKind::Glossy);
    let m = find(&ms, "mirror");
    assert_eq!((m.kind, m.ks), (MaterialKind::Mirror, Vec3::ONE));
    let m5 = find(&ms, "mirror5");
    assert_eq!(
        (m5.kind, m5.ks),
        (MaterialKind::Mirror, Vec3::new(0.9, 0.8, 0.7))
    );
    let glass = find(&ms, "glass");
    assert_eq!((glass.kind, glass.ior), (MaterialKind::Dielectric, 1.33));
    assert_eq!(find(&ms, "glass_default").ior, 1.5);
    let e = find(&ms, "emitter");
    assert!(e.is_emissive() && e.kind == MaterialKind::Diffuse && e.ke == Vec3::new(1.0, 2.0, 3.0));
    assert!(!d.is_emissive());
    assert_eq!(find(&ms, "grey_scalar").kd, Vec3::splat(0.3));
    // Per triangle material ids follow usemtl.
    for (i, n) in names.iter().enumerate() {
        assert_eq!(ms[g.tri_material[2 * i] as usize].name, *n);
        assert_eq!(g.tri_object[2 * i + 1] as usize, i);
    }
}

#[test]
fn default_grey_without_material() {
    let (g, ms, _) = load_obj_str(
        "t.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nusemtl unknown_name\nf 3 2 1\n",
        &[],
    )
    .unwrap();
    assert_eq!(g.triangles.len(), 2);
    assert_eq!(ms.len(), 1);
    assert_eq!(
        (ms[0].kd, ms[0].kind),
        (Vec3::splat(0.8), MaterialKind::Diffuse)
    );
    assert!(g.normals.is_empty());
}

#[test]
fn mixed_normals_in_one_object() {
    let text = "o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 0 0 1\nvn 1 1 1\nf 1//1 2//1 3//1\nf 1 3 4\nf 4//2 3//2 1//2\nf 1 2 4\n";
    let (g, _, objs) = load_obj_str("mixed.obj", text, &[]).unwrap();
    assert_eq!(objs.len(), 1);
    assert_eq!(g.normals.len(), g.positions.len());
    let n = |t: usize| g.triangles[t].map(|i| g.normals[i as usize]);
    assert_eq!(n(0), [Vec3::Z; 3]);
    assert_eq!(n(1), [Vec3::X; 3]);
    let d = Vec3::ONE.normalize();
    assert!(n(2).iter().all(|&v| (v - d).length() < 1e-6));
    assert_eq!(n(3), [Vec3::NEG_Y; 3]);
}

#[test]
fn mixed_normals_and_odd_statements() {
    // One object whose faces have normals, then not, then again; a polyline; vertex
    // colours; trailing comments; tabs.
    let text = "\
mtllib\tm.mtl
o thing
v 0 0 0 1 0 0
v 1 0 0 0 1 0
v 0 1 0 0 0 1
v 0 0 1 # comment
vn 0 0 2
vn 1 0 0
usemtl  diffuse
f 1//1 2//1 3//1   # facing +z
f 1 3 4
l 1 2 3 4
f 4//2 3//2 1//2
s off
g other
f 1 2 4
";
    let (g, ms, objs) = load_obj_str("mixed.obj", text, &[("m.mtl", MTL)]).unwrap();
    assert_eq!(g.triangles.len(), 4);
    assert_eq!(g.normals.len(), g.positions.len());
    assert_eq!(
        objs.iter().map(|o| o.name.as_str()).collect::<Vec<_>>(),
        ["thing", "other"]
    );
    assert_eq!(&g.tri_object, &[0, 0, 0, 1]);
    assert!(g.tri_material[..3]
        .iter()
        .all(|&m| ms[m as usize].name == "diffuse"));
    // Normals: given ones normalised, missing ones are the face normal.
    let t = g.triangles[0];
    assert!(t.iter().all(|&i| g.normals[i as usize] == Vec3::Z));
    let t = g.triangles[1]; // f 1 3 4: (0,0,0) (0,1,0) (0,0,1): normal +x
    assert!(
        t.iter()
            .all(|&i| (g.normals[i as usize] - Vec3::X).length() < 1e-6),
        "{:?}",
        t.map(|i| g.normals[i as usize])
    );
    assert_eq!(g.positions[g.triangles[1][2] as usize], Vec3::Z);
    let t = g.triangles[2];
    assert!(t.iter().all(|&i| g.normals[i as usize] == Vec3::X));
    // Exactly the positions of the file (w=1 and colours dropped).
    let [a, b, c] = g.triangles[3].map(|i| g.positions[i as usize]);
    assert_eq!([a, b, c], [Vec3::ZERO, Vec3::X, Vec3::Z]);
}

#[test]
fn gzip_and_relative_mtl() {
    let dir = common::temp_dir("gz");
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    common::write(&dir, "sub/m.mtl", MTL);
    let obj = "mtllib sub/m.mtl\nusemtl glossy\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3 4\n"
        .to_string();
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(obj.as_bytes()).unwrap();
    let p = common::write(&dir, "q.obj.gz", enc.finish().unwrap());
    let (g, ms, objs) = load_obj(&p).unwrap();
    assert_eq!(g.triangles.len(), 2);
    assert_eq!(ms[g.tri_material[0] as usize].kind, MaterialKind::Glossy);
    assert_eq!(objs[0].source, p.display().to_string());
    let s = load_scene(p.to_str().unwrap()).unwrap();
    assert_eq!(s.name, "q");
    assert_eq!((s.width, s.height), (512, 512));
    // Framed from +z looking down -z at the box centre.
    assert_eq!(s.camera.target, Vec3::new(0.5, 0.5, 0.0));
    assert!(s.camera.eye.z > 0.0 && s.camera.eye.x == 0.5 && s.camera.eye.y == 0.5);
    // A gzip stream cut short is an error naming the file.
    let bytes = std::fs::read(&p).unwrap();
    let cut = common::write(&dir, "cut.obj.gz", &bytes[..bytes.len() / 2]);
    let e = load_obj(&cut).unwrap_err().to_string();
    assert!(e.contains("cut.obj.gz"), "{e}");
}

#[test]
fn scene_folder() {
    let dir = common::temp_dir("folder");
    common::write(&dir, "scene.obj", include_str!("../data/cornell/scene.obj"));
    common::write(&dir, "scene.mtl", include_str!("../data/cornell/scene.mtl"));
    let s = load_scene(dir.to_str().unwrap()).unwrap();
    assert_eq!(s.geometry.triangles.len(), 46);
    assert_eq!((s.width, s.height), (512, 512)); // no camera.json: framed
    common::write(
        &dir,
        "camera.json",
        include_str!("../data/cornell/camera.json"),
    );
    let s = load_scene(dir.to_str().unwrap()).unwrap();
    assert_eq!((s.width, s.height), (256, 256));
    assert_eq!(s.camera, load_scene("cornell").unwrap().camera);
    common::write(
        &dir,
        "camera.json",
        "{\n \"eye\": [0, 0, 0],\n \"target\": [0, 0, 1],\n \"fov\": 3\n}",
    );
    let e = load_scene(dir.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("camera.json:4:") && e.contains("fov"), "{e}");
}
