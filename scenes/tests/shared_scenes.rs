//! Every scene in ../shared/scenes loads, with the triangle counts of SOURCES.md.
mod common;

use std::time::Instant;

use rayflow_scenes::{load_scene, MaterialKind, Scene};

fn load(rel: &str) -> Option<(Scene, f64)> {
    let shared = common::shared_scenes()?;
    let p = shared.join(rel);
    let t = Instant::now();
    let s = load_scene(p.to_str().unwrap()).unwrap_or_else(|e| panic!("{rel}: {e}"));
    let secs = t.elapsed().as_secs_f64();
    println!(
        "{rel}: {} triangles, {} vertices, loaded in {:.3} s",
        s.geometry.triangles.len(),
        s.geometry.positions.len(),
        secs
    );
    s.validate().unwrap();
    Some((s, secs))
}

#[test]
fn counts() {
    for (rel, n) in [
        ("cornell", 46),
        ("cornell_teapot", 16282),
        ("teapot", 16256),
        ("teapot/teapot.obj", 16256),
        ("bunny/bunny.obj.gz", 69451),
        ("bunny/bunny_lowpoly.obj", 3674),
        ("dragon/dragon_res2.obj.gz", 202520),
        ("dragon/dragon_res4.obj", 11102),
        ("conference", 275392),
    ] {
        let Some((s, _)) = load(rel) else { return };
        assert_eq!(s.geometry.triangles.len(), n, "{rel}");
    }
}

#[test]
fn single_mesh_models_are_grey_and_framed() {
    for rel in [
        "bunny/bunny.obj.gz",
        "dragon/dragon_res2.obj.gz",
        "teapot/teapot.obj",
    ] {
        let Some((s, _)) = load(rel) else { return };
        assert_eq!((s.width, s.height), (512, 512));
        assert!(s
            .materials
            .iter()
            .all(|m| m.kd == rayflow_scenes::Vec3::splat(0.8) && m.kind == MaterialKind::Diffuse));
        let (lo, hi) = s.geometry.bounds().unwrap();
        let c = (lo + hi) / 2.0;
        assert!(
            s.camera.eye.z > hi.z && (s.camera.target - c).length() < 1e-5,
            "{rel}"
        );
        assert!(s.features().emissive_triangles == 0);
    }
}

#[test]
fn conference() {
    let Some((s, secs)) = load("conference") else {
        return;
    };
    assert_eq!((s.width, s.height), (1000, 676));
    assert_eq!(s.camera.vfov_deg, 36.4);
    let f = s.features();
    assert!(f.has_glossy, "illum 2 with small Ks is glossy");
    assert!(f.has_diffuse && f.has_shading_normals);
    assert!(f.emissive_triangles > 0);
    assert_eq!(s.geometry.normals.len(), s.geometry.positions.len());
    assert!(s
        .geometry
        .normals
        .iter()
        .all(|n| (n.length() - 1.0).abs() < 1e-4));
    // The file's normals survive (they are smooth on its curved objects).
    let g = &s.geometry;
    let smooth = (0..g.triangles.len())
        .filter(|&i| {
            let [a, b, c] = s.triangle(i);
            let f = (b - a).cross(c - a).normalize_or_zero();
            g.triangles[i]
                .iter()
                .any(|&v| g.normals[v as usize].dot(f).abs() < 0.999)
        })
        .count();
    println!("conference: {smooth} triangles with smooth normals");
    assert!(smooth > 200_000, "{smooth}");
    // Every emitter (the luminaires) faces down.
    for i in 0..s.geometry.triangles.len() {
        if s.triangle_material(i).is_emissive() {
            let [a, b, c] = s.triangle(i);
            let n = (b - a).cross(c - a);
            assert!(n.y < 0.0, "emissive triangle {i} faces up");
        }
    }
    let arm = s.materials.iter().find(|m| m.name == "arm_mat").unwrap();
    assert_eq!(arm.kind, MaterialKind::Glossy);
    assert!((arm.alpha - (2.0f32 / 5000.0).sqrt()).abs() < 1e-6);
    println!("conference load {secs:.3} s");
}
