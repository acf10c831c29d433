//! Integrators assembled as graphs of kernels: `path` (unbiased, all bounces) and `direct`
//! (emission + direct light at the first hit).

use std::sync::Arc;

use rayflow_kernels::{
    intersect::Intersect, material::Material, raygen::Raygen, shade::Shade, shadow::Shadow, slots,
    store::Store, traverse::Traverse, SceneResources,
};
use rayflow_pipeline::{BounceLoop, GraphSpec, PipelineError, StageGraph, Variant};
use rayflow_scenes::SceneFeatures;

/// Integrator names this build knows.
pub const INTEGRATORS: &[&str] = &["path", "direct"];

/// The pipeline graph of the variant's integrator for a scene, validated and pruned.
pub fn build_graph(
    features: &SceneFeatures,
    variant: &Variant,
) -> Result<StageGraph<SceneResources>, PipelineError> {
    variant.check_name("integrator", &variant.integrator, INTEGRATORS)?;
    let spec = GraphSpec {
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
    spec.build(features, variant)
}
