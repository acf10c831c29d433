//! Every WGSL module parses and validates with naga, alone (shared modules) and as the
//! composed shader of every stage (with the generated slot accessors) for each
//! specialisation the stages have; an undeclared column access does not compile. No device.

use std::sync::Arc;

use rayflow::config::Variant;
use rayflow::integrators::build_graph;
use rayflow::kernels::gpu::{library, MODULES};
use rayflow::kernels::slots;
use rayflow::pipeline::gpu::{
    compose_graph, compose_stage, validate_wgsl, ArenaLayout, GpuOptions,
};
use rayflow::pipeline::Sizes;
use rayflow::pipeline::WorkDistribution;
use rayflow::scenes::builtin;

const SHARED: &[&str] = &[
    "scene",
    "frame",
    "sampler",
    "camera",
    "offset",
    "triangle",
    "bvh2",
    "lights",
    "bsdf",
    "slab",
    "bvh2_stackless",
    "cwbvh",
    "kdtree",
    "accel",
    "pose",
    "accel_at",
    "two_level",
];
const STATS: &[&str] = &[
    slots::COUNT_RAYS,
    slots::COUNT_SHADOW_RAYS,
    slots::COUNT_BAD_SAMPLES,
    slots::COUNT_PATHS,
];

fn sizes(v: &Variant) -> Sizes {
    Sizes {
        path_pool: 1024,
        pixels: 256,
        per_path: vec![(slots::SHADOW_PER_PATH, v.shadow.rays as usize)],
    }
}

#[test]
fn shared_modules_validate_alone() {
    let lib = library();
    for name in SHARED {
        let c = lib
            .compose(name, &[])
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        validate_wgsl(&c).unwrap_or_else(|e| panic!("module {name}: {e}"));
    }
    // The cache lookup, compiled for each structure's walk.
    for kind in rayflow::gi::cache::LookupKind::ALL {
        let c = rayflow::kernels::gpu::library_with_cache(kind)
            .compose("cache_lookup", &[])
            .unwrap_or_else(|e| panic!("cache_lookup, {}: {e}", kind.name()));
        validate_wgsl(&c).unwrap_or_else(|e| panic!("cache_lookup, {}: {e}", kind.name()));
    }
    // Every file is in the library.
    assert_eq!(
        MODULES.len()
            + rayflow::kernels::accels::walks().len()
            + rayflow::gi::cache::LookupKind::ALL.len()
            + 6,
        lib.names().count(),
        "the .wgsl files, the accels' and the lookups' walks, and the generated float_caps, walk_stack, bvh_layout, two_level_layout, cache_walk and scene_tables"
    );
}

#[test]
fn every_stage_validates_for_each_specialisation() {
    let lib = library();
    let cornell = builtin("cornell").unwrap().unwrap();
    let mut thin = cornell.clone();
    thin.camera.aperture = 0.05;
    let furnace = builtin("furnace").unwrap().unwrap();
    let base = Variant::default();
    let cases: Vec<(&str, rayflow::scenes::Scene, Variant)> = vec![
        ("cornell path", cornell.clone(), base.clone()),
        (
            "cornell direct",
            cornell.clone(),
            base.with_overrides(&["integrator=direct".into()]).unwrap(),
        ),
        (
            "cornell 4 shadow rays, no rr",
            cornell.clone(),
            base.with_overrides(&["shadow.rays=4".into(), "path.rr=false".into()])
                .unwrap(),
        ),
        ("thin lens", thin, base.clone()),
        ("furnace", furnace, base.clone()),
    ];
    let mut shaders = 0;
    // The other generated variants of the library: stackless BVH, fused-FMA division.
    let caps = rayflow::kernels::gpu::float_caps::FloatCaps {
        fma_fused: true,
        div_exact: false,
    };
    let other = rayflow::kernels::gpu::library_for(
        caps,
        rayflow::config::Accel::Bvh2Stackless.gpu_walk().unwrap(),
    );
    let g = build_graph(&cornell.features(), &base).unwrap();
    shaders += compose_graph(
        &g,
        &sizes(&base),
        STATS,
        &other,
        "scene",
        &GpuOptions::default(),
    )
    .unwrap()
    .len();
    for (what, scene, v) in cases {
        let g = build_graph(&scene.features(), &v).unwrap();
        for distribution in [
            WorkDistribution::Plain,
            WorkDistribution::PersistentStatic,
            WorkDistribution::PersistentAtomic,
        ] {
            let o = GpuOptions {
                distribution,
                ..GpuOptions::default()
            };
            let stages = compose_graph(&g, &sizes(&v), STATS, &lib, "scene", &o)
                .unwrap_or_else(|e| panic!("{what}, {distribution:?}: {e}"));
            assert_eq!(stages.len(), g.order.len());
            shaders += stages.len();
        }
    }
    assert!(shaders >= 25);
}

