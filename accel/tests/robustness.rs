//! Numerical corner cases: zero direction components (signed infinities in the slab test,
//! origins exactly on slab planes), rays starting exactly on a triangle with tmin = 0,
//! degenerate input, NaN-freedom, and self-intersection avoidance with offset_ray_origin.

mod common;

use common::*;
use rayflow_accel::*;

fn all_backends(m: &Mesh) -> Vec<Box<dyn Accel>> {
    AccelKind::all()
        .iter()
        .map(|&k| build_accel(k, &m.positions, &m.triangles).unwrap())
        .collect()
}

fn assert_sane(h: &Hit, ray: &Ray) {
    if h.is_hit() {
        assert!(
            h.t.is_finite() && h.u.is_finite() && h.v.is_finite(),
            "{h:?} {ray:?}"
        );
        assert!(h.t >= ray.tmin && h.t <= ray.tmax, "{h:?} {ray:?}");
        assert!(
            h.u >= -1e-6 && h.v >= -1e-6 && h.u + h.v <= 1.0 + 1e-6,
            "{h:?}"
        );
    } else {
        assert_eq!(*h, Hit::miss());
    }
}

/// Every backend agrees exactly with brute force on `rays`, and nothing is NaN.
fn agree(m: &Mesh, rays: &[Ray]) -> (usize, usize) {
    let backends = all_backends(m);
    let mut hits = 0;
    for ray in rays {
        let want = brute_force_intersect(&m.positions, &m.triangles, ray);
        let want_occ = brute_force_occluded(&m.positions, &m.triangles, ray);
        assert_sane(&want, ray);
        hits += want.is_hit() as usize;
        for b in &backends {
            let got = b.intersect(ray);
            assert_eq!(got, want, "{} {ray:?}", b.stats().backend);
            assert_eq!(b.occluded(ray), want_occ, "{} {ray:?}", b.stats().backend);
        }
    }
    (rays.len(), hits)
}

#[test]
fn zero_direction_components_and_origins_on_slab_planes() {
    // A cube grid: all leaf boxes are flat or axis-aligned, so many rays lie exactly in box
    // planes; origins are taken on the grid (exactly on those planes).
    let m = cube_grid(4);
    let mut rays = Vec::new();
    let coords = [-3.0f32, -1.0, -0.5, 0.0, 0.25, 0.5, 1.0, 3.0];
    let mut dirs = Vec::new();
    for x in [-1.0f32, -0.0, 0.0, 1.0] {
        for y in [-1.0f32, -0.0, 0.0, 1.0] {
            for z in [-1.0f32, -0.0, 0.0, 1.0] {
                if x != 0.0 || y != 0.0 || z != 0.0 {
                    dirs.push(Vec3::new(x, y, z));
                }
            }
        }
    }
    for &x in &coords {
        for &y in &coords {
            for &z in &coords {
                for &d in &dirs {
                    rays.push(Ray::new(Vec3::new(x, y, z), d));
                }
            }
        }
    }
    let (n, hits) = agree(&m, &rays);
    println!("cube grid: {n} rays, {hits} hits");
    assert!(hits > n / 4);

    // A single flat triangle: its box is flat in z, rays along the axes from its box planes.
    let mut t = Mesh::default();
    t.push_tri(
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    );
    let mut rays = Vec::new();
    for &x in &[0.0f32, 0.25, 0.5, 1.0] {
        for &y in &[0.0f32, 0.25, 0.5, 1.0] {
            for &z in &[-1.0f32, 0.0, 1.0] {
                for &d in &dirs {
                    rays.push(Ray::new(Vec3::new(x, y, z), d));
                }
            }
        }
    }
    let (n, hits) = agree(&t, &rays);
    println!("flat triangle: {n} rays, {hits} hits");
    // Straight down the z axis through the interior: always hit at t = 1.
    let h = build_accel(AccelKind::Bvh2Fast, &t.positions, &t.triangles)
        .unwrap()
        .intersect(&Ray::new(
            Vec3::new(0.25, 0.25, 1.0),
            Vec3::new(-0.0, 0.0, -1.0),
        ));
    assert_eq!((h.prim, h.t), (0, 1.0));
}

