//! The study's ray sets, generated once per scene and saved beside the results so any later
//! run (another device, another backend) replays exactly the same rays (`--rays-from DIR`).
//!
//! * `primary`: pinhole camera rays through an evenly spaced sub-grid of the scene's film
//!   (scanline order, a hashed jitter inside each pixel), as the kernels' camera makes them.
//! * `diffuse`: from each primary hit, offset along the geometric normal (the kernels'
//!   `offset_ray_origin`) on the side the camera sees, a cosine-distributed direction.
//! * `shadow`: from the same points to a light sample (the kernels' `LightSampler`), any-hit
//!   queries with `tmax = dist·(1 - 1e-4)` like the shadow stage. A scene without lights gets
//!   a virtual square area light (a quarter of the box's x/z extent, 10% above its top).
//!
//! When there are fewer primary hits than rays asked for, the hits are reused with fresh
//! random numbers.

use std::path::Path;

use anyhow::{bail, Context, Result};
use glam::Vec3;
use rayflow_accel::{offset_ray_origin, Accel, Ray, RaySet};
use rayflow_kernels::camera::CameraModel;
use rayflow_kernels::frame::{cosine_hemisphere, Frame};
use rayflow_kernels::lights::LightSampler;
use rayflow_kernels::sampler::{hash_combine, hash_u32, u32_to_unit};
use rayflow_scenes::Scene;

/// The kinds of ray set, in study order.
pub const KINDS: &[&str] = &["primary", "shadow", "diffuse"];

/// Any-hit for shadow rays, closest hit for the others.
pub fn is_any_hit(kind: &str) -> bool {
    kind == "shadow"
}

pub fn file_name(kind: &str) -> String {
    format!("rays_{kind}.bin")
}

fn rnd(seed: u32, i: u32, dim: u32) -> f32 {
    u32_to_unit(hash_combine(hash_combine(seed, i), dim))
}

/// A surface point seen by a primary ray: offset origin and the normal facing the camera.
struct SurfacePoint {
    origin: Vec3,
    point: Vec3,
    normal: Vec3,
}

