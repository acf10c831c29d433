//! The irradiance cache on the GPU (kernels/src/cache_lookup.wgsl, kernels/src/gpu/cache.rs):
//! the tables' layouts against naga, and each lookup structure's GPU results against a CPU
//! scan over all records on random queries.
//!
//! Tolerance: irradiance per channel within 1e-4 relative (floor 1e-4 absolute): the GPU
//! sums its candidates in visiting order, the CPU in index order, and GPU sqrt / dot may
//! round differently. Hit/miss decisions and record counts must be identical, except at a
//! documented tie: a query where some record sits on its validity boundary (Ward's error
//! within 1e-5 of a, or the behind test within 1e-5·R of its threshold), where one ULP
//! decides; such ties must stay below 0.1 % of the queries.

mod common;
mod gpu_common;

use glam::Vec3;
use rayflow::gi::cache::weights::ward_error;
use rayflow::gi::cache::{IrradianceCache, LookupKind, Record, WardParams};
use rayflow::kernels::gpu::cache::{CacheQueryKernel, CacheTables, GpuCacheParams, GpuLookup};
use rayflow::pipeline::gpu::{validate_wgsl, Composed};

use gpu_common::Rng;

/// Records on two planes and a sphere, radii over two decades, random gradients.
fn random_records(n: usize, rng: &mut Rng) -> Vec<Record> {
    (0..n)
        .map(|i| {
            let mut r = || rng.unit();
            let (p, nrm) = match i % 3 {
                0 => (Vec3::new(r(), r(), 0.0), Vec3::Z),
                1 => (Vec3::new(0.0, r(), r()), Vec3::X),
                _ => {
                    let d = Vec3::new(r() - 0.5, r() - 0.5, r() - 0.5).normalize();
                    (Vec3::splat(0.5) + d * 0.2, d)
                }
            };
            let radius = 0.005 * 100f32.powf(r());
            let g = |k: f32| [Vec3::new(k, -k, 0.5 * k); 3];
            let (e, rg, tg) = (Vec3::new(r(), r(), r()), g(r() - 0.5), g(r() - 0.5));
            Record::new(p, nrm, 0.001, e, radius, radius).with_gradients(rg, tg)
        })
        .collect()
}

fn random_queries(records: &[Record], n: usize, rng: &mut Rng) -> Vec<(Vec3, Vec3)> {
    (0..n)
        .map(|i| {
            let r = &records[(rng.unit() * (records.len() - 1) as f32) as usize];
            let mut v = || Vec3::new(rng.unit(), rng.unit(), rng.unit());
            let p = if i % 4 == 0 {
                v() * 1.2 - 0.1
            } else {
                r.position() + (v() - 0.5) * r.radius()
            };
            let n = (r.normal() + (v() - 0.5) * 0.2).normalize();
            (p, n)
        })
        .collect()
}

/// Some record sits on its validity boundary at (p, n).
fn at_validity_boundary(records: &[Record], p: Vec3, n: Vec3, params: &WardParams) -> bool {
    records.iter().any(|r| {
        let e = ward_error(r, p, n);
        let behind = (p - r.position()).dot((n + r.normal()) * 0.5);
        (e - params.accuracy).abs() <= 1e-5
            || (e < params.accuracy
                && (behind + params.behind_tolerance * r.radius()).abs() <= 1e-5 * r.radius())
    })
}

