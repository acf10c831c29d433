//! Generated stress scenes (DESIGN §7): built-ins named `stress:KIND[:PARAM]` that
//! try to break the intersection test, the accel backends, ray offsetting and the shading
//! arithmetic. Each has a camera and light, so it also renders, and a [`StressInfo`] naming
//! its closed meshes and regions known to lie inside them (for the leak test).
//!
//! | spec | what it stresses |
//! |---|---|
//! | `stress:room` | the baseline: a 100-unit room, area light, a closed sphere and box |
//! | `stress:offset:D` | the room translated by (D, D, D): ULP sizes of 1e-2 (1e5) to 1 (1e7) |
//! | `stress:scale:S` | the room scaled by S (1e-4: a 0.01-unit room; 1e4: a 1e6-unit room) |
//! | `stress:needles` | the room plus needle triangles (aspect up to 1e7) and degenerate ones |
//! | `stress:zfight:N` | the room plus N coplanar overlapping triangles (ties between prims) |
//! | `stress:grazing` | closed grid boxes (exact shared edges), one rotated; grazing camera |
//! | `stress:closed-mesh` | icosphere, fine UV sphere (sliver poles), torus, grid box |
//! | `stress:huge-tiny` | 2e6-unit triangles beside 5000 triangles of size 1e-3 |
//! | `stress:tiny-light` | an emitter of area 1e-8 and radiance 1e12, a point light 1e-3 off a wall |
//! | `stress:nested-glass` | nested dielectric spheres, two glass cubes sharing a face |
//! | `stress:big:N` | about N triangles: a ground plane and a field of 80-triangle spheres |
//!
//! Everything is deterministic (fixed seeds): the same spec gives the same scene.

use std::collections::HashMap;

use glam::{Affine3A, DVec3, Mat3, Quat};

use crate::{Camera, Geometry, Material, MaterialKind, ObjectInfo, PointLight, Scene};
use crate::{SceneError, Vec3};

/// The suite `rayflow stress` runs by default (the big scene at a size CI can afford).
pub const STRESS_SUITE: &[&str] = &[
    "stress:room",
    "stress:offset:1e5",
    "stress:offset:1e7",
    "stress:scale:1e-4",
    "stress:scale:1e4",
    "stress:needles",
    "stress:zfight:5000",
    "stress:grazing",
    "stress:closed-mesh",
    "stress:huge-tiny",
    "stress:tiny-light",
    "stress:nested-glass",
    "stress:big:200000",
];

/// A region known to lie strictly inside a closed mesh: rays from it must first hit one of
/// the mesh's `objects` (or something inside the mesh), else they leaked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Region {
    Ball {
        center: Vec3,
        radius: f32,
    },
    /// An oriented box: `|dot(p - center, axes[k])| < half[k]` for every k.
    Box {
        center: Vec3,
        axes: [Vec3; 3],
        half: Vec3,
    },
}

impl Region {
    /// Whether `p` lies strictly inside.
    pub fn contains(&self, p: Vec3) -> bool {
        match *self {
            Region::Ball { center, radius } => (p - center).length_squared() < radius * radius,
            Region::Box { center, axes, half } => {
                let d = p - center;
                (0..3).all(|k| d.dot(axes[k]).abs() < half[k])
            }
        }
    }
}

/// A closed mesh of a stress scene.
#[derive(Clone, Debug, PartialEq)]
pub struct ClosedMesh {
    pub name: String,
    /// Objects a ray from inside may hit first: the mesh itself and whatever lies inside it.
    pub objects: Vec<u32>,
    /// The object whose triangles form the closed surface.
    pub surface: u32,
    pub regions: Vec<Region>,
}

/// What the stress runner needs to know beyond the scene.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StressInfo {
    pub closed: Vec<ClosedMesh>,
    /// One line: what the scene stresses.
    pub about: String,
}

/// A stress scene by spec (`stress:...`).
pub fn stress_scene(spec: &str) -> Result<Scene, SceneError> {
    stress_scene_info(spec).map(|(s, _)| s)
}

/// A stress scene by spec, with its closed meshes.
pub fn stress_scene_info(spec: &str) -> Result<(Scene, StressInfo), SceneError> {
    let usage = "known: stress:room, stress:offset:D, stress:scale:S, stress:needles, \
                 stress:zfight:N, stress:grazing, stress:closed-mesh, stress:huge-tiny, \
                 stress:tiny-light, stress:nested-glass, stress:big:N";
    let rest = spec
        .strip_prefix("stress:")
        .ok_or_else(|| SceneError::file(spec, format!("not a stress scene ({usage})")))?;
    let (kind, arg) = match rest.split_once(':') {
        Some((k, a)) => (k, Some(a)),
        None => (rest, None),
    };
    let no_arg = |b: Builder| -> Result<Builder, SceneError> {
        match arg {
            None => Ok(b),
            Some(_) => Err(SceneError::file(
                spec,
                format!("stress:{kind} takes no parameter"),
            )),
        }
    };
    let b = match kind {
        "room" => no_arg(room_scene())?,
        "offset" => {
            let d = number(spec, arg, "offset D", 1e5)?;
            if d.abs() > 1e8 {
                return Err(SceneError::file(
                    spec,
                    format!("offset {d} is beyond 1e8 (f32 ULP there exceeds the room)"),
                ));
            }
            let mut b = room_scene();
            b.transform(Affine3A::from_translation(Vec3::splat(d)));
            b
        }
        "scale" => {
            let s = number(spec, arg, "scale S", 1e-4)?;
            if !(1e-6..=1e6).contains(&s) {
                return Err(SceneError::file(
                    spec,
                    format!("scale {s} must be in [1e-6, 1e6]"),
                ));
            }
            let mut b = room_scene();
            b.transform(Affine3A::from_scale(Vec3::splat(s)));
            b
        }
        "needles" => no_arg(needles_scene())?,
        "zfight" => {
            let n = count(spec, arg, "triangle count N", 5000, 1, 2_000_000)?;
            zfight_scene(n)
        }
        "grazing" => no_arg(grazing_scene())?,
        "closed-mesh" => no_arg(closed_mesh_scene())?,
        "huge-tiny" => no_arg(huge_tiny_scene())?,
        "tiny-light" => no_arg(tiny_light_scene())?,
        "nested-glass" => no_arg(nested_glass_scene())?,
        "big" => {
            let n = count(spec, arg, "triangle count N", 1_000_000, 100, 100_000_000)?;
            big_scene(n)
        }
        _ => {
            return Err(SceneError::file(
                spec,
                format!("unknown stress scene '{kind}' ({usage})"),
            ))
        }
    };
    b.finish(spec)
}

