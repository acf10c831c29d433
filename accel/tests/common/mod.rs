//! Shared test helpers: a tiny OBJ reader, a deterministic RNG, mesh and ray generators,
//! and the BVH-vs-brute comparison.
#![allow(dead_code, clippy::needless_range_loop)]

use std::io::Read;
use std::path::Path;

use rayflow_accel::*;

pub const WORKSPACE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// A triangle mesh.
#[derive(Clone, Default)]
pub struct Mesh {
    pub name: String,
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    pub fn bbox(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for t in &self.triangles {
            for &i in t {
                lo = lo.min(self.positions[i as usize]);
                hi = hi.max(self.positions[i as usize]);
            }
        }
        (lo, hi)
    }
    pub fn tri(&self, i: usize) -> [Vec3; 3] {
        let t = self.triangles[i];
        [
            self.positions[t[0] as usize],
            self.positions[t[1] as usize],
            self.positions[t[2] as usize],
        ]
    }
    pub fn push_tri(&mut self, a: Vec3, b: Vec3, c: Vec3) {
        let n = self.positions.len() as u32;
        self.positions.extend_from_slice(&[a, b, c]);
        self.triangles.push([n, n + 1, n + 2]);
    }
}

/// Parse `v` and `f` lines (polygons fan-triangulated; `v/vt/vn` and negative indices ok).
pub fn parse_obj(name: &str, text: &str) -> Mesh {
    let mut m = Mesh {
        name: name.to_string(),
        ..Default::default()
    };
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).map(|s| s.parse().unwrap()).collect();
                m.positions.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let n = m.positions.len() as i64;
                let idx: Vec<u32> = it
                    .map(|s| {
                        let i: i64 = s.split('/').next().unwrap().parse().unwrap();
                        (if i < 0 { n + i } else { i - 1 }) as u32
                    })
                    .collect();
                for k in 1..idx.len() - 1 {
                    m.triangles.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    m
}

pub fn load_obj(path: &Path) -> Option<Mesh> {
    let bytes = std::fs::read(path).ok()?;
    let text = if path.extension().is_some_and(|e| e == "gz") {
        let mut s = String::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_string(&mut s)
            .ok()?;
        s
    } else {
        String::from_utf8(bytes).ok()?
    };
    Some(parse_obj(
        &path.file_name().unwrap().to_string_lossy(),
        &text,
    ))
}

/// PCG32, deterministic.
#[derive(Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        let mut r = Rng(seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407));
        r.next_u32();
        r
    }
    pub fn next_u32(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }
    /// Uniform in [0, 1).
    pub fn f(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16777216.0)
    }
    pub fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * self.f()
    }
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u32() as u64 * n as u64) >> 32) as usize
    }
    pub fn unit(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }
    pub fn in_box(&mut self, lo: Vec3, hi: Vec3) -> Vec3 {
        Vec3::new(
            self.range(lo.x, hi.x),
            self.range(lo.y, hi.y),
            self.range(lo.z, hi.z),
        )
    }
}

/// Rays for the BVH-vs-brute comparisons: random origins in/around the box with random
/// directions, rays from outside aimed into the box, axis-aligned directions (two zero
/// components), directions with one zero component, rays aimed exactly at mesh vertices,
/// and random finite [tmin, tmax] ranges on some of them.
pub fn test_rays(mesh: &Mesh, n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = Rng::new(seed);
    let (lo, hi) = mesh.bbox();
    let ext = (hi - lo).max(Vec3::splat(1e-3 * (hi - lo).max_element().max(1e-6)));
    let (elo, ehi) = (lo - ext * 0.2, hi + ext * 0.2);
    let center = (lo + hi) * 0.5;
    let radius = ext.length();
    let axes = [
        Vec3::X,
        Vec3::NEG_X,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::Z,
        Vec3::NEG_Z,
    ];
    let mut rays = Vec::with_capacity(n);
    for i in 0..n {
        let kind = i % 10;
        let mut ray = match kind {
            0..=3 => Ray::new(rng.in_box(elo, ehi), rng.unit()),
            4 | 5 => {
                let o = center + rng.unit() * radius * 1.5;
                let target = rng.in_box(lo, hi);
                Ray::new(o, target - o)
            }
            6 | 7 => {
                let d = axes[rng.below(6)] * rng.range(0.5, 2.0);
                Ray::new(rng.in_box(elo, ehi), d)
            }
            8 => {
                let mut d = rng.unit();
                match rng.below(3) {
                    0 => d.x = 0.0,
                    1 => d.y = 0.0,
                    _ => d.z = 0.0,
                }
                if rng.below(2) == 0 {
                    // negative zero too
                    d = Vec3::new(
                        if d.x == 0.0 { -0.0 } else { d.x },
                        if d.y == 0.0 { -0.0 } else { d.y },
                        if d.z == 0.0 { -0.0 } else { d.z },
                    );
                }
                Ray::new(rng.in_box(elo, ehi), d)
            }
            _ => {
                let t = mesh.triangles[rng.below(mesh.triangles.len())];
                let target = mesh.positions[t[rng.below(3)] as usize];
                let o = center + rng.unit() * radius * 1.5;
                Ray::new(o, target - o)
            }
        };
        if i % 7 == 3 {
            // A finite range somewhere along the ray.
            let tmax = rng.range(0.0, 2.0) * radius / ray.dir.length();
            ray.tmax = tmax;
            ray.tmin = tmax * rng.range(0.0, 0.5);
        }
        rays.push(ray);
    }
    rays
}