#[test]
fn cache_structs_match_naga_layout() {
    let lib = rayflow::kernels::gpu::library();
    let check = |label: &str, wgsl: &Composed, expect: &[gpu_common::StructLayout]| {
        let module = validate_wgsl(wgsl).unwrap();
        gpu_common::assert_structs_match_naga(&module, label, expect);
    };
    check(
        "cache_lookup.wgsl",
        &lib.compose("cache_lookup", &[]).unwrap(),
        &[
            struct_layout!(
                "CacheRecord",
                Record,
                [
                    position_radius,
                    normal_footprint,
                    irradiance,
                    rot_grad,
                    trans_grad
                ]
            ),
            struct_layout!(
                "CacheParams",
                GpuCacheParams,
                [
                    num_records,
                    accuracy,
                    behind_tolerance,
                    items_base,
                    records_base,
                    index_base,
                    _pad0,
                    _pad1
                ]
            ),
        ],
    );
    // The miss kernel's and the G-buffer kernels' parameters.
    use rayflow::kernels::gpu::cache::{GpuMissParams, MISS_WGSL};
    use rayflow::kernels::gpu::gbuffer_io::{
        GpuFillParams, GpuPlaceParams, GpuUsableParams, FILL_WGSL, PLACE_WGSL, USABLE_WGSL,
    };
    let composed = |label: &str, src: &str| lib.compose_source(label, src, &[]).unwrap();
    check(
        "kernels/src/gpu/cache.rs (MISS_WGSL)",
        &composed("<cache miss kernel>", MISS_WGSL),
        &[struct_layout!(
            "MissParams",
            GpuMissParams,
            [pixels, position_base, normal_base, _p0]
        )],
    );
    check(
        "gbuffer_io.rs (USABLE_WGSL)",
        &composed("<usable>", USABLE_WGSL),
        &[struct_layout!(
            "UsableParams",
            GpuUsableParams,
            [pixels, material_base, materials, _p0]
        )],
    );
    check(
        "gbuffer_io.rs (FILL_WGSL)",
        &composed("<fill>", FILL_WGSL),
        &[struct_layout!(
            "FillParams",
            GpuFillParams,
            [count, position_base, shading_base, geo_base]
        )],
    );
    check(
        "gbuffer_io.rs (PLACE_WGSL)",
        &composed("<place>", PLACE_WGSL),
        &[struct_layout!(
            "PlaceParams",
            GpuPlaceParams,
            [
                width,
                height,
                quad_size,
                min_size,
                position_threshold,
                normal_threshold,
                position_base,
                normal_base
            ]
        )],
    );
}

/// Compare the GPU's results with the CPU scan; returns (hits, ties).
fn compare(
    kind: LookupKind,
    records: &[Record],
    queries: &[(Vec3, Vec3)],
    gpu: &[GpuLookup],
    params: &WardParams,
) -> (usize, usize) {
    let brute = IrradianceCache::new(records.to_vec(), LookupKind::Brute, *params);
    let (mut hits, mut ties) = (0, 0);
    for (k, (&(p, n), g)) in queries.iter().zip(gpu).enumerate() {
        let want = brute.lookup(p, n);
        let count = want.map_or(0, |w| w.records);
        if count != g.records {
            assert!(
                at_validity_boundary(records, p, n, params),
                "{}: query {k} at {p:?} n {n:?}: cpu {want:?}, gpu {g:?}, and no record is at its validity boundary",
                kind.name()
            );
            ties += 1;
            continue;
        }
        let Some(w) = want else { continue };
        hits += 1;
        for c in 0..3 {
            let (a, b) = (w.irradiance[c], g.irradiance[c]);
            assert!(
                (a - b).abs() <= 1e-4 * a.abs().max(1.0),
                "{}: query {k} channel {c}: cpu {a} gpu {b}",
                kind.name()
            );
        }
    }
    (hits, ties)
}

#[test]
fn every_gpu_lookup_equals_the_cpu_scan_on_random_queries() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let mut rng = Rng(11);
    let records = random_records(3000, &mut rng);
    let queries = random_queries(&records, 4000, &mut rng);
    let params = WardParams::default();
    let flat: Vec<([f32; 3], [f32; 3])> = queries
        .iter()
        .map(|(p, n)| (p.to_array(), n.to_array()))
        .collect();
    for kind in LookupKind::ALL {
        let cache = IrradianceCache::new(records.clone(), kind, params);
        let k = CacheQueryKernel::new(ctx.clone(), &CacheTables::build(&cache)).unwrap();
        let gpu = k.lookup(&flat).unwrap();
        let (hits, ties) = compare(kind, &records, &queries, &gpu, &params);
        eprintln!(
            "{}: {hits} hits of {} queries agree, {ties} ties at the validity boundary ({})",
            kind.name(),
            queries.len(),
            cache.index.describe()
        );
        assert!(
            hits > 1000 && hits < 3800,
            "{}: the test must exercise hits and misses: {hits}",
            kind.name()
        );
        assert!(ties * 1000 <= queries.len(), "{}: {ties} ties", kind.name());
    }
}