#[test]
fn rays_starting_on_a_triangle() {
    // Axis-aligned triangle, origin exactly in its plane and inside, largest direction
    // component along the normal: t = 0 exactly, a hit with tmin = 0 (documented rule), a
    // miss with any tmin > 0.
    let mut t = Mesh::default();
    t.push_tri(
        Vec3::new(0.0, 0.0, 2.0),
        Vec3::new(1.0, 0.0, 2.0),
        Vec3::new(0.0, 1.0, 2.0),
    );
    let backends = all_backends(&t);
    let mut rng = Rng::new(5);
    for _ in 0..2000 {
        let (a, b) = (rng.f() * 0.5, rng.f() * 0.5);
        let o = Vec3::new(a, b, 2.0);
        let mut d = rng.unit();
        d.z = if d.z < 0.0 { -1.0 } else { 1.0 };
        for bk in &backends {
            let h = bk.intersect(&Ray::new(o, d));
            assert_eq!((h.prim, h.t), (0, 0.0), "{}", bk.stats().backend);
            assert!(bk.occluded(&Ray::new(o, d)));
            assert!(!bk
                .intersect(&Ray::with_range(o, d, 1e-30, f32::INFINITY))
                .is_hit());
        }
    }
    // Generic triangles, origin at a barycentric point (on the triangle up to rounding):
    // hit at |t| ~ rounding or miss, never NaN, every backend identical to brute force.
    let mut m = Mesh::default();
    for _ in 0..200 {
        let a = rng.in_box(Vec3::splat(-10.0), Vec3::splat(10.0));
        m.push_tri(a, a + rng.unit() * 3.0, a + rng.unit() * 3.0);
    }
    let mut rays = Vec::new();
    let mut hits_at_zero = 0;
    for i in 0..4000 {
        let [a, b, c] = m.tri(i % 200);
        let (u, v) = (rng.f() * 0.5, rng.f() * 0.5);
        let o = a * (1.0 - u - v) + b * u + c * v;
        let ray = Ray::new(o, rng.unit());
        let p = RayPrecomp::new(&ray);
        if let Some((t, _, _)) = intersect_triangle(&p, a, b, c, 0.0, f32::INFINITY) {
            // t is ill-conditioned for grazing directions, but the reported point must lie on
            // the triangle's plane (up to rounding) and t must be tiny unless grazing.
            let n = (b - a).cross(c - a).normalize();
            let dist = n.dot(ray.at(t) - a).abs();
            assert!(dist <= 1e-5, "t = {t}, off the plane by {dist}");
            assert!(t * n.dot(ray.dir).abs() <= 1e-5, "t = {t}");
            hits_at_zero += 1;
        }
        rays.push(ray);
        // Starting exactly at a vertex.
        rays.push(Ray::new(a, rng.unit()));
    }
    let (n, hits) = agree(&m, &rays);
    println!("origins on triangles: {n} rays, {hits} hits, {hits_at_zero} self-hits at t~0");
}

