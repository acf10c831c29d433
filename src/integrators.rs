//! Integrators assembled as graphs of kernels: `path` (unbiased, all bounces), `direct`
//! (emission + direct light at the first hit), `direct+cache` (direct light plus the
//! irradiance cache at the first hit) and `hybrid`. The cache's own passes (G-buffer,
//! gather) are graphs of the same kernels, declared with the cache build
//! (`kernels::cache_build::graphs`) and re-exported here.

use std::sync::{Arc, Mutex};

use rayflow_gi::cache::IrradianceCache;
use rayflow_kernels::config::{Integrator, Variant};
use rayflow_kernels::{
    cache_lookup::{CacheLookup, LookupSchedule},
    intersect::Intersect,
    material::Material,
    miss_log::{MissLog, MissPoint},
    raygen::Raygen,
    shade::Shade,
    shadow::Shadow,
    slots,
    store::Store,
    traverse::Traverse,
    SceneResources,
};
use rayflow_pipeline::{BounceLoop, GraphSpec, PipelineError};

/// A graph of the kernels, or why the variant cannot have it.
pub use rayflow_kernels::cache_build::graphs::GraphResult;
pub use rayflow_kernels::cache_build::graphs::{
    build_gather_graph, build_gbuffer_graph, gather_variant, sector_layout, ward_params,
};
use rayflow_kernels::cache_build::graphs::{cache_slots, has_lights};
use rayflow_scenes::SceneFeatures;

/// Build `spec` without the stages the variant removes (`graph.remove`): an unknown name is
/// an error about that key.
fn build(
    spec: GraphSpec<SceneResources>,
    features: &SceneFeatures,
    variant: &Variant,
) -> GraphResult {
    spec.build(features, &variant.graph.remove)
        .map_err(|e| match e {
            PipelineError::UnknownStage { .. } => {
                variant.error("graph.remove", e.to_string()).into()
            }
            e => e.into(),
        })
}

/// The pipeline graph of the variant's integrator for a scene, validated and pruned.
pub fn build_graph(features: &SceneFeatures, variant: &Variant) -> GraphResult {
    build_graph_with(features, variant, None)
}

/// The one dispatch from the variant's integrator to its graph, for every render and
/// backend: `direct+cache` and `hybrid` over `cache` (the cache is built at render time;
/// without one, as `rayflow graph` shows it, over an empty one), `path` and `direct` without.
pub fn build_graph_with(
    features: &SceneFeatures,
    variant: &Variant,
    cache: Option<Arc<IrradianceCache>>,
) -> GraphResult {
    let cache = || {
        cache.unwrap_or_else(|| {
            Arc::new(IrradianceCache::empty(
                variant.cache.lookup,
                ward_params(variant),
            ))
        })
    };
    match variant.integrator {
        Integrator::DirectCache => return build_direct_cache_graph(features, variant, cache()),
        Integrator::Hybrid => return build_hybrid_graph(features, variant, cache(), None),
        Integrator::Path | Integrator::Direct => {}
    }
    let mut spec = GraphSpec {
        name: format!("{} integrator", variant.integrator),
        slots: slots::declarations(),
        stages: vec![
            Arc::new(Raygen::for_scene(features)),
            Arc::new(Traverse),
            Arc::new(Intersect),
            Arc::new(Shadow {
                rays_per_point: variant.shadow.rays,
            }),
            Arc::new(Shade::for_scene(features, variant)),
            Arc::new(Material::for_scene(features, variant)),
            Arc::new(Store),
        ],
        bounce: Some(BounceLoop {
            first: "traverse",
            last: "material",
            queue: slots::LIVE,
        }),
        inputs: vec![slots::WORK, slots::FILM],
    };
    // traversal.scheme = split: traverse/intersect with a leaf list (kernels::traverse).
    rayflow_kernels::scheme::apply_scheme(&mut spec, variant);
    build(spec, features, variant)
}