#[test]
fn an_empty_cache_misses_on_the_gpu() {
    let Some(ctx) = gpu_or_skip!() else { return };
    for kind in LookupKind::ALL {
        let cache = IrradianceCache::empty(kind, WardParams::default());
        let k = CacheQueryKernel::new(ctx.clone(), &CacheTables::build(&cache)).unwrap();
        let r = k
            .lookup(&[([0.0; 3], [0.0, 0.0, 1.0]), ([0.5; 3], [1.0, 0.0, 0.0])])
            .unwrap();
        assert!(r.iter().all(|l| l.records == 0), "{}: {r:?}", kind.name());
    }
}

/// The statistical bound of tests/gpu_render.rs on the image, and the same paths.
fn assert_images_and_paths_agree(
    what: &str,
    cpu: &rayflow::render::RenderReport,
    gpu: &rayflow::render::RenderReport,
) {
    gpu_common::assert_images_agree(what, cpu, gpu);
    assert_eq!(cpu.paths, gpu.paths, "{what}: paths");
}

#[test]
fn gpu_direct_cache_render_matches_the_cpu_for_each_lookup() {
    use rayflow::config::Variant;
    use rayflow::pipeline::gpu::GpuOptions;
    use rayflow::render::{Budget, RenderOptions};
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = std::sync::Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    let o = RenderOptions {
        width: 48,
        height: 48,
        budget: Budget::Spp(8),
        progress: false,
        tile: 16,
        part: None,
    };
    for lookup in ["octree", "kdtree", "hashgrid"] {
        let v = Variant::default()
            .with_overrides(&[
                "integrator=\"direct+cache\"".into(),
                format!("cache.lookup=\"{lookup}\""),
                "seed=7".into(),
            ])
            .unwrap();
        let cpu_out = rayflow::render::render_outcome(scene.clone(), &v, &o).unwrap();
        let (cpu, cpu_cache) = (cpu_out.report, cpu_out.cache.unwrap().built);
        // The same CPU-built cache on the GPU.
        let gpu = common::render_with_cache(
            &gpu_common::target(&ctx, &GpuOptions::default()),
            &scene,
            cpu_cache.cache.clone(),
            &v,
            &o,
        )
        .report;
        assert_eq!(gpu.backend, "gpu");
        assert!(cpu_cache.report.records > 10, "{lookup}: a cache was built");
        assert_images_and_paths_agree(&format!("cornell direct+cache {lookup}"), &cpu, &gpu);
        // The cache adds light: the GPU image is brighter than direct light alone would be.
        let direct = rayflow::render::render(
            scene.clone(),
            &v.with_overrides(&["integrator=\"direct\"".into()]).unwrap(),
            &o,
        )
        .unwrap();
        let mean = |r: &rayflow::render::RenderReport| {
            gpu_common::stats(r).iter().map(|x| x.0).sum::<f64>() / (48.0 * 48.0)
        };
        assert!(
            mean(&gpu) > 1.1 * mean(&direct),
            "{lookup}: the GPU cache lookup adds indirect light: {} vs direct {}",
            mean(&gpu),
            mean(&direct)
        );
    }
}