#[test]
fn degenerate_rays_and_triangles() {
    let m = icosphere(2, Vec3::ZERO, 1.0);
    let backends = all_backends(&m);
    let bad = [
        Ray::new(Vec3::new(0.0, 0.0, -3.0), Vec3::ZERO),
        Ray::new(Vec3::new(0.0, 0.0, -3.0), Vec3::new(-0.0, 0.0, -0.0)),
        Ray::new(Vec3::new(f32::NAN, 0.0, -3.0), Vec3::Z),
        Ray::new(Vec3::new(0.0, 0.0, -3.0), Vec3::new(f32::NAN, 0.0, 1.0)),
        Ray::new(
            Vec3::new(0.0, 0.0, -3.0),
            Vec3::new(0.0, f32::INFINITY, 1.0),
        ),
        Ray::with_range(Vec3::new(0.0, 0.0, -3.0), Vec3::Z, 5.0, 1.0), // tmin > tmax
        Ray::with_range(Vec3::new(0.0, 0.0, -3.0), Vec3::Z, f32::NAN, f32::NAN),
    ];
    for r in &bad {
        for b in &backends {
            assert_eq!(b.intersect(r), Hit::miss(), "{} {r:?}", b.stats().backend);
            assert!(!b.occluded(r));
        }
    }
    // Extreme but valid directions: tiny, denormal and huge components.
    let mut rays = Vec::new();
    for d in [
        Vec3::new(1e-30, 0.0, 1.0),
        Vec3::new(1e-40, -1e-40, 1.0),
        Vec3::new(1e30, 1e30, 1e30),
        Vec3::new(1e-20, 1e-20, 1e-20),
        Vec3::new(3e38, -3e38, 1.0),
    ] {
        for o in [
            Vec3::new(0.1, 0.2, -3.0),
            Vec3::new(0.0, 0.0, -3.0),
            Vec3::new(-1.0, 0.0, 0.0),
        ] {
            rays.push(Ray::new(o, d));
            rays.push(Ray::new(o, -d));
        }
    }
    agree(&m, &rays);

    // Regression: a zero-area triangle (a segment) whose line passes through the ray origin;
    // all edge functions are at noise level and one rounds to zero. It must not be "hit".
    let mut seg = Mesh::default();
    seg.push_tri(
        Vec3::new(0.375, 1.75, 2.25),
        Vec3::new(0.375, 1.75, 2.625),
        Vec3::new(0.375, 1.75, 2.125),
    );
    let ray = Ray::new(Vec3::new(0.375, 1.75, 4.625), Vec3::new(1.875, -1.0, -2.25));
    assert!(!brute_force_intersect(&seg.positions, &seg.triangles, &ray).is_hit());
    let mut rng = Rng::new(9);
    let mut rays = Vec::new();
    for _ in 0..20000 {
        // Origins on the segment's line, random directions.
        let o = Vec3::new(0.375, 1.75, rng.range(-5.0, 5.0));
        rays.push(Ray::new(o, rng.unit()));
    }
    let (n, hits) = agree(&seg, &rays);
    assert_eq!(hits, 0, "{n} rays from the line of a zero-area triangle");
}

