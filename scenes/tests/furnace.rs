mod common;

use rayflow_scenes::{box_mesh, furnace, uv_sphere, Vec3};

#[test]
fn furnace_is_closed_and_faces_inward() {
    let s = furnace(0.5, 1.0);
    s.validate().unwrap();
    let g = &s.geometry;
    assert!(g.triangles.len() >= 2000);
    common::assert_closed(&g.triangles);
    for (i, p) in g.positions.iter().enumerate() {
        assert!(
            (p.length() - 1.0).abs() < 1e-5,
            "vertex {i} off the unit sphere: {p}"
        );
    }
    for i in 0..g.triangles.len() {
        let [a, b, c] = s.triangle(i);
        let n = (b - a).cross(c - a);
        let centroid = (a + b + c) / 3.0;
        assert!(n.length() > 0.0, "triangle {i} is degenerate");
        assert!(
            n.normalize().dot(centroid.normalize()) < -0.9,
            "triangle {i} does not face the centre"
        );
        let m = s.triangle_material(i);
        assert_eq!((m.kd, m.ke), (Vec3::splat(0.5), Vec3::ONE));
    }
}

#[test]
fn uv_sphere_outward_and_watertight() {
    let c = Vec3::new(1.0, -2.0, 3.0);
    for (seg, rings) in [(3, 2), (8, 5), (64, 32)] {
        let (p, t) = uv_sphere(c, 2.0, seg, rings, false);
        assert_eq!(t.len() as u32, 2 * seg * (rings - 1));
        assert_eq!(p.len() as u32, seg * (rings - 1) + 2);
        common::assert_closed(&t);
        for tri in &t {
            let [a, b, d] = tri.map(|i| p[i as usize]);
            let n = (b - a).cross(d - a);
            assert!(
                n.dot((a + b + d) / 3.0 - c) > 0.0,
                "sphere {seg}x{rings} has an inward triangle"
            );
        }
    }
}

#[test]
fn box_closed_and_outward() {
    let (lo, hi) = (Vec3::new(-1.0, 0.0, 2.0), Vec3::new(3.0, 1.0, 2.5));
    let (p, t) = box_mesh(lo, hi);
    assert_eq!((p.len(), t.len()), (8, 12));
    common::assert_closed(&t);
    let c = (lo + hi) / 2.0;
    for tri in &t {
        let [a, b, d] = tri.map(|i| p[i as usize]);
        assert!((b - a).cross(d - a).dot((a + b + d) / 3.0 - c) > 0.0);
    }
}