#[test]
fn the_lookup_reads_the_cache_through_the_render_scene_group() {
    use rayflow::kernels::gpu::SceneTables;
    let Some(ctx) = gpu_or_skip!() else { return };
    let v = rayflow::config::Variant::default();
    let res = gpu_common::resources("cornell", 16, 16, &v);
    let mut rng = Rng(5);
    let records = random_records(600, &mut rng);
    let queries = random_queries(&records, 1000, &mut rng);
    let params = WardParams::default();
    let cache = IrradianceCache::new(records.clone(), LookupKind::HashGrid, params);
    let tables = CacheTables::build(&cache);
    let set = tables
        .upload_with_scene(&ctx, &SceneTables::build(&res).unwrap())
        .unwrap();
    let k = CacheQueryKernel::on_group(
        ctx.clone(),
        LookupKind::HashGrid,
        &set.layout,
        set.bind_group,
        0,
    )
    .unwrap();
    let flat: Vec<_> = queries
        .iter()
        .map(|(p, n)| (p.to_array(), n.to_array()))
        .collect();
    let gpu = k.lookup(&flat).unwrap();
    let (hits, ties) = compare(LookupKind::HashGrid, &records, &queries, &gpu, &params);
    assert!(hits > 100 && ties <= 1, "{hits} hits, {ties} ties");
}

