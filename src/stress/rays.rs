//! Ray generators of the stress suite, per scene: the mixed set the backends are compared
//! on, the rays from inside closed meshes (leaks), and the rays spawned from surface points
//! (self-intersection, per offset method).

use rayflow_accel::{
    offset_ray_origin, offset_ray_origin_tri, tri_abs_max, Hit, Ray, RaySet, Vec3,
};
use rayflow_kernels::camera::CameraModel;
use rayflow_scenes::stress::{ClosedMesh, Region, StressRng};
use rayflow_scenes::Scene;

/// How a spawned ray's origin leaves the surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum OffsetMethod {
    /// The surface point itself, tmin = 0.
    None,
    /// The point moved by a fixed scene-unit epsilon along the normal.
    Epsilon,
    /// `offset_ray_origin`: the integer-ULP offset scaled by the point's magnitude only (what
    /// `IntegerUlp` was before the vertex floor; beside huge triangles it self-hits).
    IntegerUlpPoint,
    /// `offset_ray_origin_tri` (Wächter & Binder integer-ULP offset, at least 32 ULPs of
    /// the triangle's largest vertex coordinate).
    IntegerUlp,
}

/// The fixed epsilon of [`OffsetMethod::Epsilon`], in scene units (a common renderer
/// default: too small at 1e7, too large for a 1e-4 scene).
pub const FIXED_EPSILON: f32 = 1e-4;

impl OffsetMethod {
    pub const ALL: [OffsetMethod; 4] = [
        OffsetMethod::None,
        OffsetMethod::Epsilon,
        OffsetMethod::IntegerUlpPoint,
        OffsetMethod::IntegerUlp,
    ];

    pub fn name(self) -> &'static str {
        match self {
            OffsetMethod::None => "none",
            OffsetMethod::Epsilon => "eps 1e-4",
            OffsetMethod::IntegerUlpPoint => "int-ULP |p|",
            OffsetMethod::IntegerUlp => "int-ULP",
        }
    }

    /// The origin of a ray leaving `p` towards the side `side` (a unit normal), on a
    /// triangle whose largest absolute vertex coordinate is `vertex_abs_max`.
    pub fn origin(self, p: Vec3, side: Vec3, vertex_abs_max: f32) -> Vec3 {
        match self {
            OffsetMethod::None => p,
            OffsetMethod::Epsilon => p + side * FIXED_EPSILON,
            OffsetMethod::IntegerUlpPoint => offset_ray_origin(p, side),
            OffsetMethod::IntegerUlp => offset_ray_origin_tri(p, side, vertex_abs_max),
        }
    }
}

/// Triangle `i`'s vertices.
fn tri(scene: &Scene, i: usize) -> [Vec3; 3] {
    scene.triangle(i)
}

/// The unit geometric normal, or None for a degenerate triangle.
pub fn geometric_normal(scene: &Scene, i: usize) -> Option<Vec3> {
    let [a, b, c] = tri(scene, i);
    (b - a).cross(c - a).try_normalize()
}

/// The point at barycentrics (u, v), computed as the intersect stage does.
pub fn point_at(scene: &Scene, i: usize, u: f32, v: f32) -> Vec3 {
    let [a, b, c] = tri(scene, i);
    a * (1.0 - u - v) + b * u + c * v
}

fn barycentric(rng: &mut StressRng) -> (f32, f32) {
    let (mut u, mut v) = (rng.f(), rng.f());
    if u + v > 1.0 {
        (u, v) = (1.0 - u, 1.0 - v);
    }
    (u, v)
}

/// A direction with zero components: an axis (two zeros, signed zeros mixed in) or a
/// diagonal in a coordinate plane (one zero).
fn axis_direction(rng: &mut StressRng) -> Vec3 {
    let k = rng.below(3);
    let s = if rng.f() < 0.5 { -1.0 } else { 1.0 };
    let z = if rng.f() < 0.5 { -0.0 } else { 0.0 };
    let mut d = Vec3::splat(z);
    d[k] = s;
    if rng.f() < 0.5 {
        let j = (k + 1 + rng.below(2)) % 3;
        d[j] = if rng.f() < 0.5 { -1.0 } else { 1.0 } * rng.range(0.1, 1.0);
    }
    d
}

/// The scene's bounds, widened by 10 %.
fn bounds(scene: &Scene) -> (Vec3, Vec3) {
    let (lo, hi) = scene
        .geometry
        .bounds()
        .unwrap_or((Vec3::splat(-1.0), Vec3::ONE));
    let pad = (hi - lo) * 0.1;
    (lo - pad, hi + pad)
}