/// Outcome of comparing a backend against brute force over a ray set.
#[derive(Default, Debug)]
pub struct Compare {
    pub rays: usize,
    pub hits: usize,
    pub ties: usize,
    pub occluded: usize,
    pub failures: Vec<String>,
}

fn rel_close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-30)
}

/// Brute-force closest hit and any-hit for every ray (computed once, shared by backends).
/// Any-hit over [tmin, tmax] is "some triangle accepted", i.e. exactly "a closest hit exists";
/// `brute_force_occluded` itself is checked against that on every 8th ray.
pub fn brute_reference(mesh: &Mesh, rays: &[Ray]) -> Vec<(Hit, bool)> {
    use rayon::prelude::*;
    rays.par_iter()
        .enumerate()
        .map(|(i, ray)| {
            let h = brute_force_intersect(&mesh.positions, &mesh.triangles, ray);
            if i % 8 == 0 {
                assert_eq!(
                    brute_force_occluded(&mesh.positions, &mesh.triangles, ray),
                    h.is_hit(),
                    "{ray:?}"
                );
            }
            (h, h.is_hit())
        })
        .collect()
}

/// Compare closest and any hit of `accel` with the brute-force reference on every ray.
pub fn compare_with_brute(
    mesh: &Mesh,
    accel: &dyn Accel,
    rays: &[Ray],
    reference: &[(Hit, bool)],
) -> Compare {
    use rayon::prelude::*;
    let results: Vec<(bool, bool, bool, Option<String>)> = rays
        .par_iter()
        .zip(reference.par_iter())
        .map(|(ray, &(want, want_occ))| {
            let got = accel.intersect(ray);
            let mut c = TraversalCounters::default();
            let got_c = accel.intersect_counted(ray, &mut c);
            let got_occ = accel.occluded(ray);
            let got_occ_c = accel.occluded_counted(ray, &mut c);
            let mut tie = false;
            let mut err = None;
            // The binary traversal of the GPU layout must agree exactly with the CPU (4-wide) one.
            let binary = accel.as_bvh2().map(|b| {
                let mut c = TraversalCounters::default();
                (
                    b.intersect_binary(ray, &mut c),
                    b.occluded_binary(ray, &mut c),
                )
            });
            if got != got_c || got_occ != got_occ_c {
                err = Some(format!("counted differs from uncounted: {ray:?}"));
            } else if binary.is_some_and(|(h, o)| h != got || o != got_occ) {
                err = Some(format!(
                    "binary traversal {binary:?} vs 4-wide {got:?}/{got_occ}: {ray:?}"
                ));
            } else if got.t.is_nan() || got.u.is_nan() || got.v.is_nan() {
                err = Some(format!("NaN in hit {got:?} for {ray:?}"));
            } else if got_occ != want_occ {
                err = Some(format!("occluded {got_occ} vs brute {want_occ}: {ray:?}"));
            } else if got.is_hit() != want.is_hit() {
                err = Some(format!("hit {got:?} vs brute {want:?}: {ray:?}"));
            } else if want.is_hit() {
                if !rel_close(got.t, want.t, 1e-5) {
                    err = Some(format!(
                        "t {} vs brute {} (prim {} vs {}): {ray:?}",
                        got.t, want.t, got.prim, want.prim
                    ));
                } else if got.prim != want.prim {
                    // A tie: the reported prim must really be hit at (nearly) the same t.
                    let [a, b, c] = mesh.tri(got.prim as usize);
                    let p = RayPrecomp::new(ray);
                    match intersect_triangle(&p, a, b, c, ray.tmin, ray.tmax) {
                        Some((t, _, _)) if t == got.t && rel_close(t, want.t, 1e-5) => tie = true,
                        other => {
                            err = Some(format!(
                                "prim {} vs brute {} (t {} vs {}), own test {other:?}: {ray:?}",
                                got.prim, want.prim, got.t, want.t
                            ))
                        }
                    }
                } else if got.t != want.t || got.u != want.u || got.v != want.v {
                    err = Some(format!("same prim, different t/u/v {got:?} vs {want:?}"));
                }
                if got.is_hit() && (got.t < ray.tmin || got.t > ray.tmax) {
                    err = Some(format!("t {} outside [{}, {}]", got.t, ray.tmin, ray.tmax));
                }
            }
            (want.is_hit(), tie, want_occ, err)
        })
        .collect();
    let mut out = Compare {
        rays: rays.len(),
        ..Default::default()
    };
    for (h, t, o, e) in results {
        out.hits += h as usize;
        out.ties += t as usize;
        out.occluded += o as usize;
        if let Some(e) = e {
            out.failures.push(e);
        }
    }
    out
}