/// The cache build with its G-buffer and gather passes on the GPU gives the CPU's records:
/// the G-buffer exactly (same hits), so the same placement; then the first pass's records
/// at the same points with the same sector samples. Irradiance may differ by the GPU's
/// sin/cos/sqrt rounding in the sector directions (which moves gather rays slightly), so
/// the bound is statistical: the records' mean luminance within 2 %, 95 % of the records
/// within 10 % (floor 1e-3) of the CPU's; radii (harmonic distances) likewise.
#[test]
fn gpu_built_records_agree_with_cpu_built_ones() {
    use rayflow::pipeline::gpu::GpuOptions;
    use rayflow::render_cache::{build_cache, CacheBuildOptions};
    let Some(ctx) = gpu_or_skip!() else { return };
    let v = rayflow::config::Variant::default()
        .with_overrides(&[
            "cache.sectors_theta=8".into(),
            "cache.sectors_phi=24".into(),
            "seed=3".into(),
            // Every record kept on both sides, so record k is the same gather on each.
            "cache.max_rel_error=0".into(),
        ])
        .unwrap();
    let res = gpu_common::resources("cornell", 32, 32, &v);
    let features = res.scene.features();
    let o = CacheBuildOptions::default();
    let cpu = build_cache(&res, &features, &v, &o).unwrap();
    let gpu = rayflow::render_cache::gpu::build_cache_gpu(
        ctx.clone(),
        &res,
        &v,
        &o,
        &GpuOptions::default(),
        1,
    )
    .unwrap();
    // The build leaves its G-buffer on the GPU; the same passes fetch it.
    let mut passes = rayflow::render_cache::gpu::GpuPasses::new(
        ctx.clone(),
        &res,
        &v,
        &o,
        &GpuOptions::default(),
    )
    .unwrap();
    rayflow::render_cache::CachePasses::gbuffer(&mut passes).unwrap();
    let host_g = passes.read_gbuffer().unwrap();
    let (gc, gg) = (&cpu.gbuffer, &host_g);
    assert_eq!(gc.usable, gg.usable, "usable G-buffer pixels");
    for i in 0..gc.usable.len() {
        if !gc.usable[i] {
            continue;
        }
        assert_eq!(gc.position[i], gg.position[i], "pixel {i}: position");
        assert_eq!(
            gc.shading_normal[i], gg.shading_normal[i],
            "pixel {i}: normal"
        );
        assert!(
            (gc.footprint[i] - gg.footprint[i]).abs() <= 1e-6 * gc.footprint[i],
            "pixel {i}: footprint {} vs {}",
            gc.footprint[i],
            gg.footprint[i]
        );
    }
    // The geometric normals stay on the GPU: the gather points it fills from its G-buffer
    // equal what the CPU's gather would write from the CPU's G-buffer.
    let pixels: Vec<u32> = (0..gc.usable.len() as u32)
        .filter(|&i| gc.usable[i as usize])
        .step_by(3)
        .collect();
    assert!(pixels.len() > 100, "{} gather points", pixels.len());
    let filled = passes.filled_gather_points(&pixels).unwrap();
    for (&px, [p, s, n]) in pixels.iter().zip(&filled) {
        let i = px as usize;
        assert_eq!(
            p.truncate(),
            gc.position[i],
            "pixel {i}: gather point position"
        );
        assert!(
            (p.w - gc.footprint[i]).abs() <= 1e-6 * gc.footprint[i],
            "pixel {i}: gather point footprint"
        );
        assert_eq!(
            *s,
            gc.shading_normal[i].extend(0.0),
            "pixel {i}: shading normal"
        );
        assert_eq!(
            *n,
            gc.geo_normal[i].extend(gc.tri_scale[i]),
            "pixel {i}: geometric normal and triangle scale"
        );
    }
    let first =
        |b: &rayflow::render_cache::BuiltCache| b.record_pixels.iter().filter(|p| p.1 == 0).count();
    let n = first(&cpu);
    assert_eq!(n, first(&gpu), "first-pass records (same placement)");
    assert!(n > 50, "{n} records");
    let l = |e: Vec3| 0.2126 * e.x + 0.7152 * e.y + 0.0722 * e.z;
    let (mut sum_c, mut sum_g, mut close, mut radius_close) = (0.0f64, 0.0f64, 0, 0);
    let mut error_close = 0;
    for k in 0..n {
        let (a, b) = (&cpu.cache.records[k], &gpu.cache.records[k]);
        assert_eq!(a.position(), b.position(), "record {k}: position");
        assert_eq!(a.normal(), b.normal(), "record {k}: normal");
        let (ea, eb) = (l(a.irradiance()), l(b.irradiance()));
        sum_c += ea as f64;
        sum_g += eb as f64;
        if (ea - eb).abs() <= 0.1 * ea.max(1e-3) {
            close += 1;
        }
        let (ha, hb) = (a.harmonic_distance(), b.harmonic_distance());
        if (ha - hb).abs() <= 0.1 * ha || ha == hb {
            radius_close += 1;
        }
        // The reliability estimate (gather.wgsl sector_relative_error).
        let (ra, rb) = (a.rel_error(), b.rel_error());
        assert!(ra > 0.0 && ra < 1.01, "record {k}: CPU relative error {ra}");
        if (ra - rb).abs() <= 0.1 * ra {
            error_close += 1;
        }
    }
    eprintln!(
        "{n} first-pass records: mean luminance cpu {:.5} gpu {:.5}; {close} within 10 %, {radius_close} harmonic distances within 10 %; records cpu {} gpu {}",
        sum_c / n as f64,
        sum_g / n as f64,
        cpu.report.records,
        gpu.report.records
    );
    assert!(((sum_g - sum_c) / sum_c).abs() < 0.02, "mean irradiance");
    assert!(close * 100 >= n * 95, "{close} of {n} records within 10 %");
    assert!(
        radius_close * 100 >= n * 95,
        "{radius_close} of {n} radii within 10 %"
    );
    assert!(
        error_close * 100 >= n * 95,
        "{error_close} of {n} relative errors within 10 %"
    );
    assert!(gpu.report.gather_rays > 0);
}