#[test]
fn offset_origin_avoids_self_intersection() {
    let mut rng = Rng::new(7);
    let mut total = 0usize;
    let mut self_hits = 0usize;
    let mut raw_self_hits = 0usize;
    for scale_offset in [
        (1.0f32, 0.0f32),
        (1e-3, 0.0),
        (100.0, 1e5),
        (1.0, -3e4),
        (5.0, 1e3),
    ] {
        let (s, off) = scale_offset;
        for _ in 0..20000 {
            let base = Vec3::splat(off) + rng.in_box(Vec3::splat(-s), Vec3::splat(s));
            let (a, b, c) = (base, base + rng.unit() * s, base + rng.unit() * s);
            let ng = (b - a).cross(c - a);
            if ng.length() < 1e-3 * s * s {
                continue;
            }
            let ng = ng.normalize();
            let (u, v) = (rng.f(), rng.f());
            let (u, v) = if u + v > 1.0 {
                (1.0 - u, 1.0 - v)
            } else {
                (u, v)
            };
            let p = a * (1.0 - u - v) + b * u + c * v;
            // Leave towards a random side.
            let side = if rng.below(2) == 0 { ng } else { -ng };
            let mut d = rng.unit();
            if d.dot(side) < 0.0 {
                d = -d;
            }
            if d.dot(side) < 1e-3 {
                continue;
            }
            let o = offset_ray_origin(p, side);
            assert!(o.is_finite());
            // Relative to the coordinates, plus the fixed 1/65536 float step near zero.
            let tol = 1e-3 * p.abs().max_element() + 2e-5;
            assert!(
                (o - p).length() < tol,
                "offset too large: {} at {p}",
                (o - p).length()
            );
            let pre = RayPrecomp::new(&Ray::new(o, d));
            total += 1;
            if intersect_triangle(&pre, a, b, c, 0.0, f32::INFINITY).is_some() {
                self_hits += 1;
            }
            let raw = RayPrecomp::new(&Ray::new(p, d));
            if intersect_triangle(&raw, a, b, c, 0.0, f32::INFINITY).is_some() {
                raw_self_hits += 1;
            }
        }
    }
    // Axis-aligned walls through zero beside large coordinates (the Cornell box's x = 0 wall):
    // the coordinate along the normal is exactly 0 while the test's rounding scales with the
    // large ones.
    for axis in 0..3 {
        for (lo, hi) in [(0.0f32, 550.0f32), (-300.0, 300.0), (0.0, 1.0)] {
            let mk = |u: f32, v: f32| {
                let mut p = Vec3::ZERO;
                p[(axis + 1) % 3] = u;
                p[(axis + 2) % 3] = v;
                p
            };
            let (a, b, c) = (mk(lo, lo), mk(hi, lo), mk(lo, hi));
            let mut ng = Vec3::ZERO;
            ng[axis] = 1.0;
            for _ in 0..5000 {
                let (u, v) = (rng.f(), rng.f());
                let (u, v) = if u + v > 1.0 {
                    (1.0 - u, 1.0 - v)
                } else {
                    (u, v)
                };
                let p = a * (1.0 - u - v) + b * u + c * v;
                let side = if rng.below(2) == 0 { ng } else { -ng };
                let mut d = rng.unit();
                if d.dot(side) < 0.0 {
                    d = -d;
                }
                if d.dot(side) < 1e-3 {
                    continue;
                }
                let o = offset_ray_origin(p, side);
                total += 1;
                let pre = RayPrecomp::new(&Ray::new(o, d));
                if intersect_triangle(&pre, a, b, c, 0.0, f32::INFINITY).is_some() {
                    self_hits += 1;
                }
                let raw = RayPrecomp::new(&Ray::new(p, d));
                if intersect_triangle(&raw, a, b, c, 0.0, f32::INFINITY).is_some() {
                    raw_self_hits += 1;
                }
            }
        }
    }
    println!("offset rays: {total}, self-hits with offset {self_hits}, without {raw_self_hits}");
    assert_eq!(self_hits, 0);
    assert!(
        raw_self_hits > total / 10,
        "the un-offset origin should self-intersect often"
    );
}

#[test]
fn deep_input_is_depth_bounded() {
    // Triangles at exponentially growing distances: an agglomerative builder chains them,
    // producing a very deep tree; the flattener must rebuild the deep parts balanced.
    let mut m = Mesh::default();
    for i in 0..300 {
        let x = 1.3f32.powi(i) - 1.0;
        let s = 0.01 * (1.0 + x * 0.01);
        m.push_tri(
            Vec3::new(x, 0.0, 0.0),
            Vec3::new(x + s, 0.0, 0.0),
            Vec3::new(x, s, 0.0),
        );
    }
    for kind in [AccelKind::Bvh2Fast, AccelKind::Bvh2Hq] {
        let a = build_accel(kind, &m.positions, &m.triangles).unwrap();
        let rebuilt = a.as_bvh2().unwrap().rebuilt_subtrees();
        println!("{} | rebuilt subtrees {rebuilt}", a.stats());
        assert!(rebuilt > 0, "the input should exercise the depth fallback");
        assert!(a.stats().max_depth <= MAX_DEPTH);
        check_structure(a.as_bvh2().unwrap(), &m, kind == AccelKind::Bvh2Hq);
    }
    let rays = test_rays(&m, 4000, 77);
    let reference = brute_reference(&m, &rays);
    // The chunked builder cut into chunks of 4: a chain of pieces under the top too.
    let chunked = Bvh2::build_with(
        Bvh2Builder::Chunked { max_chunk: 4 },
        Bvh2Quality::Fast,
        &m.positions,
        &m.triangles,
        AccelUse::Cpu,
    )
    .unwrap();
    println!("chunks of 4: {}", chunked.stats());
    assert!(chunked.stats().max_depth <= MAX_DEPTH);
    check_structure(&chunked, &m, false);
    let mut accels: Vec<Box<dyn Accel>> = [AccelKind::Bvh2Fast, AccelKind::Bvh2Hq]
        .iter()
        .map(|&k| build_accel(k, &m.positions, &m.triangles).unwrap())
        .collect();
    accels.push(Box::new(chunked));
    for a in &accels {
        let c = compare_with_brute(&m, a.as_ref(), &rays, &reference);
        assert!(
            c.failures.is_empty(),
            "{}: {:?}",
            a.stats().backend,
            &c.failures[..c.failures.len().min(5)]
        );
    }
}