/// Structural invariants of a flat BVH2 over `mesh`.
/// With `splits`, leaf boxes may clip their triangles (they must still overlap them).
pub fn check_structure(bvh: &Bvh2, mesh: &Mesh, splits: bool) {
    let nodes = bvh.nodes();
    let tris = bvh.tris();
    assert!(nodes.len() >= 2 && nodes.len().is_multiple_of(2));
    assert_eq!(nodes[1], Bvh2Node::default(), "node 1 is padding");
    assert_eq!(tris.len(), bvh.prim_ids().len());
    let mut seen = vec![false; mesh.triangles.len()];
    let mut stack = vec![(0u32, 0u32)];
    let mut visited = 0usize;
    let mut leaves = 0usize;
    let mut max_depth = 0u32;
    let contains =
        |outer: &Bvh2Node, p: Vec3| (0..3).all(|k| outer.min[k] <= p[k] && p[k] <= outer.max[k]);
    while let Some((i, depth)) = stack.pop() {
        visited += 1;
        let n = nodes[i as usize];
        if n.count == 0 {
            let c = n.left_or_first;
            assert!(c.is_multiple_of(2) && c >= 2 && (c as usize) + 1 < nodes.len());
            for ch in [c, c + 1] {
                let m = nodes[ch as usize];
                assert!(
                    contains(&n, m.min.into()) && contains(&n, m.max.into()),
                    "child box outside parent"
                );
                stack.push((ch, depth + 1));
            }
        } else {
            leaves += 1;
            max_depth = max_depth.max(depth);
            let first = n.left_or_first as usize;
            for s in first..first + n.count as usize {
                let t = tris[s];
                let prim = bvh.prim_ids()[s];
                assert_eq!(t.prim(), prim);
                let [a, b, c] = mesh.tri(prim as usize);
                assert_eq!([t.v0[0], t.v0[1], t.v0[2]], a.to_array());
                assert_eq!([t.v1[0], t.v1[1], t.v1[2]], b.to_array());
                assert_eq!([t.v2[0], t.v2[1], t.v2[2]], c.to_array());
                if splits {
                    let (lo, hi) = (a.min(b).min(c), a.max(b).max(c));
                    assert!(
                        (0..3).all(|k| lo[k] <= n.max[k] && n.min[k] <= hi[k]),
                        "leaf box misses its triangle"
                    );
                } else {
                    for p in [a, b, c] {
                        assert!(contains(&n, p), "triangle {prim} outside its leaf box");
                    }
                }
                seen[prim as usize] = true;
            }
        }
    }
    assert!(seen.iter().all(|&s| s), "every triangle is referenced");
    let st = bvh.stats();
    assert_eq!(visited, st.nodes);
    assert_eq!(leaves, st.leaves);
    assert_eq!(st.nodes, 2 * st.leaves - 1);
    assert_eq!(max_depth, st.max_depth);
    assert!(max_depth <= MAX_DEPTH);
    assert_eq!(st.bytes, nodes.len() * 32 + tris.len() * 48);
    assert!(st.sah_cost.is_finite() && st.sah_cost > 0.0);
}