/// The cache build's miss lookups on the GPU (`CacheMissKernel`, reading the G-buffer where
/// the G-buffer pass left it, one bit per pixel back) find the same pixels as the CPU's
/// lookups over the read-back G-buffer, for each lookup structure and for caches from
/// empty to complete; a 45×37 film so the last word of bits is partial. Mismatches are
/// allowed only at validity-boundary ties (below 0.1 % of the usable pixels).
#[test]
fn gpu_miss_lookups_find_the_cpu_misses() {
    use rayflow::pipeline::gpu::GpuOptions;
    use rayflow::render_cache::gpu::{build_cache_gpu, GpuPasses};
    use rayflow::render_cache::{cpu_misses, CacheBuildOptions, CachePasses};
    let Some(ctx) = gpu_or_skip!() else { return };
    let v = rayflow::config::Variant::default()
        .with_overrides(&[
            "cache.sectors_theta=4".into(),
            "cache.sectors_phi=12".into(),
            "cache.quad_size=16".into(),
        ])
        .unwrap();
    let res = gpu_common::resources("cornell-teapot", 45, 37, &v);
    let o = CacheBuildOptions::default();
    let gopts = GpuOptions::default();
    let built = build_cache_gpu(ctx.clone(), &res, &v, &o, &gopts, 1).unwrap();
    let all = &built.cache.records;
    assert!(all.len() > 20, "{} records", all.len());
    let mut passes = GpuPasses::new(ctx.clone(), &res, &v, &o, &gopts).unwrap();
    passes.gbuffer().unwrap();
    let g = passes.read_gbuffer().unwrap();
    let usable = g.usable.iter().filter(|&&u| u).count();
    assert!(usable > 1000, "{usable} usable pixels");
    for kind in LookupKind::ALL {
        for n in [0, all.len() / 8, all.len() / 2, all.len()] {
            let records = all[..n].to_vec();
            let cache = IrradianceCache::new(records.clone(), kind, built.cache.params);
            let gpu = passes.misses(&cache, &g).unwrap();
            let cpu = cpu_misses(&cache, &g);
            assert!(gpu.windows(2).all(|w| w[0] < w[1]), "GPU misses ascending");
            let (gs, cs): (
                std::collections::BTreeSet<u32>,
                std::collections::BTreeSet<u32>,
            ) = (gpu.iter().copied().collect(), cpu.iter().copied().collect());
            let mut ties = 0;
            for &i in gs.symmetric_difference(&cs) {
                let i = i as usize;
                assert!(g.usable[i], "{kind:?} {n} records: pixel {i} is not usable");
                let (p, nrm) = (g.position[i], g.shading_normal[i]);
                assert!(
                    at_validity_boundary(&records, p, nrm, &built.cache.params),
                    "{kind:?}, {n} records: pixel {i} is a miss on the {} only",
                    if gs.contains(&(i as u32)) {
                        "GPU"
                    } else {
                        "CPU"
                    }
                );
                ties += 1;
            }
            assert!(ties * 1000 <= usable, "{kind:?} {n} records: {ties} ties");
            if n == 0 {
                assert_eq!(
                    gpu.len(),
                    usable,
                    "an empty cache misses every usable pixel"
                );
            }
            eprintln!(
                "{kind:?}, {n} records: {} misses of {usable}, {ties} ties",
                gpu.len()
            );
        }
    }
}