#[test]
fn undeclared_column_does_not_compile() {
    let lib = library();
    let scene = builtin("cornell").unwrap().unwrap();
    let v = Variant::default();
    let g = build_graph(&scene.features(), &v).unwrap();
    let layout = ArenaLayout::new(&g.slots, &sizes(&v), STATS, u32::MAX as u64).unwrap();
    let i = g
        .stage_names()
        .iter()
        .position(|n| *n == "traverse")
        .unwrap();
    let st = Arc::clone(g.stage(i));
    let k = st.gpu_kernel().unwrap();
    // Drop the declaration of hits.t from the writes: the kernel's set_hits_t must not resolve.
    let writes: Vec<_> = st
        .writes()
        .into_iter()
        .filter(|u| u.column != "t")
        .collect();
    let c = compose_stage(
        &layout,
        &k,
        "traverse",
        "",
        &st.reads(),
        &writes,
        64,
        &lib,
        "scene",
        rayflow::pipeline::gpu::arena::Distribution::Plain,
    )
    .unwrap();
    let e = validate_wgsl(&c).unwrap_err();
    assert!(e.contains("set_hits_t"), "{e}");
    assert!(
        e.contains("traverse:"),
        "the error names the module and line: {e}"
    );
}

#[test]
fn a_1080p_render_fits_the_default_eight_storage_buffers() {
    // Default limits: 8 storage buffers per stage, 128 MiB per binding.
    let scene = builtin("cornell").unwrap().unwrap();
    let v = Variant::default();
    let g = build_graph(&scene.features(), &v).unwrap();
    let sizes = Sizes {
        path_pool: v.pool.paths,
        pixels: 1920 * 1080,
        per_path: vec![(slots::SHADOW_PER_PATH, 1)],
    };
    let layout = ArenaLayout::new(&g.slots, &sizes, STATS, 128 << 20).unwrap();
    // arenas + counters + the scene's five storage buffers (scene.wgsl).
    let storage = layout.arenas.len() + 1 + 5;
    assert!(
        storage <= 8,
        "{storage} storage buffers: {:?}",
        layout.arenas
    );
}

#[test]
fn cache_graphs_validate_for_both_float_libraries() {
    // direct+cache (cache_lookup), the cache's G-buffer pass (gbuffer) and its gather pass
    // (gather_raygen, gather_hit, gather_reduce), emitted light on and off.
    use rayflow::integrators::{build_direct_cache_graph, build_gather_graph, build_gbuffer_graph};
    let cornell = builtin("cornell").unwrap().unwrap();
    let f = cornell.features();
    let v = Variant::default();
    let caps = rayflow::kernels::gpu::float_caps::FloatCaps {
        fma_fused: true,
        div_exact: false,
    };
    let libs = [
        library(),
        rayflow::kernels::gpu::library_for(caps, rayflow::kernels::gpu::default_walk()),
    ];
    let empty = std::sync::Arc::new(rayflow::gi::cache::IrradianceCache::empty(
        rayflow::gi::cache::LookupKind::Octree,
        rayflow::gi::cache::WardParams::default(),
    ));
    let stats: Vec<&str> = STATS
        .iter()
        .copied()
        .chain([slots::COUNT_CACHE_LOOKUPS, slots::COUNT_CACHE_MISSES])
        .collect();
    // The hybrid integrator's graph (shade and material with HYBRID), on a glossy scene
    // so the glossy-lobe continuation is compiled too.
    let glossy = rayflow::scenes::load_scene(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/data/cornell_glossy/scene.toml"
    ))
    .unwrap();
    let hv = v.with_overrides(&["integrator=hybrid".into()]).unwrap();
    let hybrid_graphs = [
        rayflow::integrators::build_hybrid_graph(&f, &hv, empty.clone(), None).unwrap(),
        rayflow::integrators::build_hybrid_graph(&glossy.features(), &hv, empty.clone(), None)
            .unwrap(),
    ];
    let graphs = [
        build_direct_cache_graph(&f, &v, empty).unwrap(),
        build_gbuffer_graph(&f, &v).unwrap(),
        build_gather_graph(&f, &v, false).unwrap(),
        build_gather_graph(&f, &v, true).unwrap(),
    ];
    for lib in &libs {
        for g in graphs.iter().chain(&hybrid_graphs) {
            let stages = compose_graph(g, &sizes(&v), &stats, lib, "scene", &GpuOptions::default())
                .unwrap_or_else(|e| panic!("{}: {e}", g.to_text()));
            assert_eq!(stages.len(), g.order.len());
        }
    }
}
