use rayflow_scenes::{furnace, load_scene, Vec3};

fn msg(s: &rayflow_scenes::Scene) -> String {
    s.validate().expect_err("scene must be invalid").to_string()
}

#[test]
fn validate_catches_broken_scenes() {
    let good = load_scene("cornell").unwrap();
    good.validate().unwrap();

    let mut s = good.clone();
    s.geometry.positions[3].y = f32::NAN;
    assert!(msg(&s).contains("vertex 3"));

    let mut s = good.clone();
    s.geometry.triangles[5][1] = s.geometry.positions.len() as u32;
    assert!(msg(&s).contains("triangle 5"));

    let mut s = good.clone();
    s.geometry.tri_material[7] = s.materials.len() as u32;
    assert!(msg(&s).contains("triangle 7"));

    let mut s = good.clone();
    s.geometry.tri_object[8] = 99;
    assert!(msg(&s).contains("triangle 8"));

    let mut s = good.clone();
    s.geometry.tri_material.pop();
    assert!(msg(&s).contains("material ids"));

    let mut s = good.clone();
    s.geometry.normals = vec![Vec3::Y; 3];
    assert!(msg(&s).contains("normals"));

    let mut s = good.clone();
    s.camera.target = s.camera.eye;
    assert!(msg(&s).contains("camera"));

    let mut s = good.clone();
    s.camera.up = s.camera.target - s.camera.eye;
    assert!(msg(&s).contains("camera"));

    let mut s = good.clone();
    s.width = 0;
    assert!(msg(&s).contains("film"));

    let mut s = good.clone();
    s.materials[0].ior = 0.0;
    assert!(msg(&s).contains("ior"));

    let mut s = furnace(0.5, 1.0);
    s.geometry = Default::default();
    assert!(msg(&s).contains("no triangles"));
}
