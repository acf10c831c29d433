//! The SAH kd-tree's own invariants (its agreement with brute force is in vs_brute.rs):
//! every point of every triangle lies in a leaf that references it, depth within the bound,
//! stats consistent with the layout, perfect splits keep only triangles that touch the leaf
//! cell, a hit beyond the current cell does not end the traversal, and flat cells of
//! coplanar triangles build to a bounded size.

mod common;

use std::path::Path;

use common::*;
use rayflow_accel::kdtree::clip::{clipped_bounds, Aabb};
use rayflow_accel::kdtree::depth_bound;
use rayflow_accel::*;

fn kd(mesh: &Mesh, clip: bool) -> KdTree {
    KdTree::build(
        if clip { "kdtree-clip" } else { "kdtree" },
        KdBuildParams {
            perfect_splits: clip,
            ..KdBuildParams::default()
        },
        &mesh.positions,
        &mesh.triangles,
    )
    .unwrap()
}

/// Every leaf with its cell and depth.
fn leaves(t: &KdTree) -> Vec<(KdNode, Aabb, u32)> {
    let mut out = Vec::new();
    let mut stack = vec![(0u32, t.bounds(), 0u32)];
    while let Some((i, cell, depth)) = stack.pop() {
        let n = t.nodes()[i as usize];
        if n.is_leaf() {
            out.push((n, cell, depth));
        } else {
            let (k, s) = (n.axis(), n.split());
            assert!(
                cell.min[k] <= s && s <= cell.max[k],
                "split {s} outside its cell on axis {k}"
            );
            let (lo, hi) = cell.split(k, s);
            stack.push((i + 1, lo, depth + 1));
            stack.push((n.above(), hi, depth + 1));
        }
    }
    out
}

/// Does some leaf whose closed cell, grown by `tol`, contain `p` and reference `prim`?
/// (`tol` absorbs the rounding of f32 points computed on the triangle.)
fn covered(t: &KdTree, p: Vec3, prim: u32, tol: f32) -> bool {
    let mut stack = vec![0u32];
    while let Some(i) = stack.pop() {
        let n = t.nodes()[i as usize];
        if n.is_leaf() {
            let f = n.first() as usize;
            if t.leaf_prims()[f..f + n.count() as usize].contains(&prim) {
                return true;
            }
        } else {
            let (k, s) = (n.axis(), n.split());
            if p[k] <= s + tol {
                stack.push(i + 1);
            }
            if p[k] >= s - tol {
                stack.push(n.above());
            }
        }
    }
    false
}

fn check_structure(mesh: &Mesh, t: &KdTree, clip: bool) {
    let ls = leaves(t);
    let st = t.stats();
    assert_eq!(st.leaves, ls.len());
    assert_eq!(st.nodes, t.nodes().len());
    assert_eq!(st.nodes, 2 * st.leaves - 1);
    assert_eq!(st.bytes, t.nodes().len() * 8 + t.leaf_tris().len() * 48);
    assert_eq!(st.cpu_bytes, t.leaf_prims().len() * 4);
    for (tv, &prim) in t.leaf_tris().iter().zip(t.leaf_prims()) {
        assert_eq!(tv.prim(), prim);
        let [a, b, c] = mesh.tri(prim as usize);
        assert_eq!([tv.v0[0], tv.v0[1], tv.v0[2]], a.to_array());
        assert_eq!([tv.v1[0], tv.v1[1], tv.v1[2]], b.to_array());
        assert_eq!([tv.v2[0], tv.v2[1], tv.v2[2]], c.to_array());
    }
    let depth = ls.iter().map(|l| l.2).max().unwrap();
    assert_eq!(depth, st.max_depth);
    assert!(depth <= depth_bound(mesh.triangles.len()) && depth <= KD_MAX_DEPTH);
    assert_eq!(t.depth_limit(), depth_bound(mesh.triangles.len()));
    let refs: usize = ls.iter().map(|l| l.0.count() as usize).sum();
    assert_eq!(refs, t.leaf_prims().len());
    assert!(st.sah_cost.is_finite() && st.sah_cost > 0.0);
    if clip {
        for (n, cell, _) in &ls {
            let f = n.first() as usize;
            for &prim in &t.leaf_prims()[f..f + n.count() as usize] {
                let v = mesh.tri(prim as usize).map(|p| p.to_array());
                assert!(
                    clipped_bounds(&v, cell).is_some(),
                    "perfect splits: triangle {prim} does not touch its leaf cell {cell:?}"
                );
            }
        }
    }
    // Points of every triangle: vertices, edge midpoints, centroid, random interior points.
    let mut rng = Rng::new(7);
    let bb = t.bounds();
    let tol = 1e-6
        * (0..3)
            .map(|k| bb.min[k].abs().max(bb.max[k].abs()))
            .fold(0.0, f32::max);
    for prim in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.tri(prim);
        let mut pts = vec![a, b, c, (a + b) * 0.5, (b + c) * 0.5, (c + a) * 0.5];
        pts.push((a + b + c) / 3.0);
        for _ in 0..4 {
            let (u, v) = (rng.f(), rng.f());
            let (u, v) = if u + v > 1.0 {
                (1.0 - u, 1.0 - v)
            } else {
                (u, v)
            };
            pts.push(a + (b - a) * u + (c - a) * v);
        }
        for (i, p) in pts.into_iter().enumerate() {
            // The vertices are exact: no tolerance for them.
            let tol = if i < 3 { 0.0 } else { tol };
            assert!(
                covered(t, p, prim as u32, tol),
                "{}: triangle {prim} point {p} lies in no leaf referencing it",
                mesh.name
            );
        }
    }
}

