//! CPU traversal throughput: primary, shadow and diffuse (cosine-distributed, incoherent)
//! rays on the Cornell teapot and the Conference room (skipped with a message when
//! ../shared/scenes/conference is absent). Criterion reports elements/s = rays/s.

use std::path::Path;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rayflow::accel::{build_accel, offset_ray_origin, Accel, AccelKind, Ray};
use rayflow::kernels::camera::CameraModel;
use rayflow::kernels::frame::{cosine_hemisphere, Frame};
use rayflow::kernels::lights::LightSampler;
use rayflow::kernels::sampler::hash_u32;
use rayflow::kernels::surface::surface_at;
use rayflow::scenes::{load_scene, Scene};
use rayon::prelude::*;

struct RaySets {
    primary: Vec<Ray>,
    shadow: Vec<Ray>,
    diffuse: Vec<Ray>,
}

fn unit(h: u32) -> f32 {
    (hash_u32(h) >> 8) as f32 / (1u32 << 24) as f32
}

/// Primary rays through a w×h film, and from their hits one shadow ray toward a light sample
/// and one cosine-distributed diffuse ray each.
fn ray_sets(scene: &Scene, accel: &dyn Accel, w: u32, h: u32) -> RaySets {
    let cam = CameraModel::new(&scene.camera, w, h);
    let lights = LightSampler::new(scene);
    let primary: Vec<Ray> = (0..w * h)
        .map(|i| {
            let (o, d) = cam.pinhole_ray(i % w, i / w, [unit(i * 2), unit(i * 2 + 1)]);
            Ray {
                origin: o,
                tmin: 0.0,
                dir: d,
                tmax: f32::INFINITY,
            }
        })
        .collect();
    let mut shadow = Vec::new();
    let mut diffuse = Vec::new();
    for (i, r) in primary.iter().enumerate() {
        let hit = accel.intersect(r);
        if !hit.is_hit() {
            continue;
        }
        let (p, ng, _, _) = surface_at(scene, hit.prim, hit.u, hit.v);
        let n = if ng.dot(r.dir) > 0.0 { -ng } else { ng };
        let o = offset_ray_origin(p, n);
        let k = i as u32 * 7 + 12345;
        let d = Frame::new(n).to_world(cosine_hemisphere([unit(k), unit(k + 1)]));
        diffuse.push(Ray {
            origin: o,
            tmin: 0.0,
            dir: d.normalize(),
            tmax: f32::INFINITY,
        });
        if let Some(ls) = lights.sample(scene, p, n, unit(k + 2), [unit(k + 3), unit(k + 4)]) {
            let to = ls.point - o;
            shadow.push(Ray {
                origin: o,
                tmin: 0.0,
                dir: to.normalize(),
                tmax: to.length() * 0.9999,
            });
        }
    }
    RaySets {
        primary,
        shadow,
        diffuse,
    }
}

fn bench_scene(c: &mut Criterion, name: &str, spec: &str) {
    let scene = match load_scene(spec) {
        Ok(s) => Arc::new(s),
        Err(e) => {
            eprintln!("traverse_cpu: skipping {name}: {e}");
            return;
        }
    };
    let accel = build_accel(
        AccelKind::Bvh2Fast,
        &scene.geometry.positions,
        &scene.geometry.triangles,
    )
    .expect("accel");
    let sets = ray_sets(&scene, accel.as_ref(), 320, 240);
    // The BVH2 (which made the rays) and the SAH kd-tree on the same rays.
    let kd = build_accel(
        AccelKind::KdTree,
        &scene.geometry.positions,
        &scene.geometry.triangles,
    )
    .expect("kd-tree");
    for (backend, accel) in [("bvh2", &accel), ("kdtree", &kd)] {
        let mut g = c.benchmark_group(format!("traverse_cpu/{name}/{backend}"));
        g.sample_size(10);
        for (kind, rays, any_hit) in [
            ("primary", &sets.primary, false),
            ("shadow", &sets.shadow, true),
            ("diffuse", &sets.diffuse, false),
        ] {
            g.throughput(Throughput::Elements(rays.len() as u64));
            g.bench_with_input(BenchmarkId::new(kind, rays.len()), rays, |b, rays| {
                b.iter(|| {
                    if any_hit {
                        rays.par_iter()
                            .with_min_len(256)
                            .filter(|r| accel.occluded(r))
                            .count()
                    } else {
                        rays.par_iter()
                            .with_min_len(256)
                            .filter(|r| accel.intersect(r).is_hit())
                            .count()
                    }
                })
            });
        }
        g.finish();
    }
}

fn benches(c: &mut Criterion) {
    bench_scene(c, "cornell-teapot", "cornell-teapot");
    let conf = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/scenes/conference"
    ));
    if conf.exists() {
        bench_scene(c, "conference", conf.to_str().unwrap());
    } else {
        eprintln!(
            "traverse_cpu: skipping conference: {} is absent",
            conf.display()
        );
    }
}

criterion_group!(traverse, benches);
criterion_main!(traverse);