/// The placement quadtree on the GPU (`GBufferIo::place`, reading the G-buffer where its
/// pass left it) places the CPU's candidates over the same G-buffer, for initial quads of
/// 8 to 64 pixels and thresholds that subdivide little or much, on a 61×45 film so the
/// edge quads are partial; and counts the same usable pixels.
#[test]
fn gpu_placement_places_the_cpu_candidates() {
    use rayflow::gi::cache::{place, GBufferView};
    use rayflow::pipeline::gpu::GpuOptions;
    use rayflow::render_cache::gpu::GpuPasses;
    use rayflow::render_cache::{placement_params, CacheBuildOptions, CachePasses};
    let Some(ctx) = gpu_or_skip!() else { return };
    for (quad, min, threshold) in [(16, 2, 8.0), (8, 1, 2.0), (64, 4, 16.0), (32, 0, 0.5)] {
        let v = rayflow::config::Variant::default()
            .with_overrides(&[
                "cache.sectors_theta=4".into(),
                "cache.sectors_phi=12".into(),
                format!("cache.quad_size={quad}"),
                format!("cache.quad_min={min}"),
                format!("cache.position_threshold={threshold}"),
            ])
            .unwrap();
        let res = gpu_common::resources("cornell-teapot", 61, 45, &v);
        let o = CacheBuildOptions::default();
        let mut passes = GpuPasses::new(ctx.clone(), &res, &v, &o, &GpuOptions::default()).unwrap();
        let size_only = passes.gbuffer().unwrap();
        let pp = placement_params(&v, 61, 45);
        let gpu = passes.place(&size_only, &pp).unwrap();
        let g = passes.read_gbuffer().unwrap();
        let view = GBufferView {
            width: g.width,
            height: g.height,
            position: &g.position,
            footprint: &g.footprint,
            normal: &g.shading_normal,
            usable: &g.usable,
        };
        let cpu = place(&view, &pp);
        let what = format!("quad {quad}, min {min}, threshold {threshold}");
        assert!(cpu.len() > 20, "{what}: {} candidates", cpu.len());
        assert_eq!(gpu, cpu, "{what}: the GPU's candidates");
        assert_eq!(
            passes.usable_pixels(&size_only),
            g.usable.iter().filter(|&&u| u).count(),
            "{what}: usable pixels"
        );
        eprintln!("{what}: {} candidates", cpu.len());
    }
}

/// A time budget that the cache build uses up still gets its first pass, on the CPU and the
/// GPU: every pixel has a sample and the image is lit (it used to be black, 0 spp).
#[test]
fn direct_cache_with_a_spent_time_budget_still_renders_one_pass() {
    use rayflow::config::Variant;
    use rayflow::pipeline::gpu::GpuOptions;
    use rayflow::render::{Budget, RenderOptions};
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = std::sync::Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    let o = RenderOptions {
        width: 24,
        height: 24,
        budget: Budget::Seconds(1e-6),
        progress: false,
        tile: 16,
        part: None,
    };
    let v = Variant::default()
        .with_overrides(&["integrator=\"direct+cache\"".into()])
        .unwrap();
    let cpu = rayflow::render::render(scene.clone(), &v, &o).unwrap();
    let target = gpu_common::target(&ctx, &GpuOptions::default());
    let gpu = rayflow::render::render_on(&target, scene, &v, &o)
        .unwrap()
        .report;
    for (name, r) in [("cpu", &cpu), ("gpu", &gpu)] {
        assert!(r.spp >= 1.0, "{name}: {} spp", r.spp);
        let lit = gpu_common::stats(r).iter().filter(|x| x.0 > 0.0).count();
        assert!(lit > 24 * 24 / 2, "{name}: only {lit} of 576 pixels lit");
    }
}

/// A gather batch's loop length is known from the gather's depth, so the first batch of
/// the first build reads its counters back once, as later ones do (the set-up's warm-up
/// once left its own one-record loop length behind, and the first batch needed two).
#[test]
fn the_first_gather_batch_reads_back_once() {
    use rayflow::pipeline::gpu::GpuOptions;
    use rayflow::render_cache::gpu::GpuPasses;
    use rayflow::render_cache::{placement_params, CacheBuildOptions, CachePasses};
    let Some(ctx) = gpu_or_skip!() else { return };
    let v = rayflow::config::Variant::default()
        .with_overrides(&[
            "cache.sectors_theta=4".into(),
            "cache.sectors_phi=12".into(),
        ])
        .unwrap();
    let res = gpu_common::resources("cornell-teapot", 48, 36, &v);
    let o = CacheBuildOptions::default();
    let mut passes = GpuPasses::new(ctx.clone(), &res, &v, &o, &GpuOptions::default()).unwrap();
    let g = passes.gbuffer().unwrap();
    let candidates = passes.place(&g, &placement_params(&v, 48, 36)).unwrap();
    assert!(candidates.len() > 10, "{} candidates", candidates.len());
    for batch in 0..2 {
        let before = passes.gather_syncs();
        let records = passes.gather(&g, &candidates, 0, None).unwrap();
        assert_eq!(records.len(), candidates.len());
        assert_eq!(
            passes.gather_syncs() - before,
            1,
            "gather {batch}: readbacks of one batch"
        );
    }
}