/// The mixed set: camera rays, random rays, axis-aligned rays from random points and from
/// vertices (along edges and in triangle planes), rays aimed exactly at vertices and at
/// points of edges, rays starting exactly on a surface, and finite segments ending exactly
/// on a surface (shadow-ray like). All with tmin = 0.
pub fn mixed_rays(scene: &Scene, n: usize, seed: u64) -> RaySet {
    let mut rng = StressRng::new(seed ^ 0x6d69786564);
    let cam = CameraModel::new(&scene.camera, scene.width, scene.height);
    let (lo, hi) = bounds(scene);
    let nt = scene.geometry.triangle_count();
    let nv = scene.geometry.positions.len();
    let mut set = RaySet::new("stress-mixed");
    set.rays.reserve(n);
    for i in 0..n {
        let ray = match i % 8 {
            0 => {
                let (px, py) = (
                    rng.below(scene.width as usize) as u32,
                    rng.below(scene.height as usize) as u32,
                );
                let (o, d) = cam.pinhole_ray(px, py, [rng.f(), rng.f()]);
                Ray::new(o, d)
            }
            1 => Ray::new(rng.in_box(lo, hi), rng.unit()),
            2 => Ray::new(rng.in_box(lo, hi), axis_direction(&mut rng)),
            3 => {
                let v = scene.geometry.positions[rng.below(nv)];
                Ray::new(v, axis_direction(&mut rng))
            }
            4 => {
                let o = rng.in_box(lo, hi);
                let [a, b, c] = tri(scene, rng.below(nt));
                let v = [a, b, c][rng.below(3)];
                Ray::new(o, v - o)
            }
            5 => {
                let o = rng.in_box(lo, hi);
                let t = tri(scene, rng.below(nt));
                let k = rng.below(3);
                let e = t[k] + (t[(k + 1) % 3] - t[k]) * rng.f();
                Ray::new(o, e - o)
            }
            6 => {
                let t = rng.below(nt);
                let (u, v) = barycentric(&mut rng);
                Ray::new(point_at(scene, t, u, v), rng.unit())
            }
            _ => {
                let o = rng.in_box(lo, hi);
                let t = rng.below(nt);
                let (u, v) = barycentric(&mut rng);
                Ray::with_range(o, point_at(scene, t, u, v) - o, 0.0, 1.0)
            }
        };
        set.push(&ray);
    }
    set
}

/// The triangles of each closed mesh's surface object (one pass over the scene).
pub fn surface_triangles(scene: &Scene, closed: &[ClosedMesh]) -> Vec<Vec<u32>> {
    let mut of_object: std::collections::HashMap<u32, usize> = Default::default();
    for (k, c) in closed.iter().enumerate() {
        of_object.insert(c.surface, k);
    }
    let mut out = vec![Vec::new(); closed.len()];
    for (i, o) in scene.geometry.tri_object.iter().enumerate() {
        if let Some(&k) = of_object.get(o) {
            out[k].push(i as u32);
        }
    }
    out
}

fn sample_region(rng: &mut StressRng, r: &Region) -> Vec3 {
    for _ in 0..64 {
        let p = match *r {
            Region::Ball { center, radius } => center + rng.unit() * radius * rng.f().cbrt(),
            Region::Box { center, axes, half } => {
                center
                    + axes[0] * half.x * rng.range(-1.0, 1.0)
                    + axes[1] * half.y * rng.range(-1.0, 1.0)
                    + axes[2] * half.z * rng.range(-1.0, 1.0)
            }
        };
        if r.contains(p) {
            return p;
        }
    }
    match *r {
        Region::Ball { center, .. } | Region::Box { center, .. } => center,
    }
}

