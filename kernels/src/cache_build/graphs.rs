//! The cache build's passes as graphs of the kernels: the G-buffer pass (camera rays, first
//! hits kept per pixel) and the gather pass (sector rays from the records, traced and
//! shaded by the stages `path` uses, reduced per record), and the variant's settings they
//! and the cache's lookups read.

use std::sync::Arc;

use rayflow_gi::cache::{SectorLayout, WardParams};
use rayflow_pipeline::{BounceLoop, GraphSpec, SlotDecl, StageGraph};
use rayflow_scenes::SceneFeatures;

use crate::config::Variant;
use crate::gather::{GatherHit, GatherRaygen, GatherReduce, GATHER_FIRST_DEPTH};
use crate::gbuffer::GBufferStore;
use crate::intersect::Intersect;
use crate::material::Material;
use crate::raygen::Raygen;
use crate::shade::Shade;
use crate::shadow::Shadow;
use crate::slots;
use crate::traverse::Traverse;
use crate::SceneResources;

/// A cache pass's graph, or why the variant cannot have it.
pub type GraphResult = anyhow::Result<StageGraph<SceneResources>>;

/// Build a pass's graph: its variant removes no stage (`graph.remove` names stages of the
/// render graph), so any error is the graph's own.
fn build(
    spec: GraphSpec<SceneResources>,
    features: &SceneFeatures,
    variant: &Variant,
) -> GraphResult {
    Ok(spec.build(features, &variant.graph.remove)?)
}

/// The cache's Ward interpolation settings: `cache.accuracy`, `cache.behind_tolerance`.
pub fn ward_params(variant: &Variant) -> WardParams {
    WardParams {
        accuracy: variant.cache.accuracy,
        behind_tolerance: variant.cache.behind_tolerance,
    }
}

/// The gather's M×N sectors: `cache.sectors_theta`, `cache.sectors_phi`.
pub fn sector_layout(variant: &Variant) -> SectorLayout {
    SectorLayout {
        m: variant.cache.sectors_theta,
        n: variant.cache.sectors_phi,
    }
}

/// The path-tracing slots and the cache's (`gbuffer`, `gather_points`, ...).
pub fn cache_slots() -> Vec<SlotDecl> {
    let mut s = slots::declarations();
    s.extend(slots::cache_declarations());
    s
}

/// The variant for the cache's own passes: the user's stage removals name stages of the
/// render graph, not of these.
fn pass_variant(variant: &Variant) -> Variant {
    let mut v = variant.clone();
    v.graph.remove.clear();
    v
}

/// The variant the gather pass runs with: `shadow.rays` is the gather's own
/// `cache.shadow_rays` (shadow rays per gather hit), so the render's soft-shadow setting
/// does not multiply the cache build.
pub fn gather_variant(variant: &Variant) -> Variant {
    let mut v = pass_variant(variant);
    v.shadow.rays = variant.cache.shadow_rays;
    v
}

/// Light sampling present: emitters, delta lights or an emitting environment.
pub fn has_lights(f: &SceneFeatures) -> bool {
    f.emissive_triangles > 0 || f.delta_lights() > 0 || f.has_environment
}

/// The cache's G-buffer pass: one camera ray per pixel, its first hit kept per pixel.
pub fn build_gbuffer_graph(features: &SceneFeatures, variant: &Variant) -> GraphResult {
    let spec = GraphSpec {
        name: "cache G-buffer pass".into(),
        slots: cache_slots(),
        stages: vec![
            Arc::new(Raygen::for_scene(features)),
            Arc::new(Traverse),
            Arc::new(Intersect),
            Arc::new(GBufferStore),
        ],
        bounce: None,
        inputs: vec![slots::WORK],
    };
    build(spec, features, &pass_variant(variant))
}

/// The cache's gather pass: sector rays from the records, traced and shaded by the same
/// stages as `path` (direct light by shadow rays with MIS, further bounces path traced to
/// `cache.gather_depth`), reduced per record into irradiance and gradients.
pub fn build_gather_graph(
    features: &SceneFeatures,
    variant: &Variant,
    include_emitted: bool,
) -> GraphResult {
    let variant = &gather_variant(variant);
    let c = &variant.cache;
    let layout = sector_layout(variant);
    let spec = GraphSpec {
        name: "cache gather pass".into(),
        slots: cache_slots(),
        stages: vec![
            Arc::new(GatherRaygen {
                layout,
                include_emitted,
            }),
            Arc::new(Traverse),
            Arc::new(Intersect),
            Arc::new(GatherHit),
            Arc::new(Shadow {
                rays_per_point: variant.shadow.rays,
            }),
            Arc::new(Shade {
                shadow_rays: variant.shadow.rays,
                direct: has_lights(features),
                mis: features.emissive_triangles > 0,
                hybrid: false,
            }),
            Arc::new(Material {
                rr: c.gather_rr,
                rr_start_depth: GATHER_FIRST_DEPTH + c.gather_rr_start,
                max_depth: GATHER_FIRST_DEPTH + c.gather_depth,
                lobes: Material::for_scene(features, variant).lobes,
                hybrid: false,
                bounces: true,
            }),
            Arc::new(GatherReduce { layout }),
        ],
        bounce: Some(BounceLoop {
            first: "traverse",
            last: "material",
            queue: slots::LIVE,
        }),
        inputs: vec![slots::WORK, slots::GATHER_POINTS],
    };
    build(spec, features, variant)
}