/// Generate the requested kinds, `count` rays each. `accel` traces the primary rays.
pub fn generate(
    scene: &Scene,
    accel: &dyn Accel,
    kinds: &[String],
    count: usize,
    seed: u64,
) -> Result<(Vec<RaySet>, String)> {
    if count == 0 {
        bail!("--count must be at least 1");
    }
    let seed32 = hash_u32(seed as u32 ^ (seed >> 32) as u32);
    let (w, h) = (scene.width, scene.height);
    let cam = CameraModel::new(&scene.camera, w, h);
    // Sub-grid with the film's aspect ratio holding at least `count` pixels.
    let sw = ((count as f64 * w as f64 / h as f64).sqrt().ceil() as usize).clamp(1, count);
    let sh = count.div_ceil(sw);
    let mut primary = RaySet::new("primary");
    for i in 0..count {
        let (gx, gy) = (i % sw, i / sw);
        let px = ((gx as u64 * w as u64) / sw as u64) as u32;
        let py = ((gy as u64 * h as u64) / sh as u64) as u32;
        let j = [rnd(seed32, i as u32, 0), rnd(seed32, i as u32, 1)];
        let (o, d) = cam.pinhole_ray(px, py, j);
        primary.push(&Ray::new(o, d));
    }
    let mut notes = format!(
        "primary rays: a {sw}x{sh} grid over the {w}x{h} film (first {count}), pinhole camera"
    );
    let needs_points = kinds.iter().any(|k| k != "primary");
    let points: Vec<SurfacePoint> = if needs_points {
        use rayon::prelude::*;
        (0..primary.len())
            .into_par_iter()
            .filter_map(|i| {
                let ray = primary.ray(i);
                let hit = accel.intersect(&ray);
                if !hit.is_hit() {
                    return None;
                }
                let [a, b, c] = scene.triangle(hit.prim as usize);
                let point = a * (1.0 - hit.u - hit.v) + b * hit.u + c * hit.v;
                let ng = (b - a).cross(c - a).normalize_or_zero();
                if ng == Vec3::ZERO {
                    return None;
                }
                let normal = if ng.dot(ray.dir) > 0.0 { -ng } else { ng };
                Some(SurfacePoint {
                    origin: offset_ray_origin(point, normal),
                    point,
                    normal,
                })
            })
            .collect()
    } else {
        Vec::new()
    };
    if needs_points && points.is_empty() {
        bail!("no primary ray hits the scene: cannot make shadow or diffuse rays");
    }
    let lights = LightSampler::new(scene);
    let virtual_light = virtual_light(scene);
    if needs_points && lights.is_empty() {
        notes.push_str("; the scene has no lights: shadow rays aim at a virtual square light above the bounding box");
    }
    let mut sets = Vec::new();
    for kind in kinds {
        let set = match kind.as_str() {
            "primary" => primary.clone(),
            "diffuse" => {
                let mut s = RaySet::new("diffuse");
                for i in 0..count {
                    let p = &points[i % points.len()];
                    let u = [
                        rnd(seed32 ^ 0xd1ff, i as u32, 0),
                        rnd(seed32 ^ 0xd1ff, i as u32, 1),
                    ];
                    let d = Frame::new(p.normal).to_world(cosine_hemisphere(u));
                    s.push(&Ray::new(p.origin, d));
                }
                s
            }
            "shadow" => {
                let mut s = RaySet::new("shadow");
                let mut i = 0u32;
                let mut tries = 0usize;
                while s.len() < count {
                    let p = &points[i as usize % points.len()];
                    let u = [
                        rnd(seed32 ^ 0x5ad0, i, 0),
                        rnd(seed32 ^ 0x5ad0, i, 1),
                        rnd(seed32 ^ 0x5ad0, i, 2),
                    ];
                    i = i.wrapping_add(1);
                    tries += 1;
                    if tries > 64 * count {
                        bail!("shadow rays: fewer than 1 in 64 light samples are usable");
                    }
                    let target = if lights.is_empty() {
                        virtual_light(u[1], u[2])
                    } else {
                        match lights.sample(scene, p.point, p.normal, u[0], [u[1], u[2]]) {
                            // The environment and directional lights lie beyond everything:
                            // their shadow rays are unbounded, as the shadow stage traces them.
                            Some(ls) if ls.dist.is_infinite() => {
                                s.push(&Ray::with_range(p.origin, ls.wi, 0.0, f32::INFINITY));
                                continue;
                            }
                            Some(ls) => ls.point,
                            None => continue,
                        }
                    };
                    let d = target - p.origin;
                    let dist = d.length();
                    if !(dist > 0.0 && dist.is_finite()) {
                        continue;
                    }
                    let wi = d / dist;
                    s.push(&Ray::with_range(
                        p.origin,
                        wi,
                        0.0,
                        dist * rayflow_kernels::shadow::SHADOW_TMAX_SCALE,
                    ));
                }
                s
            }
            other => bail!("unknown ray kind '{other}' (expected {})", KINDS.join(", ")),
        };
        sets.push(set);
    }
    Ok((sets, notes))
}

/// A point on the virtual light for (u, v) in [0,1)².
fn virtual_light(scene: &Scene) -> impl Fn(f32, f32) -> Vec3 {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for p in &scene.geometry.positions {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let c = (lo + hi) * 0.5;
    let e = hi - lo;
    let y = hi.y + 0.1 * e.max_element();
    move |u, v| {
        Vec3::new(
            c.x + (u - 0.5) * 0.25 * e.x,
            y,
            c.z + (v - 0.5) * 0.25 * e.z,
        )
    }
}

pub fn save(dir: &Path, sets: &[RaySet]) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for s in sets {
        s.save(&dir.join(file_name(&s.kind)))?;
    }
    Ok(())
}

/// Load the kinds asked for from a folder written by [`save`].
pub fn load(dir: &Path, kinds: &[String]) -> Result<Vec<RaySet>> {
    kinds
        .iter()
        .map(|k| {
            let p = dir.join(file_name(k));
            let s = RaySet::load(&p)?;
            if s.kind != *k {
                bail!("{}: holds '{}' rays, expected '{k}'", p.display(), s.kind);
            }
            Ok(s)
        })
        .collect()
}
