//! Watertightness of the triangle test on closed meshes: rays from outside aimed exactly at
//! shared vertices, at edge midpoints and at random points on shared edges (plus axis-aligned
//! rays with zero direction components on the cube). Every ray must cross the convex closed
//! mesh exactly twice: no misses, no double counts (two triangles reporting the same
//! crossing), and the crossing at the aimed point must be reported by a triangle incident to
//! the aimed vertex/edge. All hits are collected by testing every triangle (brute force), and
//! the BVH's closest hit is checked against them as well.

mod common;

use common::*;
use rayflow_accel::*;
use rayon::prelude::*;

#[derive(Clone)]
struct Probe {
    ray: Ray,
    /// Triangles that may report the crossing at the aimed point (t ≈ 1).
    allowed: Vec<u32>,
}

#[derive(Default, Debug)]
struct Tally {
    rays: usize,
    misses: usize,
    single: usize,
    double_counts: usize,
    too_many: usize,
    wrong_prim: usize,
    bvh_mismatch: usize,
}

fn probes(
    mesh: &Mesh,
    center: Vec3,
    radius: f32,
    per_vertex: usize,
    per_edge: usize,
    seed: u64,
) -> Vec<Probe> {
    let mut rng = Rng::new(seed);
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); mesh.positions.len()];
    for (i, t) in mesh.triangles.iter().enumerate() {
        for &v in t {
            incident[v as usize].push(i as u32);
        }
    }
    let mut out = Vec::new();
    // A ray aimed exactly at `p`, entering there (from outside, within ~20° of the outward
    // radial direction, which lies inside the convex interior cone) or leaving there (from
    // beyond the opposite side).
    let mut aim = |p: Vec3, allowed: &Vec<u32>, enter: bool, rng: &mut Rng| {
        let radial = (p - center).normalize();
        let w = (radial + rng.unit() * 0.35).normalize();
        let o = if enter {
            p + w * (radius * rng.range(0.3, 3.0))
        } else {
            center - w * (radius * rng.range(2.0, 4.0))
        };
        out.push(Probe {
            ray: Ray::new(o, p - o),
            allowed: allowed.clone(),
        });
    };
    for (v, p) in mesh.positions.iter().enumerate() {
        for k in 0..per_vertex {
            aim(*p, &incident[v], k % 2 == 0, &mut rng);
        }
    }
    for ((a, b), tris) in edges(mesh) {
        assert_eq!(tris.len(), 2, "mesh must be closed and manifold");
        let (pa, pb) = (mesh.positions[a as usize], mesh.positions[b as usize]);
        let mid = (pa + pb) * 0.5;
        for k in 0..per_edge {
            let p = if k % 3 == 0 {
                mid
            } else {
                pa + (pb - pa) * rng.range(0.05, 0.95)
            };
            aim(p, &tris, k % 2 == 0, &mut rng);
        }
    }
    out
}

fn run(mesh: &Mesh, probes: &[Probe]) -> Tally {
    let bvh = Bvh2::build(Bvh2Quality::Fast, &mesh.positions, &mesh.triangles).unwrap();
    let results: Vec<[usize; 6]> = probes
        .par_iter()
        .map(|pr| {
            let hits = brute_force_all_hits(&mesh.positions, &mesh.triangles, &pr.ray);
            let mut r = [0usize; 6];
            match hits.len() {
                0 => r[0] = 1,
                1 => r[1] = 1,
                2 => {}
                _ => r[3] = 1,
            }
            // Two reports of the same crossing (equal t up to rounding).
            for w in hits.windows(2) {
                if (w[1].0 - w[0].0).abs() <= 1e-4 * w[1].0.abs().max(1e-3) {
                    r[2] = 1;
                }
            }
            // The crossing at the aimed point (t = 1) comes from an incident triangle.
            match hits.iter().find(|h| (h.0 - 1.0).abs() < 1e-3) {
                Some(h) if pr.allowed.contains(&h.1) => {}
                _ => r[4] = 1,
            }
            let closest = bvh.intersect(&pr.ray);
            let want = hits.first().map(|h| (h.0, h.1));
            if want != closest.is_hit().then_some((closest.t, closest.prim)) {
                r[5] = 1;
            }
            r
        })
        .collect();
    let mut t = Tally {
        rays: probes.len(),
        ..Default::default()
    };
    for r in results {
        t.misses += r[0];
        t.single += r[1];
        t.double_counts += r[2];
        t.too_many += r[3];
        t.wrong_prim += r[4];
        t.bvh_mismatch += r[5];
    }
    t
}