/// The GPU build under a spent time limit gathers nothing and says so (the CPU's twin is
/// tests/cache.rs).
#[test]
fn a_spent_time_limit_stops_the_gpu_build_before_its_gathers() {
    use rayflow::pipeline::gpu::GpuOptions;
    use rayflow::render_cache::CacheBuildOptions;
    let Some(ctx) = gpu_or_skip!() else { return };
    let v = rayflow::config::Variant::default();
    let res = gpu_common::resources("cornell", 32, 32, &v);
    let o = CacheBuildOptions {
        include_emitted: false,
        time_limit: Some(std::time::Duration::ZERO),
    };
    let built =
        rayflow::render_cache::gpu::build_cache_gpu(ctx, &res, &v, &o, &GpuOptions::default(), 1)
            .unwrap();
    assert_eq!(built.report.records, 0);
    assert!(built.report.time_limited);
}

/// A compute pass (the cache build's kernels are ones) binds by the names its WGSL
/// declares: a buffer it does not declare, or one of its bindings left out or given twice,
/// is an error naming it, and a pass bound right runs (here: b = a + p.x).
#[test]
fn compute_passes_bind_by_the_names_their_wgsl_declares() {
    use rayflow::pipeline::gpu::{wgpu, ComputePass, GpuError, ShaderLibrary};
    let Some(ctx) = gpu_or_skip!() else { return };
    let src = "@group(0) @binding(0) var<storage, read> a: array<u32>;\n\
               @group(0) @binding(1) var<storage, read_write> b: array<u32>;\n\
               @group(0) @binding(2) var<uniform> p: vec4<u32>;\n\
               @compute @workgroup_size(64)\n\
               fn add_main(@builtin(global_invocation_id) g: vec3<u32>) {\n\
                   if (g.x < arrayLength(&a)) { b[g.x] = a[g.x] + p.x; }\n}\n";
    let composed = ShaderLibrary::new()
        .compose_source("add", src, &[])
        .unwrap();
    let pass = ComputePass::new(ctx.clone(), "add", &composed, "add_main", &[]).unwrap();
    use wgpu::BufferUsages as U;
    let input: Vec<u32> = (0..100).collect();
    let a = ctx
        .buffer_init("a", bytemuck::cast_slice(&input), U::STORAGE)
        .unwrap();
    let b = ctx.buffer("b", 400, U::STORAGE | U::COPY_SRC).unwrap();
    let p = ctx
        .buffer_init("p", bytemuck::cast_slice(&[7u32, 0, 0, 0]), U::UNIFORM)
        .unwrap();
    let err = |r: Result<wgpu::BindGroup, GpuError>| r.expect_err("an error").to_string();
    let unknown = err(pass.bind(&[("a", &a), ("b", &b), ("p", &p), ("c", &a)]));
    assert!(unknown.contains("no binding c"), "{unknown}");
    let missing = err(pass.bind(&[("a", &a), ("b", &b)]));
    assert!(
        missing.contains("binding p must be given once"),
        "{missing}"
    );
    let twice = err(pass.bind(&[("a", &a), ("a", &a), ("b", &b), ("p", &p)]));
    assert!(twice.contains("binding a must be given once"), "{twice}");
    let group = pass.bind(&[("p", &p), ("b", &b), ("a", &a)]).unwrap();
    let mut enc = ctx
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
    pass.encode(&mut enc, &[&group], pass.workgroups(100));
    ctx.queue.submit([enc.finish()]);
    let out: Vec<u32> = bytemuck::pod_collect_to_vec(&ctx.read_buffer(&b, 0, 400).unwrap());
    assert_eq!(out, (7..107).collect::<Vec<u32>>());
}
