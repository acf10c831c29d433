//! Irradiance-cache lookup cost per query on the CPU, for each lookup structure, on the
//! records the cache driver builds for the Cornell box and the Cornell teapot at 256×256,
//! queried at every usable G-buffer point (one query per pixel, in pixel order, on one
//! thread). A closest-hit traversal of the same pixels' primary rays is the yardstick the
//! paper used ("an octree lookup costs as much as tracing a ray").
//!
//! `cache_build/*`: the host work of every cache pass (neighbour clamping and the octree
//! build) on ~27k synthetic records, each next to the previous implementation (kept below
//! as `old_*`) so one run gives the ratio.

use std::sync::Arc;

use criterion::BatchSize;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use glam::Vec3;
use rayflow::accel::Ray;
use rayflow::gi::cache::clamp::clamp_neighbours;
use rayflow::gi::cache::octree::{build_reference, MultiRefOctree};
use rayflow::gi::cache::{spheres, xorshift_unit, IrradianceCache, LookupKind, Record, WardParams};
use rayflow::render_cache::{build_cache, scene_resources, CacheBuildOptions};

fn bench(c: &mut Criterion) {
    for scene_name in ["cornell", "cornell-teapot"] {
        let scene = Arc::new(rayflow::scenes::load_scene(scene_name).expect("scene"));
        let variant = rayflow::config::Variant::default();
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

/// ~27k records shaped like a real cache: three planes (floor, two walls) and a curved
/// surface, radii log-uniform over two decades, and 1% huge (most of the scene).
fn synthetic_records(n: usize) -> Vec<Record> {
    let mut rnd = xorshift_unit(0x9e37_79b9u32);
    (0..n)
        .map(|i| {
            let (p, nrm) = match i % 4 {
                0 => (Vec3::new(rnd(), 0.0, rnd()), Vec3::Y),
                1 => (Vec3::new(0.0, rnd(), rnd()), Vec3::X),
                2 => (Vec3::new(rnd(), rnd(), 0.0), Vec3::Z),
                _ => {
                    // A torus-like bump standing on the floor.
                    let (u, v) = (rnd() * std::f32::consts::TAU, rnd() * std::f32::consts::TAU);
                    let d = Vec3::new(v.cos() * u.cos(), v.sin(), v.cos() * u.sin());
                    let c = Vec3::new(0.5 + 0.2 * u.cos(), 0.15, 0.5 + 0.2 * u.sin());
                    (c + d * 0.08, d)
                }
            };
            let r = if rnd() < 0.01 {
                0.5 + rnd()
            } else {
                0.002 * 100f32.powf(rnd())
            };
            Record::new(p, nrm, 0.001, Vec3::ONE, r, r)
        })
        .collect()
}

fn bench_build(c: &mut Criterion) {
    let raw = synthetic_records(27_000);
    let mut clamped = raw.clone();
    clamp_neighbours(&mut clamped);
    let mut old = raw.clone();
    old_clamp_neighbours(&mut old);
    assert!(
        old.iter().zip(&clamped).all(|(a, b)| a == b),
        "the old and new clamps must agree"
    );
    let sph = spheres(&clamped, &WardParams::default());
    {
        let (a, b) = (MultiRefOctree::build(&sph), build_reference(&sph));
        assert!(
            a.nodes == b.nodes && a.refs == b.refs,
            "old and new octrees differ"
        );
        eprintln!(
            "cache_build: {} records, octree {} nodes {} refs",
            raw.len(),
            a.nodes.len(),
            a.refs.len()
        );
    }
    let mut group = c.benchmark_group("cache_build");
    group.sample_size(20);
    group.warm_up_time(std::time::Duration::from_millis(500));
    group.measurement_time(std::time::Duration::from_secs(3));
    group.bench_function(BenchmarkId::new("clamp", "new"), |b| {
        b.iter_batched_ref(
            || raw.clone(),
            |r| clamp_neighbours(r),
            BatchSize::LargeInput,
        )
    });
    group.bench_function(BenchmarkId::new("clamp", "old"), |b| {
        b.iter_batched_ref(
            || raw.clone(),
            |r| old_clamp_neighbours(r),
            BatchSize::LargeInput,
        )
    });
    group.bench_function(BenchmarkId::new("octree", "new"), |b| {
        b.iter(|| MultiRefOctree::build(&sph).refs.len())
    });
    group.bench_function(BenchmarkId::new("octree", "old"), |b| {
        b.iter(|| build_reference(&sph).refs.len())
    });
    group.finish();
}

/// The previous clamp (uniform grid at the median radius, visiting every cell within Rᵢ).
fn old_clamp_neighbours(records: &mut [Record]) {
    use rayon::prelude::*;
    let n = records.len();
    if n < 2 {
        return;
    }
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for r in records.iter() {
        lo = lo.min(r.position());
        hi = hi.max(r.position());
    }
    let mut radii: Vec<f32> = records.iter().map(|r| r.radius()).collect();
    let mid = radii.len() / 2;
    let median = *radii.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
    let extent = (hi - lo).max_element().max(1e-20);
    let cell = median.max(extent / 64.0).max(1e-20);
    let dims = ((hi - lo) / cell).floor().as_ivec3() + 1;
    let cells = (dims.x * dims.y * dims.z) as usize;
    let cell_of = |p: Vec3| {
        ((p - lo) / cell)
            .floor()
            .as_ivec3()
            .clamp(glam::IVec3::ZERO, dims - 1)
    };
    let key = |c: glam::IVec3| ((c.z * dims.y + c.y) * dims.x + c.x) as usize;
    let mut start = vec![0u32; cells + 1];
    for r in records.iter() {
        start[key(cell_of(r.position())) + 1] += 1;
    }
    for i in 0..cells {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut items = vec![0u32; n];
    for (i, r) in records.iter().enumerate() {
        let k = key(cell_of(r.position()));
        items[fill[k] as usize] = i as u32;
        fill[k] += 1;
    }
    let recs = &*records;
    let new_r: Vec<f32> = (0..n)
        .into_par_iter()
        .map(|i| {
            let p = recs[i].position();
            let mut r = recs[i].radius();
            let (a, b) = (cell_of(p - r), cell_of(p + r));
            for z in a.z..=b.z {
                for y in a.y..=b.y {
                    for x in a.x..=b.x {
                        let c = key(glam::IVec3::new(x, y, z));
                        for &j in &items[start[c] as usize..start[c + 1] as usize] {
                            let q = &recs[j as usize];
                            let cand = q.radius() + (p - q.position()).length();
                            if cand < r {
                                r = cand;
                            }
                        }
                    }
                }
            }
            r
        })
        .collect();
    for (rec, r) in records.iter_mut().zip(new_r) {
        rec.set_radius(r);
    }
}

criterion_group!(benches, bench_build, bench);
criterion_main!(benches);