fn assert_clean(name: &str, t: &Tally) {
    println!("{name:<12} {t:?}");
    assert_eq!(t.misses, 0, "{name}: rays that missed");
    assert_eq!(t.single, 0, "{name}: rays with a single crossing");
    assert_eq!(t.double_counts, 0, "{name}: double counts");
    assert_eq!(t.too_many, 0, "{name}: rays with more than two crossings");
    assert_eq!(
        t.wrong_prim, 0,
        "{name}: aimed crossing reported by a non-incident triangle"
    );
    assert_eq!(t.bvh_mismatch, 0, "{name}: BVH closest hit differs");
}

#[test]
fn closed_meshes_are_watertight() {
    let center = Vec3::new(0.3, -0.7, 1.1);
    let ico = icosphere(3, center, 1.7);
    assert_eq!(ico.triangles.len(), 1280);
    let p_ico = probes(&ico, center, 1.7, 250, 250, 1);

    let cube = cube_grid(8);
    assert_eq!(cube.triangles.len(), 768);
    let mut p_cube = probes(&cube, Vec3::ZERO, 1.0, 250, 250, 2);
    // Axis-aligned rays (two zero direction components) at face-interior vertices and edge
    // midpoints, entering and leaving.
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); cube.positions.len()];
    for (i, t) in cube.triangles.iter().enumerate() {
        for &v in t {
            incident[v as usize].push(i as u32);
        }
    }
    let mut targets: Vec<(Vec3, Vec<u32>)> = cube.positions.iter().cloned().zip(incident).collect();
    for ((a, b), tris) in edges(&cube) {
        targets.push((
            (cube.positions[a as usize] + cube.positions[b as usize]) * 0.5,
            tris,
        ));
    }
    let mut axis_rays = 0;
    for (p, allowed) in targets {
        let on_face: Vec<usize> = (0..3).filter(|&k| p[k].abs() == 1.0).collect();
        if on_face.len() != 1 {
            continue; // on a cube edge: an axis ray would graze the adjacent face
        }
        let k = on_face[0];
        let mut n = Vec3::ZERO;
        n[k] = p[k];
        for rep in 0..20 {
            let (o, d) = if rep % 2 == 0 {
                (p + n * 3.0, -n)
            } else {
                (p - n * 5.0, n)
            };
            // dir scaled so that the aimed point is at t = 1
            let dist = if rep % 2 == 0 { 3.0 } else { 5.0 };
            p_cube.push(Probe {
                ray: Ray::new(o, d * dist),
                allowed: allowed.clone(),
            });
            axis_rays += 1;
        }
    }
    println!("cube axis-aligned rays: {axis_rays}");

    let t_ico = run(&ico, &p_ico);
    assert_clean("icosphere3", &t_ico);
    let t_cube = run(&cube, &p_cube);
    assert_clean("cube_grid8", &t_cube);
    let total = t_ico.rays + t_cube.rays;
    println!("total rays: {total}");
    assert!(total >= 1_000_000);
}

/// The same check on a UV sphere with welded poles (fans of many thin triangles at the poles)
/// and a rotated, non-axis-aligned placement.
#[test]
fn uv_sphere_with_poles() {
    let (nu, nv) = (40u32, 20u32);
    let center = Vec3::new(-2.5, 0.25, 7.0);
    let r = 0.8f32;
    let mut m = Mesh {
        name: "uvsphere".into(),
        ..Default::default()
    };
    m.positions.push(center + Vec3::new(0.0, r, 0.0)); // north pole 0
    for j in 1..nv {
        let th = std::f32::consts::PI * j as f32 / nv as f32;
        for i in 0..nu {
            let ph = 2.0 * std::f32::consts::PI * i as f32 / nu as f32;
            m.positions
                .push(center + Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()) * r);
        }
    }
    m.positions.push(center + Vec3::new(0.0, -r, 0.0)); // south pole
    let south = (m.positions.len() - 1) as u32;
    let ring = |j: u32, i: u32| 1 + (j - 1) * nu + (i % nu);
    for i in 0..nu {
        m.triangles.push([0, ring(1, i + 1), ring(1, i)]);
        m.triangles
            .push([south, ring(nv - 1, i), ring(nv - 1, i + 1)]);
    }
    for j in 1..nv - 1 {
        for i in 0..nu {
            let (a, b, c, d) = (
                ring(j, i),
                ring(j, i + 1),
                ring(j + 1, i + 1),
                ring(j + 1, i),
            );
            m.triangles.push([a, b, c]);
            m.triangles.push([a, c, d]);
        }
    }
    let pr = probes(&m, center, r, 60, 60, 3);
    let t = run(&m, &pr);
    assert_clean("uvsphere", &t);
}

