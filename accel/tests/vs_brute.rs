//! Every backend returns the brute-force closest hit (t within 1e-5 relative, same prim up to
//! exact ties) and the same any-hit answer, on the Cornell scenes, the bunny and generated
//! stress sets, over >= 20k rays per scene; so does the chunked BVH2 builder cut into many
//! chunks.

mod common;

use std::path::Path;

use common::*;
use rayflow_accel::*;

const RAYS: usize = 24_000;

fn run_scene(mesh: &Mesh, extra_rays: Vec<Ray>, seed: u64) {
    let mut rays = test_rays(mesh, RAYS, seed);
    rays.extend(extra_rays);
    let reference = brute_reference(mesh, &rays);
    // Every backend for the CPU, and the BVH2s built for the GPU too (without the 4-wide
    // CPU view: their CPU queries walk the binary tree).
    let builds = AccelKind::all()
        .iter()
        .map(|&k| (k, AccelUse::Cpu))
        .chain([AccelKind::Bvh2Fast, AccelKind::Bvh2Hq].map(|k| (k, AccelUse::Gpu)));
    for (kind, user) in builds {
        let accel = build_accel_for(kind, &mesh.positions, &mesh.triangles, user).unwrap();
        if let Some(bvh) = accel.as_bvh2() {
            check_structure(bvh, mesh, kind == AccelKind::Bvh2Hq);
        }
        // The brute backend is the reference algorithm on another data layout: a subset of the
        // rays is enough for big meshes (and keeps the test fast).
        let n = if kind == AccelKind::Brute && mesh.triangles.len() > 5000 {
            3000
        } else {
            rays.len()
        };
        let label = format!("{} {user:?}", kind.name());
        check_hits(mesh, accel.as_ref(), &rays[..n], &reference[..n], &label);
    }
    // The chunked builder with chunks small enough to cut these meshes into many (the
    // default keeps them whole): about 40 chunks, and chunks of 7 triangles (every chunk's
    // root a piece of the top, most pieces single leaves).
    let n = mesh.triangles.len();
    for (max_chunk, user) in [
        (n / 80 + 1, AccelUse::Cpu),
        (n / 80 + 1, AccelUse::Gpu),
        (7, AccelUse::Cpu),
    ] {
        let builder = Bvh2Builder::Chunked { max_chunk };
        let bvh = Bvh2::build_with(
            builder,
            Bvh2Quality::Fast,
            &mesh.positions,
            &mesh.triangles,
            user,
        )
        .unwrap();
        check_structure(&bvh, mesh, false);
        let label = format!("bvh2 chunks of {max_chunk} {user:?}");
        check_hits(mesh, &bvh, &rays, &reference, &label);
    }
}

fn check_hits(
    mesh: &Mesh,
    accel: &dyn Accel,
    rays: &[Ray],
    reference: &[(Hit, bool)],
    label: &str,
) {
    let c = compare_with_brute(mesh, accel, rays, reference);
    println!(
        "{:<22} {label:<26} rays {:>6} hits {:>6} occluded {:>6} ties {:>4} failures {:>3} | {}",
        mesh.name,
        c.rays,
        c.hits,
        c.occluded,
        c.ties,
        c.failures.len(),
        accel.stats()
    );
    for f in c.failures.iter().take(10) {
        println!("  FAIL {f}");
    }
    assert!(
        c.failures.is_empty(),
        "{} / {label}: {} failures",
        mesh.name,
        c.failures.len()
    );
    assert!(c.hits > 0, "ray set produced no hits");
}

fn scene(rel: &str) -> Mesh {
    let path = Path::new(WORKSPACE).join(rel);
    load_obj(&path).unwrap_or_else(|| panic!("cannot read {}", path.display()))
}

#[test]
fn cornell() {
    let m = scene("scenes/data/cornell/scene.obj");
    assert_eq!(m.triangles.len(), 46);
    run_scene(&m, vec![], 1);
}

#[test]
fn cornell_teapot() {
    let m = scene("scenes/data/cornell_teapot/scene.obj");
    assert_eq!(m.triangles.len(), 16_282);
    run_scene(&m, vec![], 2);
}

#[test]
fn bunny() {
    let path = Path::new(WORKSPACE).join("../shared/scenes/bunny/bunny.obj.gz");
    let Some(m) = load_obj(&path) else {
        println!("SKIPPED: {} not found", path.display());
        return;
    };
    assert_eq!(m.triangles.len(), 69_451);
    run_scene(&m, vec![], 3);
}

/// Rays on a 1/8 grid with axis-aligned directions (rays lying exactly in the triangles'
/// planes and on their edges) and rays aimed exactly at grid points.
fn grid_rays(n: usize, lo: f32, hi: f32, seed: u64) -> Vec<Ray> {
    let mut rng = Rng::new(seed);
    let snap = |x: f32| (x * 8.0).round() / 8.0;
    let axes = [
        Vec3::X,
        Vec3::NEG_X,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::Z,
        Vec3::NEG_Z,
    ];
    (0..n)
        .map(|i| {
            let o = Vec3::new(
                snap(rng.range(lo, hi)),
                snap(rng.range(lo, hi)),
                snap(rng.range(lo, hi)),
            );
            if i % 2 == 0 {
                Ray::new(o, axes[rng.below(6)])
            } else {
                let target = Vec3::new(
                    snap(rng.range(lo, hi)),
                    snap(rng.range(lo, hi)),
                    snap(rng.range(lo, hi)),
                );
                Ray::new(
                    o + Vec3::new(0.0, 0.0, 3.0),
                    target - o - Vec3::new(0.0, 0.0, 3.0),
                )
            }
        })
        .collect()
}