/// The size of `stress:big:N` without generating it (None for any other spec, or a bad N).
pub fn known_size(spec: &str) -> Option<crate::SceneSize> {
    let arg = spec.strip_prefix("stress:big")?;
    let arg = match arg {
        "" => None,
        a => Some(a.strip_prefix(':')?),
    };
    let n = count(spec, arg, "triangle count N", 1_000_000, 100, 100_000_000).ok()?;
    let spheres = big_sphere_count(n) as u64;
    Some(crate::SceneSize {
        triangles: spheres * BIG_SPHERE_TRIS as u64 + 4,
        emissive_triangles: 2,
        materials: 2 + BIG_SPHERE_MATERIALS as u64,
        ..Default::default()
    })
}

fn number(spec: &str, arg: Option<&str>, what: &str, default: f32) -> Result<f32, SceneError> {
    match arg {
        None => Ok(default),
        Some(t) => t
            .trim()
            .parse::<f32>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| SceneError::file(spec, format!("bad {what} '{t}'"))),
    }
}

fn count(
    spec: &str,
    arg: Option<&str>,
    what: &str,
    default: usize,
    lo: usize,
    hi: usize,
) -> Result<usize, SceneError> {
    let n = match arg {
        None => default,
        Some(t) => {
            // Accept 1e7 as well as 10000000.
            let x: f64 = t
                .trim()
                .parse()
                .map_err(|_| SceneError::file(spec, format!("bad {what} '{t}'")))?;
            if !(x.is_finite() && x >= 0.0 && x.fract() == 0.0) {
                return Err(SceneError::file(spec, format!("bad {what} '{t}'")));
            }
            x as usize
        }
    };
    if !(lo..=hi).contains(&n) {
        return Err(SceneError::file(
            spec,
            format!("{what} {n} must be in {lo}..={hi}"),
        ));
    }
    Ok(n)
}

/// PCG32: the deterministic generator of the stress scenes (and of the stress rays).
#[derive(Clone, Debug)]
pub struct StressRng(u64);

impl StressRng {
    pub fn new(seed: u64) -> StressRng {
        let mut r = StressRng(
            seed.wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407),
        );
        r.next_u32();
        r
    }
    pub fn next_u32(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let x = (((old >> 18) ^ old) >> 27) as u32;
        x.rotate_right((old >> 59) as u32)
    }
    /// Uniform in [0, 1).
    pub fn f(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16777216.0)
    }
    pub fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * self.f()
    }
    /// Uniform in 0..n (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u32() as u64 * n as u64) >> 32) as usize
    }
    /// A uniform unit vector.
    pub fn unit(&mut self) -> Vec3 {
        let z = self.range(-1.0, 1.0);
        let phi = self.range(0.0, std::f32::consts::TAU);
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }
    pub fn in_box(&mut self, lo: Vec3, hi: Vec3) -> Vec3 {
        Vec3::new(
            self.range(lo.x, hi.x),
            self.range(lo.y, hi.y),
            self.range(lo.z, hi.z),
        )
    }
}

/// A closed mesh still to be described: its interior region is computed in `finish`, from
/// the final (transformed, rounded) vertices.
struct PendingClosed {
    name: String,
    objects: Vec<u32>,
    surface: u32,
    centers: Vec<Vec3>,
    boxes: Vec<Region>,
}

/// Accumulates meshes, materials and objects.
struct Builder {
    geometry: Geometry,
    materials: Vec<Material>,
    objects: Vec<ObjectInfo>,
    closed: Vec<PendingClosed>,
    point_lights: Vec<PointLight>,
    camera: Camera,
    film: (u32, u32),
    about: String,
}

impl Builder {
    fn new(about: &str, camera: Camera) -> Builder {
        Builder {
            geometry: Geometry::default(),
            materials: Vec::new(),
            objects: Vec::new(),
            closed: Vec::new(),
            point_lights: Vec::new(),
            camera,
            film: (256, 256),
            about: about.to_string(),
        }
    }

    fn material(&mut self, m: Material) -> u32 {
        self.materials.push(m);
        (self.materials.len() - 1) as u32
    }

    fn object(&mut self, name: &str) -> u32 {
        self.objects.push(ObjectInfo {
            name: name.to_string(),
            source: "builtin".into(),
        });
        (self.objects.len() - 1) as u32
    }

    /// Add a mesh as a new object; returns its object id.
    fn mesh(&mut self, name: &str, positions: Vec<Vec3>, tris: Vec<[u32; 3]>, mat: u32) -> u32 {
        let obj = self.object(name);
        self.mesh_into(obj, positions, tris, mat);
        obj
    }