/// The hybrid's [`LookupSchedule`]: `cache.final_gather_from`, `cache.path_from`.
pub fn lookup_schedule(variant: &Variant) -> LookupSchedule {
    LookupSchedule {
        deeper_from: variant.cache.final_gather_from,
        path_from: variant.cache.path_from,
    }
}

/// The variant of the hybrid's path-traced samples (those from `cache.path_from` on): the
/// same settings with `path`'s graph.
pub fn path_variant(variant: &Variant) -> Variant {
    let mut v = variant.clone();
    v.integrator = Integrator::Path;
    v
}

/// `direct+cache`: emission and light-sampled direct light at the first hit (no MIS: no
/// BSDF-sampled bounce follows), plus the cache's indirect irradiance there. No bounce loop.
pub fn build_direct_cache_graph(
    features: &SceneFeatures,
    variant: &Variant,
    cache: Arc<IrradianceCache>,
) -> GraphResult {
    let spec = GraphSpec {
        name: "direct+cache integrator".into(),
        slots: cache_slots(),
        stages: vec![
            Arc::new(Raygen::for_scene(features)),
            Arc::new(Traverse),
            Arc::new(Intersect),
            Arc::new(Shadow {
                rays_per_point: variant.shadow.rays,
            }),
            Arc::new(Shade {
                shadow_rays: variant.shadow.rays,
                direct: has_lights(features),
                mis: false,
                hybrid: false,
            }),
            Arc::new(CacheLookup {
                cache,
                schedule: LookupSchedule::default(),
            }),
            Arc::new(Store),
        ],
        bounce: None,
        inputs: vec![slots::WORK, slots::FILM],
    };
    build(spec, features, variant)
}

/// `hybrid` (the paper's renderer): camera paths with light-sampled direct light at every
/// vertex (`shadow.rays` per vertex for soft shadows) and the irradiance cache for the
/// indirect light of diffuse lobes: a cache hit ends a diffuse path and lets a glossy one
/// continue through its glossy lobe only; mirror and glass bounces continue as in `path`;
/// a miss continues as in `path` (all lobes), so it costs samples, not energy. The lookup
/// runs before shade so shade can weight light samples against the continuation that
/// material then takes. `miss_log` (the driver's miss passes) records the misses; those
/// passes look up at every sample, the render by the variant's [`lookup_schedule`].
pub fn build_hybrid_graph(
    features: &SceneFeatures,
    variant: &Variant,
    cache: Arc<IrradianceCache>,
    miss_log: Option<Arc<Mutex<Vec<MissPoint>>>>,
) -> GraphResult {
    let mut stages: Vec<Arc<dyn rayflow_pipeline::Stage<SceneResources>>> = vec![
        Arc::new(Raygen::for_scene(features)),
        Arc::new(Traverse),
        Arc::new(Intersect),
        Arc::new(Shadow {
            rays_per_point: variant.shadow.rays,
        }),
        Arc::new(CacheLookup {
            cache,
            schedule: match miss_log {
                Some(_) => LookupSchedule::default(),
                None => lookup_schedule(variant),
            },
        }),
    ];
    if let Some(log) = miss_log {
        stages.push(Arc::new(MissLog { log }));
    }
    stages.extend([
        Arc::new(Shade::for_scene(features, variant)) as Arc<dyn rayflow_pipeline::Stage<_>>,
        Arc::new(Material::for_scene(features, variant)),
        Arc::new(Store),
    ]);
    let mut spec = GraphSpec {
        name: "hybrid integrator".into(),
        slots: cache_slots(),
        stages,
        bounce: Some(BounceLoop {
            first: "traverse",
            last: "material",
            queue: slots::LIVE,
        }),
        inputs: vec![slots::WORK, slots::FILM],
    };
    // traversal.scheme = split: as in `path`.
    rayflow_kernels::scheme::apply_scheme(&mut spec, variant);
    build(spec, features, variant)
}