#[test]
fn structure_on_scenes_and_stress_meshes() {
    let cornell = load_obj(&Path::new(WORKSPACE).join("scenes/data/cornell/scene.obj")).unwrap();
    let teapot =
        load_obj(&Path::new(WORKSPACE).join("scenes/data/cornell_teapot/scene.obj")).unwrap();
    let mut planes = Mesh {
        name: "axis_planes".into(),
        ..Default::default()
    };
    let mut rng = Rng::new(3);
    for i in 0..2000 {
        let axis = i % 3;
        let plane = (rng.range(0.0, 2.0) * 4.0).round() / 4.0;
        let base = rng.in_box(Vec3::ZERO, Vec3::splat(2.0));
        let mut p = || {
            let mut v = base + rng.in_box(Vec3::ZERO, Vec3::splat(0.5));
            v[axis] = plane;
            v
        };
        let (a, b, c) = (p(), p(), p());
        planes.push_tri(a, b, c);
    }
    for mesh in [
        &cornell,
        &teapot,
        &icosphere(4, Vec3::ONE, 3.0),
        &cube_grid(12),
        &planes,
    ] {
        for clip in [false, true] {
            let t = kd(mesh, clip);
            println!("{:<16} {}", mesh.name, t.stats());
            check_structure(mesh, &t, clip);
        }
    }
}

/// A long slanted triangle referenced by the first cell along the ray is hit far beyond that
/// cell; a small triangle in a later cell is nearer. Ending the traversal at the first hit
/// (or at the first cell with a hit) would report the slanted one.
#[test]
fn hit_beyond_the_cell_does_not_end_traversal() {
    let mut m = Mesh {
        name: "slanted".into(),
        ..Default::default()
    };
    // Slanted: crosses the ray (y = z = 0.5, along +x) at x = 9.
    m.push_tri(
        Vec3::new(0.0, 0.0, -1.0),
        Vec3::new(18.0, 0.0, 2.0),
        Vec3::new(0.0, 1.5, -1.0),
    );
    // Clutter along x so the tree has many cells, and a small target at x = 5.
    for i in 0..40 {
        let x = i as f32 * 0.25;
        m.push_tri(
            Vec3::new(x, 2.0, 2.0),
            Vec3::new(x + 0.1, 2.5, 2.0),
            Vec3::new(x, 2.0, 2.5),
        );
    }
    m.push_tri(
        Vec3::new(5.0, 0.0, 0.0),
        Vec3::new(5.0, 1.0, 0.0),
        Vec3::new(5.0, 0.0, 1.0),
    );
    let target = (m.triangles.len() - 1) as u32;
    let ray = Ray::new(Vec3::new(-1.0, 0.5, 0.25), Vec3::X);
    let brute = brute_force_intersect(&m.positions, &m.triangles, &ray);
    assert_eq!(brute.prim, target);
    for clip in [false, true] {
        let t = kd(&m, clip);
        assert!(t.stats().leaves > 4, "{}", t.stats());
        // The slanted triangle must be in the first leaf the ray meets.
        let h = t.intersect(&ray);
        assert_eq!((h.prim, h.t), (brute.prim, brute.t), "clip {clip}");
        assert!(t.occluded(&ray));
    }
}

/// Many overlapping triangles in one plane (flat cells, planar events) and exact duplicates:
/// the build ends with a bounded number of references and the same hits as brute force.
#[test]
fn flat_cells_of_overlapping_coplanar_triangles_stay_small() {
    let mut rng = Rng::new(5);
    let mut m = Mesh {
        name: "coplanar".into(),
        ..Default::default()
    };
    for _ in 0..1200 {
        let p = |rng: &mut Rng| Vec3::new(rng.f(), 0.5, rng.f());
        let (a, b, c) = (p(&mut rng), p(&mut rng), p(&mut rng));
        m.push_tri(a, b, c);
    }
    for i in 0..200 {
        let [a, b, c] = m.tri(i);
        m.push_tri(a, b, c);
    }
    for clip in [false, true] {
        let t = kd(&m, clip);
        println!("{}", t.stats());
        check_structure(&m, &t, clip);
        assert!(
            t.leaf_prims().len() <= 64 * m.triangles.len(),
            "{} references for {} triangles",
            t.leaf_prims().len(),
            m.triangles.len()
        );
        let rays = test_rays(&m, 4000, 9);
        let reference = brute_reference(&m, &rays);
        let c = compare_with_brute(&m, &t, &rays, &reference);
        assert!(
            c.failures.is_empty(),
            "{:?}",
            &c.failures[..c.failures.len().min(5)]
        );
        assert!(c.hits > 100);
    }
}

#[test]
fn the_depth_bound_is_8_plus_1_3_log2_n() {
    assert_eq!(depth_bound(1), 8);
    assert_eq!(depth_bound(1024), 21);
    assert_eq!(depth_bound(1 << 20), 34);
    assert!(depth_bound(usize::MAX) <= KD_MAX_DEPTH);
}