/// Grazing rays from inside closed grid boxes (the `stress:grazing` case): a point on an edge
/// of a face triangle, the origin a distance `L` back along a tangent of the face and `δ`
/// under it, `δ/L` log-uniform in [1e-7, 1e-2] rad. Every ray must leave the box: brute
/// force reports an odd number of crossings (one, or three where rounding folds the
/// projected mesh), and every backend reports exactly brute force's closest hit. The old
/// degeneracy guard (|det| against the noise of the sheared coordinates) dropped these thin
/// edge-on crossings below ~1e-5 rad and let the rays escape; without the clamp of noisy
/// `t`s to the triangle's box, the BVH culled claims that brute force reported.
#[test]
fn grazing_rays_do_not_escape_closed_boxes() {
    let rot = glam::Quat::from_euler(
        glam::EulerRot::XYZ,
        25f32.to_radians(),
        35f32.to_radians(),
        15f32.to_radians(),
    );
    let mut escaped_total = 0;
    let mut rays_total = 0;
    for (n, half, center, rot) in [
        (
            32u32,
            30.0f32,
            Vec3::new(50.0, 16.0, 50.0),
            glam::Quat::IDENTITY,
        ),
        (24, 10.0, Vec3::new(50.0, 65.0, 50.0), rot),
        (8, 1.0, Vec3::ZERO, glam::Quat::IDENTITY),
        // Far from the origin, axis-aligned (rotated vertices there round off the face planes
        // by more than the smallest δ, which would put origins outside).
        (16, 2.0, Vec3::splat(1e5), glam::Quat::IDENTITY),
    ] {
        let mut m = cube_grid(n);
        for p in m.positions.iter_mut() {
            *p = center + rot * (*p * half);
        }
        let backends: Vec<Box<dyn Accel>> = AccelKind::all()
            .iter()
            .map(|&k| build_accel(k, &m.positions, &m.triangles).unwrap())
            .collect();
        let mut rng = Rng::new(11 + n as u64);
        let mut rays = Vec::new();
        while rays.len() < 10_000 {
            let [a, b, c] = m.tri(rng.below(m.triangles.len()));
            let Some(nrm) = (b - a).cross(c - a).try_normalize() else {
                continue;
            };
            let v = [a, b, c];
            let k = rng.below(3);
            let e = v[k] + (v[(k + 1) % 3] - v[k]) * rng.f();
            let (t1, t2) = nrm.any_orthonormal_pair();
            let tangent = (t1 * rng.range(-1.0, 1.0) + t2 * rng.range(-1.0, 1.0)).normalize();
            let l = half * rng.range(0.01, 0.5);
            let delta = l * 10f32.powf(-rng.range(2.0, 7.0));
            // Outward normals (cube_grid winding): inside is -nrm.
            let o = e - tangent * l - nrm * delta;
            let local = rot.inverse() * (o - center);
            if local.abs().max_element() < half * (1.0 - 1e-5) {
                rays.push(Ray::new(o, e - o));
            }
        }
        let escaped: usize = rays
            .par_iter()
            .map(|r| {
                let want = brute_force_intersect(&m.positions, &m.triangles, r);
                for bk in &backends {
                    let got = bk.intersect(r);
                    assert_eq!(
                        got,
                        want,
                        "{} differs from brute force: {r:?}",
                        bk.stats().backend
                    );
                    assert_eq!(
                        bk.occluded(r),
                        want.is_hit(),
                        "{} {r:?}",
                        bk.stats().backend
                    );
                }
                let crossings = brute_force_all_hits(&m.positions, &m.triangles, r).len();
                crossings.is_multiple_of(2) as usize
            })
            .sum();
        println!(
            "grid {n} at {center}: {} grazing rays, {escaped} escaped",
            rays.len()
        );
        escaped_total += escaped;
        rays_total += rays.len();
    }
    assert_eq!(
        escaped_total, 0,
        "{escaped_total} of {rays_total} rays escaped"
    );
}