/// Rays from inside a closed mesh: from its interior regions towards exact vertices, points
/// on edges, points inside triangles, random and axis directions, and (from box regions)
/// grazing rays that skim just under a face and cross one of its edges at an angle
/// log-uniform in `[min_grazing, 1e-2]` radians. Returns the set and, per ray, whether it
/// is a grazing one.
pub fn leak_rays(
    scene: &Scene,
    mesh: &ClosedMesh,
    surface: &[u32],
    n: usize,
    seed: u64,
    min_grazing: f32,
) -> (RaySet, Vec<bool>) {
    let lo_exp = -min_grazing.clamp(1e-9, 1e-2).log10();
    let mut rng = StressRng::new(seed ^ 0x6c65616b);
    let mut set = RaySet::new(format!("stress-leak {}", mesh.name));
    set.rays.reserve(n);
    let mut grazing = Vec::with_capacity(n);
    if surface.is_empty() || mesh.regions.is_empty() {
        return (set, grazing);
    }
    let any_box = mesh.regions.iter().any(|r| matches!(r, Region::Box { .. }));
    for i in 0..n {
        let pick = |rng: &mut StressRng| surface[rng.below(surface.len())] as usize;
        let kind = i % if any_box { 6 } else { 5 };
        let mut ray = None;
        if kind == 5 {
            // Grazing: a point e on an edge of a surface triangle, an origin a distance L
            // back along a tangent and δ under the face (δ/L down to 1e-6).
            let t = pick(&mut rng);
            if let Some(nrm) = geometric_normal(scene, t) {
                let v = tri(scene, t);
                let k = rng.below(3);
                let e = v[k] + (v[(k + 1) % 3] - v[k]) * rng.f();
                let tangent = (nrm.any_orthonormal_pair().0 * rng.range(-1.0, 1.0)
                    + nrm.any_orthonormal_pair().1 * rng.range(-1.0, 1.0))
                .normalize_or_zero();
                let size = match mesh
                    .regions
                    .iter()
                    .find(|r| matches!(r, Region::Box { .. }))
                {
                    Some(Region::Box { half, .. }) => half.max_element(),
                    _ => 1.0,
                };
                let l = size * rng.range(0.01, 0.5);
                let delta = l * 10f32.powf(-rng.range(2.0, lo_exp));
                let o = e - tangent * l - nrm * delta;
                if mesh.regions.iter().any(|r| r.contains(o)) {
                    ray = Some(Ray::new(o, e - o));
                }
            }
        }
        grazing.push(ray.is_some());
        let ray = ray.unwrap_or_else(|| {
            let r = &mesh.regions[rng.below(mesh.regions.len())];
            let o = sample_region(&mut rng, r);
            let d = match kind {
                0 | 5 => {
                    let v = tri(scene, pick(&mut rng));
                    v[rng.below(3)] - o
                }
                1 => {
                    let v = tri(scene, pick(&mut rng));
                    let k = rng.below(3);
                    v[k] + (v[(k + 1) % 3] - v[k]) * rng.f() - o
                }
                2 => {
                    let t = pick(&mut rng);
                    let (u, v) = barycentric(&mut rng);
                    point_at(scene, t, u, v) - o
                }
                3 => rng.unit(),
                _ => axis_direction(&mut rng),
            };
            Ray::new(o, d)
        });
        set.push(&ray);
    }
    (set, grazing)
}

/// A surface point to spawn from: triangle, point, and the ray's unit direction.
#[derive(Clone, Copy, Debug)]
pub struct Spawn {
    pub prim: u32,
    pub point: Vec3,
    pub dir: Vec3,
    /// The geometric normal on the side `dir` leaves towards.
    pub side: Vec3,
    /// The triangle's largest absolute vertex coordinate (`tri_abs_max`).
    pub vertex_abs_max: f32,
}

/// `n` spawn points: alternately the hit points of the mixed set's hits (barycentrics as
/// the intersect stage computes them: the renderer's case) and exact barycentric points on
/// random non-degenerate triangles; random directions on both sides of the surface.
pub fn spawns(scene: &Scene, hits: &[Hit], n: usize, seed: u64) -> Vec<Spawn> {
    let mut rng = StressRng::new(seed ^ 0x7370776e);
    let real: Vec<&Hit> = hits
        .iter()
        .filter(|h| h.is_hit() && geometric_normal(scene, h.prim as usize).is_some())
        .collect();
    let nt = scene.geometry.triangle_count();
    let mut out = Vec::with_capacity(n);
    let mut tries = 0usize;
    while out.len() < n && tries < 64 * n + 64 {
        tries += 1;
        let (prim, u, v) = if out.len() % 2 == 0 && !real.is_empty() {
            let h = real[rng.below(real.len())];
            (h.prim, h.u, h.v)
        } else {
            let (u, v) = barycentric(&mut rng);
            (rng.below(nt) as u32, u, v)
        };
        let Some(ng) = geometric_normal(scene, prim as usize) else {
            continue;
        };
        let dir = rng.unit();
        let side = if dir.dot(ng) < 0.0 { -ng } else { ng };
        let [a, b, c] = tri(scene, prim as usize);
        out.push(Spawn {
            prim,
            point: point_at(scene, prim as usize, u, v),
            dir,
            side,
            vertex_abs_max: tri_abs_max(a, b, c),
        });
    }
    out
}

/// The rays of `spawns` with the origin `method` gives them.
pub fn spawn_rays(spawns: &[Spawn], method: OffsetMethod) -> RaySet {
    let mut set = RaySet::new(format!("stress-spawn {}", method.name()));
    set.rays.reserve(spawns.len());
    for s in spawns {
        set.push(&Ray::new(
            method.origin(s.point, s.side, s.vertex_abs_max),
            s.dir,
        ));
    }
    set
}
