//! Irradiance-cache lookup cost per query on the CPU, for each lookup structure, on the
//! records the cache driver builds for the Cornell box and the Cornell teapot at 256×256,
//! queried at every usable G-buffer point (one query per pixel, in pixel order, on one
//! thread). A closest-hit traversal of the same pixels' primary rays is the yardstick the
//! paper used ("an octree lookup costs as much as tracing a ray").

use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rayflow::accel::Ray;
use rayflow::gi::cache::{IrradianceCache, LookupKind};
use rayflow::render_cache::{build_cache, scene_resources, CacheBuildOptions};

fn bench(c: &mut Criterion) {
    for scene_name in ["cornell", "cornell-teapot"] {
        let scene = Arc::new(rayflow::scenes::load_scene(scene_name).expect("scene"));
        let variant = rayflow::pipeline::Variant::default();
        let features = scene.features();
        let (res, _) = scene_resources(scene, &variant, 256, 256).expect("resources");
        let built =
            build_cache(&res, &features, &variant, &CacheBuildOptions::default()).expect("cache");
        let g = &built.gbuffer;
        let queries: Vec<_> = (0..g.usable.len())
            .filter(|&i| g.usable[i])
            .map(|i| (g.position[i], g.shading_normal[i]))
            .collect();
        eprintln!(
            "{scene_name}: {} records, {} queries",
            built.cache.records.len(),
            queries.len()
        );
        let mut group = c.benchmark_group(format!("cache_lookup/{scene_name}"));
        group.sample_size(10);
        group.warm_up_time(std::time::Duration::from_millis(500));
        group.measurement_time(std::time::Duration::from_secs(2));
        group.throughput(Throughput::Elements(queries.len() as u64));
        for kind in LookupKind::ALL {
            if kind == LookupKind::Brute && built.cache.records.len() > 20000 {
                continue;
            }
            let cache = IrradianceCache::new(built.cache.records.clone(), kind, built.cache.params);
            group.bench_function(BenchmarkId::from_parameter(kind.name()), |b| {
                b.iter(|| {
                    let mut hits = 0u32;
                    for &(p, n) in &queries {
                        hits += cache.lookup(p, n).is_some() as u32;
                    }
                    hits
                })
            });
        }
        // The yardstick: one closest-hit ray per query pixel.
        let cam = &res.camera;
        let rays: Vec<Ray> = (0..g.usable.len() as u32)
            .filter(|&i| g.usable[i as usize])
            .map(|i| {
                let (o, d) = cam.pinhole_ray(i % cam.width, i / cam.width, [0.5, 0.5]);
                Ray {
                    origin: o,
                    tmin: 0.0,
                    dir: d,
                    tmax: f32::INFINITY,
                }
            })
            .collect();
        group.bench_function(BenchmarkId::from_parameter("primary_ray_bvh2"), |b| {
            b.iter(|| {
                let mut hits = 0u32;
                for r in &rays {
                    hits += res.accel.intersect(r).is_hit() as u32;
                }
                hits
            })
        });
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