    /// Add a mesh to an existing object.
    fn mesh_into(&mut self, obj: u32, positions: Vec<Vec3>, tris: Vec<[u32; 3]>, mat: u32) {
        self.geometry.append(
            Geometry::from_mesh(positions, Vec::new(), tris, 0, 0),
            mat,
            obj,
        );
    }

    /// An n×n grid of quads over the parallelogram `corner + [0,1]·e1 + [0,1]·e2`, front
    /// face along `e1 × e2`, shared vertices.
    fn grid_quad(&mut self, name: &str, corner: Vec3, e1: Vec3, e2: Vec3, n: u32, mat: u32) -> u32 {
        let mut positions = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                positions.push(corner + e1 * (i as f32 / n as f32) + e2 * (j as f32 / n as f32));
            }
        }
        let id = |i: u32, j: u32| j * (n + 1) + i;
        let mut tris = Vec::new();
        for j in 0..n {
            for i in 0..n {
                tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        self.mesh(name, positions, tris, mat)
    }

    fn closed(&mut self, name: &str, objects: &[u32], centers: &[Vec3], boxes: &[Region]) {
        self.closed.push(PendingClosed {
            name: name.to_string(),
            objects: objects.to_vec(),
            surface: objects[0],
            centers: centers.to_vec(),
            boxes: boxes.to_vec(),
        });
    }

    /// Apply `m` (a similarity: scale, rotation, translation) to geometry, camera, lights
    /// and the pending interior regions.
    fn transform(&mut self, m: Affine3A) {
        self.geometry.transform(m);
        let s = Mat3::from(m.matrix3).determinant().abs().cbrt();
        let c = &mut self.camera;
        c.eye = m.transform_point3(c.eye);
        c.target = m.transform_point3(c.target);
        c.up = m.transform_vector3(c.up).normalize();
        c.focus_distance = (c.target - c.eye).length();
        for l in &mut self.point_lights {
            l.position = m.transform_point3(l.position);
            // Intensity (W/sr) scales with area for the same look: keep the irradiance.
            l.intensity *= s * s;
        }
        for p in &mut self.closed {
            for c in &mut p.centers {
                *c = m.transform_point3(*c);
            }
            for r in &mut p.boxes {
                if let Region::Box { center, axes, half } = r {
                    *center = m.transform_point3(*center);
                    for a in axes.iter_mut() {
                        *a = m.transform_vector3(*a).normalize();
                    }
                    *half *= s;
                }
            }
        }
    }

    fn finish(self, spec: &str) -> Result<(Scene, StressInfo), SceneError> {
        let scene = Scene {
            name: spec.to_string(),
            camera: self.camera,
            width: self.film.0,
            height: self.film.1,
            geometry: self.geometry,
            materials: self.materials,
            objects: self.objects,
            point_lights: self.point_lights,
            spot_lights: Vec::new(),
            directional_lights: Vec::new(),
            warnings: Vec::new(),
            environment: None,
            textures: Vec::new(),
        };
        scene.validate()?;
        let closed = self
            .closed
            .into_iter()
            .map(|p| {
                // Shrink boxes by a few ULPs of their coordinates: an f32 point sampled
                // inside must not round onto the surface.
                let mut regions: Vec<Region> = p
                    .boxes
                    .into_iter()
                    .map(|r| match r {
                        Region::Box { center, axes, half } => {
                            let m = (center.abs() + half).max_element();
                            let ulp = f32::from_bits(m.to_bits() + 1) - m;
                            Region::Box {
                                center,
                                axes,
                                half: (half - Vec3::splat(4.0 * ulp)).max(Vec3::ZERO),
                            }
                        }
                        ball => ball,
                    })
                    .collect();
                for c in p.centers {
                    regions.push(inscribed_ball(&scene, p.surface, c));
                }
                ClosedMesh {
                    name: p.name,
                    objects: p.objects,
                    surface: p.surface,
                    regions,
                }
            })
            .collect();
        Ok((
            scene,
            StressInfo {
                closed,
                about: self.about,
            },
        ))
    }
}

/// A ball around `center` inside the closed surface `object`: its radius is the distance
/// from `center` to the nearest triangle of that surface (so no segment from the centre to
/// a point of the ball crosses the surface; the centre must be inside), less the rounding of
/// an f32 point there.
fn inscribed_ball(scene: &Scene, object: u32, center: Vec3) -> Region {
    let g = &scene.geometry;
    let c = center.as_dvec3();
    let mut d = f64::INFINITY;
    for (i, &o) in g.tri_object.iter().enumerate() {
        if o == object {
            let [a, b, e] = scene.triangle(i).map(|v| v.as_dvec3());
            d = d.min(point_triangle_distance(c, a, b, e));
        }
    }
    let ulp = {
        let m = center.abs().max_element().max(f32::MIN_POSITIVE);
        f32::from_bits(m.to_bits() + 1) - m
    };
    let radius = ((d * (1.0 - 1e-4)) as f32 - 8.0 * ulp).max(0.0);
    Region::Ball { center, radius }
}

/// Distance from `p` to the triangle `abc` (Ericson, Real-Time Collision Detection 5.1.5).
fn point_triangle_distance(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).length();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).length();
    }
    let denom = 1.0 / (va + vb + vc);
    if !denom.is_finite() {
        // Degenerate triangle: the nearest of its vertices is an upper bound that is safe
        // only if it is also checked against the edges above, which it was.
        return ap.length().min(bp.length()).min(cp.length());
    }
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).length()
}

// ---------------------------------------------------------------------------------------
// Generated meshes.