#[test]
fn stress_coplanar_overlapping() {
    let mut rng = Rng::new(10);
    let mut m = Mesh {
        name: "coplanar_overlapping".into(),
        ..Default::default()
    };
    // Many overlapping triangles exactly in z = 0.25.
    for _ in 0..1500 {
        let p = |rng: &mut Rng| Vec3::new(rng.f(), rng.f(), 0.25);
        let (a, b, c) = (p(&mut rng), p(&mut rng), p(&mut rng));
        m.push_tri(a, b, c);
    }
    // Exact duplicates (distinct indices, identical geometry): exact ties.
    for i in 0..300 {
        let [a, b, c] = m.tri(i * 5);
        if i % 2 == 0 {
            m.push_tri(a, b, c)
        } else {
            m.push_tri(b, c, a)
        }
    }
    // Overlapping triangles in a tilted plane (coplanar up to rounding).
    let (o, e1, e2) = (
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(1.0, 0.3, 0.2),
        Vec3::new(-0.2, 1.0, 0.7),
    );
    for _ in 0..1000 {
        let mut p = || o + e1 * rng.f() + e2 * rng.f();
        let (a, b, c) = (p(), p(), p());
        m.push_tri(a, b, c);
    }
    let extra = grid_rays(4000, -0.25, 1.25, 11);
    run_scene(&m, extra, 12);
}

#[test]
fn stress_axis_planes() {
    let mut rng = Rng::new(20);
    let mut m = Mesh {
        name: "axis_planes".into(),
        ..Default::default()
    };
    let snap = |x: f32| (x * 8.0).round() / 8.0;
    for i in 0..3000 {
        let axis = i % 3;
        let plane = snap(rng.range(0.0, 2.0));
        let size = if i % 5 == 0 { 1.0 } else { 0.25 };
        let base = Vec3::new(
            rng.range(0.0, 2.0),
            rng.range(0.0, 2.0),
            rng.range(0.0, 2.0),
        );
        let mut p = || {
            let mut v = base
                + Vec3::new(
                    rng.range(0.0, size),
                    rng.range(0.0, size),
                    rng.range(0.0, size),
                );
            if i % 2 == 0 {
                v = Vec3::new(snap(v.x), snap(v.y), snap(v.z));
            }
            v[axis] = plane;
            v
        };
        let (a, b, c) = (p(), p(), p());
        m.push_tri(a, b, c);
    }
    let extra = grid_rays(6000, 0.0, 2.5, 21);
    run_scene(&m, extra, 22);
}

#[test]
fn stress_degenerate() {
    let mut rng = Rng::new(30);
    let mut m = Mesh {
        name: "degenerate".into(),
        ..Default::default()
    };
    for i in 0..3000 {
        let a = rng.in_box(Vec3::ZERO, Vec3::ONE);
        let b = a + rng.unit() * 0.2;
        let c = a + rng.unit() * 0.2;
        match i % 6 {
            0 | 1 => m.push_tri(a, b, c),         // ordinary
            2 => m.push_tri(a, b, (a + b) * 0.5), // collinear, zero area
            3 => m.push_tri(a, a, b),             // repeated vertex
            4 => m.push_tri(a, a, a),             // a point
            _ => m.push_tri(a, b, a + (b - a) * 0.5 + rng.unit() * 1e-6), // needle sliver
        }
    }
    // Indexed degenerate triangles reusing the same vertex index.
    let n = m.positions.len() as u32;
    m.positions.push(Vec3::new(0.5, 0.5, 0.5));
    m.positions.push(Vec3::new(0.6, 0.5, 0.5));
    m.triangles.push([n, n, n + 1]);
    m.triangles.push([n, n + 1, n]);
    run_scene(&m, vec![], 31);
}

#[test]
fn stress_offset_1e5() {
    let off = Vec3::new(1e5, -1e5, 1e5);
    let mut m = icosphere(3, off, 1.0); // vertices quantised to 1/128: many degenerate
    m.name = "offset_1e5".into();
    let big = icosphere(2, off + Vec3::new(200.0, 0.0, 0.0), 100.0);
    let n = m.positions.len() as u32;
    m.positions.extend_from_slice(&big.positions);
    m.triangles
        .extend(big.triangles.iter().map(|t| [t[0] + n, t[1] + n, t[2] + n]));
    let mut rng = Rng::new(40);
    for _ in 0..2000 {
        let a = off + rng.in_box(Vec3::splat(-50.0), Vec3::splat(300.0));
        let (b, c) = (a + rng.unit() * 5.0, a + rng.unit() * 5.0);
        m.push_tri(a, b, c);
    }
    run_scene(&m, vec![], 41);
    // The Cornell teapot moved by 1e5 as well.
    let mut t = scene("scenes/data/cornell_teapot/scene.obj");
    t.name = "cornell_teapot+1e5".into();
    for p in t.positions.iter_mut() {
        *p += off;
    }
    run_scene(&t, vec![], 42);
}