/// Subdivided icosahedron on a sphere, welded (shared vertex indices), consistently wound
/// (counter-clockwise seen from outside).
pub fn icosphere(level: u32, center: Vec3, radius: f32) -> Mesh {
    use std::collections::HashMap;
    let t = (1.0 + 5.0f64.sqrt()) / 2.0;
    let mut v: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let norm = |p: [f64; 3]| {
        let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        [p[0] / l, p[1] / l, p[2] / l]
    };
    for p in v.iter_mut() {
        *p = norm(*p);
    }
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut cache: HashMap<(u32, u32), u32> = HashMap::new();
        let mut mid = |a: u32, b: u32, v: &mut Vec<[f64; 3]>| -> u32 {
            let key = (a.min(b), a.max(b));
            *cache.entry(key).or_insert_with(|| {
                let (p, q) = (v[a as usize], v[b as usize]);
                v.push(norm([
                    (p[0] + q[0]) / 2.0,
                    (p[1] + q[1]) / 2.0,
                    (p[2] + q[2]) / 2.0,
                ]));
                (v.len() - 1) as u32
            })
        };
        let mut nf = Vec::with_capacity(f.len() * 4);
        for [a, b, c] in f {
            let ab = mid(a, b, &mut v);
            let bc = mid(b, c, &mut v);
            let ca = mid(c, a, &mut v);
            nf.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = nf;
    }
    Mesh {
        name: format!("icosphere{level}"),
        positions: v
            .iter()
            .map(|p| center + Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32) * radius)
            .collect(),
        triangles: f,
    }
}

/// Closed cube `[-1, 1]^3` made of `n x n` quads per face (two triangles each), welded,
/// consistently wound (outward normals).
pub fn cube_grid(n: u32) -> Mesh {
    use std::collections::HashMap;
    let mut m = Mesh {
        name: format!("cube_grid{n}"),
        ..Default::default()
    };
    let mut index: HashMap<[i32; 3], u32> = HashMap::new();
    let mut vid = |g: [i32; 3], m: &mut Mesh| -> u32 {
        *index.entry(g).or_insert_with(|| {
            let s = |k: i32| -1.0 + 2.0 * k as f32 / n as f32;
            m.positions.push(Vec3::new(s(g[0]), s(g[1]), s(g[2])));
            (m.positions.len() - 1) as u32
        })
    };
    let n = n as i32;
    // For each axis and side, a grid (u, v) on the face; winding chosen so normals point out.
    for axis in 0..3 {
        for side in [0, n] {
            let (ua, va) = ((axis + 1) % 3, (axis + 2) % 3);
            for i in 0..n {
                for j in 0..n {
                    let mk = |u: i32, v: i32| {
                        let mut g = [0; 3];
                        g[axis] = side;
                        g[ua] = u;
                        g[va] = v;
                        g
                    };
                    let q = [mk(i, j), mk(i + 1, j), mk(i + 1, j + 1), mk(i, j + 1)];
                    let q: Vec<u32> = q.iter().map(|&g| vid(g, &mut m)).collect();
                    // (ua, va, axis) is right-handed, so CCW in (u, v) faces +axis.
                    if side == n {
                        m.triangles.push([q[0], q[1], q[2]]);
                        m.triangles.push([q[0], q[2], q[3]]);
                    } else {
                        m.triangles.push([q[0], q[2], q[1]]);
                        m.triangles.push([q[0], q[3], q[2]]);
                    }
                }
            }
        }
    }
    m
}

/// Unique undirected edges of a mesh, with the triangles using each.
pub fn edges(mesh: &Mesh) -> Vec<((u32, u32), Vec<u32>)> {
    use std::collections::BTreeMap;
    let mut map: BTreeMap<(u32, u32), Vec<u32>> = BTreeMap::new();
    for (i, t) in mesh.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            map.entry((a.min(b), a.max(b))).or_default().push(i as u32);
        }
    }
    map.into_iter().collect()
}