/// An icosphere: the icosahedron subdivided `levels` times, vertices shared (midpoints
/// cached), counter-clockwise faces outward; 20·4^levels triangles.
pub fn icosphere(center: Vec3, radius: f32, levels: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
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
    for _ in 0..levels {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut midpoint = |a: u32, b: u32, v: &mut Vec<Vec3>| -> u32 {
            let key = (a.min(b), a.max(b));
            *mid.entry(key).or_insert_with(|| {
                v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                (v.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(f.len() * 4);
        for [a, b, c] in f {
            let ab = midpoint(a, b, &mut v);
            let bc = midpoint(b, c, &mut v);
            let ca = midpoint(c, a, &mut v);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = next;
    }
    (v.into_iter().map(|p| center + p * radius).collect(), f)
}

/// A torus around the y axis through `center`: `major` radius of the ring, `minor` of the
/// tube, `su` segments around the ring and `sv` around the tube, shared vertices.
pub fn torus(center: Vec3, major: f32, minor: f32, su: u32, sv: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::with_capacity((su * sv) as usize);
    for i in 0..su {
        let (s, c) = (std::f32::consts::TAU * i as f32 / su as f32).sin_cos();
        for j in 0..sv {
            let (sn, cs) = (std::f32::consts::TAU * j as f32 / sv as f32).sin_cos();
            let r = major + minor * cs;
            p.push(center + Vec3::new(r * c, minor * sn, r * s));
        }
    }
    let id = |i: u32, j: u32| (i % su) * sv + (j % sv);
    let mut t = Vec::with_capacity((2 * su * sv) as usize);
    for i in 0..su {
        for j in 0..sv {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            t.push([a, c, b]);
            t.push([a, d, c]);
        }
    }
    (p, t)
}

/// A closed box whose six faces are n×n grids sharing their vertices exactly (every
/// lattice point on the surface computed once), rotated by `rot` about its centre;
/// counter-clockwise faces outward.
pub fn grid_box(lo: Vec3, hi: Vec3, n: u32, rot: Quat) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let center = (lo + hi) * 0.5;
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut positions = Vec::new();
    let mut vertex = |l: [u32; 3], positions: &mut Vec<Vec3>| -> u32 {
        *index.entry(l).or_insert_with(|| {
            let f = Vec3::new(l[0] as f32, l[1] as f32, l[2] as f32) / n as f32;
            let local = lo + (hi - lo) * f;
            positions.push(center + rot * (local - center));
            (positions.len() - 1) as u32
        })
    };
    let mut tris = Vec::new();
    for axis in 0..3 {
        for side in [0u32, n] {
            let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
            for a in 0..n {
                for b in 0..n {
                    let lat = |da: u32, db: u32| {
                        let mut l = [0u32; 3];
                        l[axis] = side;
                        l[u] = a + da;
                        l[w] = b + db;
                        l
                    };
                    let q = [lat(0, 0), lat(1, 0), lat(1, 1), lat(0, 1)];
                    let q = q.map(|l| vertex(l, &mut positions));
                    // (u, w, axis) is right-handed: u × w = +axis, so this cycle faces +axis.
                    let q = if side == n {
                        q
                    } else {
                        [q[0], q[3], q[2], q[1]]
                    };
                    tris.push([q[0], q[1], q[2]]);
                    tris.push([q[0], q[2], q[3]]);
                }
            }
        }
    }
    (positions, tris)
}

// ---------------------------------------------------------------------------------------
// The scenes.

const ROOM: f32 = 100.0;

fn white() -> Material {
    Material::diffuse("white", Vec3::splat(0.75))
}

fn emitter(name: &str, radiance: Vec3) -> Material {
    let mut m = Material::diffuse(name, Vec3::ZERO);
    m.ke = radiance;
    m
}

fn glossy(name: &str, kd: Vec3) -> Material {
    Material::new(
        name,
        MaterialKind::Glossy,
        kd,
        Vec3::splat(0.3),
        100.0,
        Vec3::ZERO,
        1.5,
    )
}

fn glass(name: &str, ior: f32) -> Material {
    Material::new(
        name,
        MaterialKind::Dielectric,
        Vec3::ZERO,
        Vec3::ONE,
        1.0,
        Vec3::ZERO,
        ior,
    )
}

fn room_camera() -> Camera {
    Camera::look_at(
        Vec3::new(50.0, 50.0, 240.0),
        Vec3::new(50.0, 40.0, 50.0),
        Vec3::Y,
        38.0,
    )
}

/// Five walls of a 100-unit room open towards +z (4×4 grids, front faces inward) and,
/// with `light`, a 24×24 area light under the ceiling.
fn room_walls(b: &mut Builder, light: bool) {
    let w = b.material(white());
    let red = b.material(Material::diffuse("red", Vec3::new(0.63, 0.065, 0.05)));
    let green = b.material(Material::diffuse("green", Vec3::new(0.14, 0.45, 0.09)));
    let (x, y, z) = (Vec3::X * ROOM, Vec3::Y * ROOM, Vec3::Z * ROOM);
    b.grid_quad("floor", Vec3::ZERO, z, x, 4, w);
    b.grid_quad("ceiling", y, x, z, 4, w);
    b.grid_quad("back", Vec3::ZERO, x, y, 4, w);
    b.grid_quad("left", Vec3::ZERO, y, z, 4, red);
    b.grid_quad("right", x, z, y, 4, green);
    if light {
        let l = b.material(emitter("light", Vec3::splat(15.0)));
        b.grid_quad(
            "light",
            Vec3::new(38.0, 98.0, 38.0),
            Vec3::X * 24.0,
            Vec3::Z * 24.0,
            1,
            l,
        );
    }
}

/// The room's closed sphere and box (kept clear of the walls, so rays from inside them
/// have no ties with the floor).
fn room_contents(b: &mut Builder) {
    let m = b.material(Material::diffuse("sphere", Vec3::new(0.7, 0.7, 0.5)));
    let c = Vec3::new(30.0, 21.0, 40.0);
    let (p, t) = crate::uv_sphere(c, 20.0, 32, 16, false);
    let s = b.mesh("sphere", p, t, m);
    b.closed("sphere", &[s], &[c], &[]);
    let g = b.material(glossy("box", Vec3::new(0.3, 0.4, 0.7)));
    let (lo, hi) = (Vec3::new(55.0, 1.0, 50.0), Vec3::new(80.0, 31.0, 75.0));
    let (p, t) = crate::box_mesh(lo, hi);
    let o = b.mesh("box", p, t, g);
    let center = (lo + hi) * 0.5;
    b.closed(
        "box",
        &[o],
        &[center],
        &[Region::Box {
            center,
            axes: [Vec3::X, Vec3::Y, Vec3::Z],
            half: (hi - lo) * 0.5 * (1.0 - 1e-6),
        }],
    );
}

fn room_scene() -> Builder {
    let mut b = Builder::new(
        "100-unit room, area light, closed sphere and box",
        room_camera(),
    );
    room_walls(&mut b, true);
    room_contents(&mut b);
    b
}

fn needles_scene() -> Builder {
    let mut b = room_scene();
    b.about = "room + 1500 needles (width down to 0 and 1e-7 of their length) + 500 \
               degenerate triangles (repeated index, collinear, a point)"
        .into();
    let mirror = b.material(Material::new(
        "needle",
        MaterialKind::Mirror,
        Vec3::ZERO,
        Vec3::splat(0.9),
        1.0,
        Vec3::ZERO,
        1.5,
    ));
    let mut rng = StressRng::new(11);
    let hub = Vec3::new(50.0, 70.0, 50.0);
    let mut p = Vec::new();
    let mut t = Vec::new();
    for i in 0..1500u32 {
        let dir = rng.unit();
        let side = dir.any_orthonormal_vector();
        let len = rng.range(5.0, 25.0);
        // Widths from exactly zero through a few ULPs to 1e-3 of the length.
        let width = match i % 4 {
            0 => 0.0,
            1 => len * 1e-7,
            2 => len * 1e-5,
            _ => len * 1e-3,
        };
        let a = hub + rng.unit() * 2.0;
        let base = p.len() as u32;
        p.extend([a, a + dir * len, a + dir * len + side * width]);
        t.push([base, base + 1, base + 2]);
    }
    for i in 0..500u32 {
        let a = hub + rng.unit() * 20.0;
        let c = a + rng.unit() * rng.range(0.1, 10.0);
        let base = p.len() as u32;
        match i % 3 {
            0 => {
                p.extend([a, c]);
                t.push([base, base, base + 1]); // repeated index
            }
            1 => {
                p.extend([a, (a + c) * 0.5, c]);
                t.push([base, base + 1, base + 2]); // collinear
            }
            _ => {
                p.push(a);
                t.push([base, base, base]); // a point
            }
        }
    }
    b.mesh("needles", p, t, mirror);
    b
}

fn zfight_scene(n: usize) -> Builder {
    let mut b = room_scene();
    b.about = format!(
        "room + {n} coplanar overlapping triangles: half in the floor plane y = 0, a quarter \
         in the wall x = 100, a quarter in a tilted plane; every 10th an exact duplicate"
    );
    let palette = [
        Vec3::new(0.8, 0.2, 0.2),
        Vec3::new(0.2, 0.8, 0.2),
        Vec3::new(0.2, 0.2, 0.8),
        Vec3::new(0.8, 0.8, 0.2),
    ];
    let mats: Vec<u32> = palette
        .iter()
        .enumerate()
        .map(|(i, &c)| b.material(Material::diffuse(format!("zfight{i}"), c)))
        .collect();
    let mut rng = StressRng::new(12);
    let normal = Vec3::new(1.0, 2.0, 3.0).normalize();
    let (t1, t2) = normal.any_orthonormal_pair();
    let p0 = Vec3::new(50.0, 70.0, 50.0);
    let mut per_mat: Vec<(Vec<Vec3>, Vec<[u32; 3]>)> = vec![Default::default(); mats.len()];
    let mut last = [Vec3::ZERO; 3];
    for i in 0..n {
        let tri = if i % 10 == 9 {
            last
        } else {
            let region = i % 4;
            let mut v = || match region {
                0 | 1 => Vec3::new(rng.range(5.0, 95.0), 0.0, rng.range(5.0, 95.0)),
                2 => Vec3::new(ROOM, rng.range(5.0, 95.0), rng.range(5.0, 95.0)),
                _ => p0 + t1 * rng.range(-15.0, 15.0) + t2 * rng.range(-15.0, 15.0),
            };
            [v(), v(), v()]
        };
        last = tri;
        let (p, t) = &mut per_mat[i % mats.len()];
        let base = p.len() as u32;
        p.extend(tri);
        t.push([base, base + 1, base + 2]);
    }
    let obj = b.object("zfight");
    for ((p, t), &m) in per_mat.into_iter().zip(&mats) {
        b.mesh_into(obj, p, t, m);
    }
    b
}

fn grazing_scene() -> Builder {
    let camera = Camera::look_at(
        Vec3::new(50.0, 31.02, 240.0),
        Vec3::new(50.0, 31.0, 50.0),
        Vec3::Y,
        38.0,
    );
    let mut b = Builder::new(
        "closed 32x32-grid box (exact shared edges) seen at a grazing angle, and a rotated \
         24x24-grid box",
        camera,
    );
    room_walls(&mut b, true);
    let m = b.material(Material::diffuse("gridbox", Vec3::new(0.6, 0.6, 0.6)));
    let (lo, hi) = (Vec3::new(20.0, 1.0, 20.0), Vec3::new(80.0, 31.0, 80.0));
    let (p, t) = grid_box(lo, hi, 32, Quat::IDENTITY);
    let o = b.mesh("gridbox", p, t, m);
    let c = (lo + hi) * 0.5;
    let boxed = |c: Vec3, axes: [Vec3; 3], half: Vec3| Region::Box {
        center: c,
        axes,
        half: half - Vec3::splat(half.max_element() * 1e-6),
    };
    b.closed(
        "gridbox",
        &[o],
        &[c],
        &[boxed(c, [Vec3::X, Vec3::Y, Vec3::Z], (hi - lo) * 0.5)],
    );
    let rot = Quat::from_euler(
        glam::EulerRot::XYZ,
        25f32.to_radians(),
        35f32.to_radians(),
        15f32.to_radians(),
    );
    let (lo, hi) = (Vec3::new(40.0, 55.0, 40.0), Vec3::new(60.0, 75.0, 60.0));
    let (p, t) = grid_box(lo, hi, 24, rot);
    let m2 = b.material(glossy("rotated", Vec3::new(0.5, 0.3, 0.2)));
    let o = b.mesh("rotated gridbox", p, t, m2);
    let c = (lo + hi) * 0.5;
    b.closed(
        "rotated gridbox",
        &[o],
        &[c],
        &[boxed(
            c,
            [rot * Vec3::X, rot * Vec3::Y, rot * Vec3::Z],
            (hi - lo) * 0.5 * (1.0 - 1e-5),
        )],
    );
    b
}

fn closed_mesh_scene() -> Builder {
    let mut b = Builder::new(
        "closed meshes with shared edges: icosphere (5120), UV sphere 96x48 (sliver poles), \
         torus, 16x16-grid box",
        room_camera(),
    );
    room_walls(&mut b, true);
    let m = b.material(Material::diffuse("closed", Vec3::new(0.6, 0.5, 0.4)));
    let c = Vec3::new(25.0, 17.0, 30.0);
    let (p, t) = icosphere(c, 15.0, 4);
    let o = b.mesh("icosphere", p, t, m);
    b.closed("icosphere", &[o], &[c], &[]);
    let c = Vec3::new(75.0, 16.0, 30.0);
    let (p, t) = crate::uv_sphere(c, 14.0, 96, 48, false);
    let o = b.mesh("uv sphere", p, t, m);
    // A second ball near the north pole, where the triangles are slivers.
    b.closed("uv sphere", &[o], &[c, c + Vec3::Y * 10.0], &[]);
    let c = Vec3::new(30.0, 6.0, 72.0);
    let (p, t) = torus(c, 14.0, 5.0, 64, 32);
    let o = b.mesh("torus", p, t, m);
    let tube: Vec<Vec3> = (0..16)
        .map(|i| {
            let (s, co) = (std::f32::consts::TAU * i as f32 / 16.0).sin_cos();
            c + Vec3::new(14.0 * co, 0.0, 14.0 * s)
        })
        .collect();
    b.closed("torus", &[o], &tube, &[]);
    let (lo, hi) = (Vec3::new(58.0, 1.0, 60.0), Vec3::new(86.0, 29.0, 88.0));
    let (p, t) = grid_box(lo, hi, 16, Quat::IDENTITY);
    let o = b.mesh("gridbox", p, t, m);
    let c = (lo + hi) * 0.5;
    b.closed(
        "gridbox",
        &[o],
        &[c],
        &[Region::Box {
            center: c,
            axes: [Vec3::X, Vec3::Y, Vec3::Z],
            half: (hi - lo) * 0.5 * (1.0 - 1e-6),
        }],
    );
    b
}

fn huge_tiny_scene() -> Builder {
    let camera = Camera::look_at(
        Vec3::new(0.0, 2.0, 6.0),
        Vec3::new(0.0, 1.5, 0.0),
        Vec3::Y,
        40.0,
    );
    let mut b = Builder::new(
        "a ground triangle 2e6 across and a back wall 2e6 across beside 5000 triangles of \
         size 1e-3, a closed sphere of radius 0.01 and one of radius 1",
        camera,
    );
    let w = b.material(white());
    let big = 1e6;
    b.mesh(
        "huge ground",
        vec![
            Vec3::new(-big, 0.0, -big),
            Vec3::new(0.0, 0.0, big),
            Vec3::new(big, 0.0, -big),
        ],
        vec![[0, 1, 2]],
        w,
    );
    b.mesh(
        "huge wall",
        vec![
            Vec3::new(-big, -big, -5.0),
            Vec3::new(big, -big, -5.0),
            Vec3::new(0.0, big, -5.0),
        ],
        vec![[0, 1, 2]],
        w,
    );
    let dust = b.material(glossy("dust", Vec3::new(0.8, 0.5, 0.2)));
    let mut rng = StressRng::new(13);
    let mut p = Vec::new();
    let mut t = Vec::new();
    for _ in 0..5000 {
        let c = rng.in_box(Vec3::new(-1.0, 0.5, -1.0), Vec3::new(1.0, 2.5, 1.0));
        let base = p.len() as u32;
        for _ in 0..3 {
            p.push(c + rng.unit() * 5e-4);
        }
        t.push([base, base + 1, base + 2]);
    }
    b.mesh("tiny dust", p, t, dust);
    let s = b.material(Material::diffuse("spheres", Vec3::new(0.3, 0.6, 0.8)));
    let c = Vec3::new(-1.5, 3.0, 0.0);
    let (p, t) = crate::uv_sphere(c, 0.01, 16, 8, false);
    let o = b.mesh("tiny sphere", p, t, s);
    b.closed("tiny sphere", &[o], &[c], &[]);
    // Clear of the ground (a pole touching it would tie with the ground, not leak).
    let c = Vec3::new(2.5, 1.2, 0.0);
    let (p, t) = crate::uv_sphere(c, 1.0, 32, 16, false);
    let o = b.mesh("sphere", p, t, s);
    b.closed("sphere", &[o], &[c], &[]);
    let l = b.material(emitter("light", Vec3::splat(10.0)));
    b.grid_quad(
        "light",
        Vec3::new(-2.0, 8.0, -2.0),
        Vec3::X * 4.0,
        Vec3::Z * 4.0,
        1,
        l,
    );
    b
}

fn tiny_light_scene() -> Builder {
    let mut b = Builder::new(
        "room lit only by an emitter of area 1e-8 with radiance 1e12 and a point light of \
         1e5 W/sr 1e-3 off the left wall",
        room_camera(),
    );
    room_walls(&mut b, false);
    room_contents(&mut b);
    let l = b.material(emitter("tiny light", Vec3::splat(1e12)));
    b.grid_quad(
        "tiny light",
        Vec3::new(50.0, 80.0, 50.0),
        Vec3::X * 1e-4,
        Vec3::Z * 1e-4,
        1,
        l,
    );
    b.point_lights.push(PointLight {
        position: Vec3::new(1e-3, 50.0, 50.0),
        intensity: Vec3::splat(1e5),
    });
    b
}

fn nested_glass_scene() -> Builder {
    let mut b = Builder::new(
        "nested dielectric spheres (ior 1.5 > 1.33 > 1.0), two glass cubes sharing a face, a \
         glass sphere sunk into the floor",
        room_camera(),
    );
    room_walls(&mut b, true);
    let c = Vec3::new(50.0, 30.0, 50.0);
    let mut ids = Vec::new();
    for (r, ior) in [(25.0, 1.5), (17.0, 1.33), (9.0, 1.0)] {
        let m = b.material(glass(&format!("glass{ior}"), ior));
        let (p, t) = crate::uv_sphere(c, r, 48, 24, false);
        ids.push(b.mesh(&format!("glass sphere r{r}"), p, t, m));
    }
    b.closed("outer sphere", &ids, &[c], &[]);
    b.closed("middle sphere", &ids[1..], &[c], &[]);
    b.closed("inner sphere", &ids[2..], &[c], &[]);
    let m = b.material(glass("cube glass", 1.5));
    let (p, t) = crate::box_mesh(Vec3::new(10.0, 1.0, 77.0), Vec3::new(25.0, 16.0, 92.0));
    let a = b.mesh("glass cube a", p, t, m);
    let (p, t) = crate::box_mesh(Vec3::new(25.0, 1.0, 77.0), Vec3::new(40.0, 16.0, 92.0));
    let cube_b = b.mesh("glass cube b", p, t, m);
    b.closed(
        "glass cube a",
        &[a, cube_b],
        &[Vec3::new(17.5, 8.5, 84.5)],
        &[],
    );
    b.closed(
        "glass cube b",
        &[cube_b, a],
        &[Vec3::new(32.5, 8.5, 84.5)],
        &[],
    );
    let m = b.material(glass("sunk", 1.5));
    let (p, t) = crate::uv_sphere(Vec3::new(82.0, 4.0, 80.0), 12.0, 32, 16, false);
    b.mesh("sunk glass sphere", p, t, m);
    b
}

/// Triangles of a sphere of `stress:big` (uv_sphere(8, 6)).
const BIG_SPHERE_TRIS: usize = 80;
/// Sphere materials of `stress:big` (beside the ground's and the sky light's).
const BIG_SPHERE_MATERIALS: usize = 6;

/// Spheres of `stress:big:n`.
fn big_sphere_count(n: usize) -> usize {
    ((n.saturating_sub(2)) / BIG_SPHERE_TRIS).max(1)
}

/// About `n` triangles: a ground quad and `(n - 2) / 80` spheres of 80 triangles on a
/// jittered grid (16 of them, spread over the field, are their own objects and leak probes).
fn big_scene(n: usize) -> Builder {
    const SPHERE_TRIS: usize = BIG_SPHERE_TRIS;
    let count = big_sphere_count(n);
    let side = (count as f64).sqrt().ceil() as usize;
    let spacing = 3.0f32;
    let extent = side as f32 * spacing;
    let camera = Camera::look_at(
        Vec3::new(
            -0.05 * extent - 10.0,
            0.08 * extent + 10.0,
            -0.05 * extent - 10.0,
        ),
        Vec3::new(0.5 * extent, 0.0, 0.5 * extent),
        Vec3::Y,
        50.0,
    );
    let mut b = Builder::new(
        &format!(
            "{} triangles: ground + {count} spheres of 80 triangles",
            count * 80 + 4
        ),
        camera,
    );
    let ground = b.material(white());
    b.grid_quad(
        "ground",
        Vec3::new(-10.0, 0.0, -10.0),
        Vec3::Z * (extent + 20.0),
        Vec3::X * (extent + 20.0),
        1,
        ground,
    );
    let light = b.material(emitter("sky light", Vec3::splat(2.0)));
    b.grid_quad(
        "sky light",
        Vec3::new(-10.0, 0.25 * extent + 40.0, -10.0),
        Vec3::X * (extent + 20.0),
        Vec3::Z * (extent + 20.0),
        1,
        light,
    );
    let mats: Vec<u32> = (0..BIG_SPHERE_MATERIALS)
        .map(|i| {
            let c = Vec3::new(0.3 + 0.1 * (i % 3) as f32, 0.3 + 0.2 * (i % 2) as f32, 0.5);
            if i % 3 == 0 {
                b.material(glossy(&format!("sphere{i}"), c))
            } else {
                b.material(Material::diffuse(format!("sphere{i}"), c))
            }
        })
        .collect();
    let (unit_p, unit_t) = crate::uv_sphere(Vec3::ZERO, 1.0, 8, 6, false);
    debug_assert_eq!(unit_t.len(), SPHERE_TRIS);
    let probe_every = (count / 16).max(1);
    let shared = b.object("spheres");
    // Built directly (not through Geometry::append) so 10^7 triangles need no regrowth.
    let mut geometry = std::mem::take(&mut b.geometry);
    let g = &mut geometry;
    g.positions.reserve(count * unit_p.len());
    g.triangles.reserve(count * SPHERE_TRIS);
    g.tri_material.reserve(count * SPHERE_TRIS);
    g.tri_object.reserve(count * SPHERE_TRIS);
    let mut rng = StressRng::new(14);
    let mut probes = Vec::new();
    for k in 0..count {
        let (i, j) = (k % side, k / side);
        let r = rng.range(0.5, 1.4);
        let c = Vec3::new(
            (i as f32 + 0.5) * spacing + rng.range(-0.05, 0.05),
            r + 0.01,
            (j as f32 + 0.5) * spacing + rng.range(-0.05, 0.05),
        );
        let obj = if k % probe_every == 0 && probes.len() < 16 {
            b.objects.push(ObjectInfo {
                name: format!("probe sphere {k}"),
                source: "builtin".into(),
            });
            let o = (b.objects.len() - 1) as u32;
            probes.push((o, c));
            o
        } else {
            shared
        };
        let base = g.positions.len() as u32;
        g.positions.extend(unit_p.iter().map(|&p| c + p * r));
        g.triangles
            .extend(unit_t.iter().map(|t| t.map(|v| v + base)));
        g.tri_material
            .extend(std::iter::repeat_n(mats[k % mats.len()], SPHERE_TRIS));
        g.tri_object.extend(std::iter::repeat_n(obj, SPHERE_TRIS));
    }
    b.geometry = geometry;
    for (o, c) in probes {
        let name = b.objects[o as usize].name.clone();
        b.closed(&name, &[o], &[c], &[]);
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_suite_scene_builds_and_validates() {
        for spec in STRESS_SUITE {
            let (s, info) = stress_scene_info(spec).unwrap_or_else(|e| panic!("{spec}: {e}"));
            assert!(s.geometry.triangle_count() > 0, "{spec}");
            assert!(
                s.materials.iter().any(|m| m.is_emissive()) || !s.point_lights.is_empty(),
                "{spec} has no light"
            );
            for c in &info.closed {
                assert!(!c.regions.is_empty(), "{spec} {}", c.name);
                for r in &c.regions {
                    if let Region::Ball { radius, .. } = r {
                        assert!(*radius > 0.0, "{spec} {}: empty ball", c.name);
                    }
                }
            }
        }
    }

    #[test]
    fn bad_specs_are_clear_errors() {
        for (spec, needle) in [
            ("stress:nope", "unknown stress scene"),
            ("stress:offset:x", "bad offset"),
            ("stress:offset:1e9", "beyond 1e8"),
            ("stress:scale:0", "must be in"),
            ("stress:zfight:-3", "bad triangle count"),
            ("stress:big:12.5", "bad triangle count"),
            ("stress:room:3", "takes no parameter"),
        ] {
            let e = stress_scene(spec).err().unwrap().to_string();
            assert!(e.contains(spec) && e.contains(needle), "{spec}: {e}");
        }
    }

    #[test]
    fn grid_box_is_closed_with_shared_edges() {
        let (p, t) = grid_box(Vec3::ZERO, Vec3::ONE, 4, Quat::IDENTITY);
        assert_eq!(t.len(), 6 * 16 * 2);
        assert_eq!(p.len(), 6 * 25 - 12 * 5 + 8); // faces - shared edges + corners
                                                  // Every edge is used by exactly two triangles, once in each direction.
        let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
        for tri in &t {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
            }
        }
        assert!(edges.values().all(|&v| v == 0));
        // Outward faces: the signed volume is +1.
        let vol: f32 = t
            .iter()
            .map(|tri| {
                let [a, b, c] = tri.map(|i| p[i as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum();
        assert!((vol - 1.0).abs() < 1e-5, "{vol}");
    }

    #[test]
    fn inscribed_ball_is_inside_and_near_the_surface() {
        let (s, info) = stress_scene_info("stress:closed-mesh").unwrap();
        let ico = info.closed.iter().find(|c| c.name == "icosphere").unwrap();
        let Region::Ball { radius, .. } = ico.regions[0] else {
            panic!()
        };
        // An icosphere of radius 15, 4 levels: the faces' planes are within 0.1 % of it.
        assert!(radius < 15.0 && radius > 14.9, "{radius}");
        assert!(s.objects[ico.surface as usize].name == "icosphere");
    }

    #[test]
    fn big_scene_size_is_known_before_it_is_generated() {
        for spec in ["stress:big:20000", "stress:big:1e3", "stress:big:100"] {
            let (s, _) = stress_scene_info(spec).unwrap();
            assert_eq!(known_size(spec), Some(s.size()), "{spec}");
        }
        assert_eq!(known_size("stress:big:12.5"), None);
        assert_eq!(known_size("stress:bigger"), None);
        assert_eq!(known_size("stress:room"), None);
    }

    #[test]
    fn big_scene_has_about_n_triangles() {
        let (s, info) = stress_scene_info("stress:big:20000").unwrap();
        let n = s.geometry.triangle_count();
        assert!((19_000..=20_004).contains(&n), "{n}");
        assert_eq!(info.closed.len(), 16);
    }
}