/// A huge triangle beside small geometry (`stress:huge-tiny`): points near the origin on
/// ground and wall triangles 2e6 across, spawned rays leaving them in random directions.
/// The point's magnitude (~1) says nothing about the intersection error against a triangle
/// whose vertices are ~1e6 (it scales with those), so `offset_ray_origin` self-hits often;
/// `offset_ray_origin_tri` with the triangle's vertex magnitude must not.
#[test]
fn offset_beside_huge_triangles_uses_the_vertex_magnitude() {
    let big = 1e6f32;
    let tris = [
        [
            Vec3::new(-big, 0.0, -big),
            Vec3::new(0.0, 0.0, big),
            Vec3::new(big, 0.0, -big),
        ],
        [
            Vec3::new(-big, -big, -5.0),
            Vec3::new(big, -big, -5.0),
            Vec3::new(0.0, big, -5.0),
        ],
        // Not axis-aligned: a tilted huge triangle through the region near the origin.
        [
            Vec3::new(-big, -big * 0.3, -big),
            Vec3::new(big * 0.2, big * 0.5, big),
            Vec3::new(big, -big * 0.2, -big * 0.7),
        ],
    ];
    let mut rng = Rng::new(21);
    let (mut total, mut plain_hits, mut tri_hits) = (0usize, 0usize, 0usize);
    let mut by_scale = vec![0usize; 10];
    for [a, b, c] in tris {
        let ng = (b - a).cross(c - a).normalize();
        let vmax = tri_abs_max(a, b, c);
        for _ in 0..20000 {
            // A camera-like ray from near the origin hits the triangle; the intersect
            // stage's point from its barycentrics.
            let o = rng.in_box(Vec3::new(-2.0, 0.5, -3.0), Vec3::new(2.0, 3.0, 6.0));
            let ray = Ray::new(o, rng.unit());
            let pre = RayPrecomp::new(&ray);
            let Some((_, u, v)) = intersect_triangle(&pre, a, b, c, 0.0, f32::INFINITY) else {
                continue;
            };
            let p = a * (1.0 - u - v) + b * u + c * v;
            if p.abs().max_element() > 50.0 {
                continue;
            }
            let side = if ray.dir.dot(ng) < 0.0 { ng } else { -ng };
            let mut d = rng.unit();
            if d.dot(side) < 0.0 {
                d = -d;
            }
            if d.dot(side) < 1e-3 {
                continue;
            }
            total += 1;
            let hits = |origin: Vec3| {
                intersect_triangle(
                    &RayPrecomp::new(&Ray::new(origin, d)),
                    a,
                    b,
                    c,
                    0.0,
                    f32::INFINITY,
                )
                .is_some()
            };
            plain_hits += hits(offset_ray_origin(p, side)) as usize;
            tri_hits += hits(offset_ray_origin_tri(p, side, vmax)) as usize;
            for (j, n) in by_scale.iter_mut().enumerate() {
                // 32 ULPs of vmax·2^(j-5) ~ 2^j ULPs of vmax.
                let scaled = vmax * 2f32.powi(j as i32 - 5);
                *n += hits(offset_ray_origin_tri(p, side, scaled)) as usize;
            }
        }
    }
    println!(
        "huge triangles: {total} spawned rays, self-hits {plain_hits} with offset_ray_origin, \
         {tri_hits} with offset_ray_origin_tri; by ULPs of the vertex magnitude \
         (1, 2, 4, ..): {by_scale:?}"
    );
    assert!(total >= 15000, "{total}");
    assert_eq!(tri_hits, 0);
    assert!(
        plain_hits > total / 20,
        "offset_ray_origin should self-hit often here: {plain_hits} of {total}"
    );
}
