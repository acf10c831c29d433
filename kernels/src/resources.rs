//! What the kernels read besides slots: the scene, its accel, lights, BSDFs, camera and the
//! kernel settings resolved from the variant.

use std::sync::Arc;

use crate::config::{Integrator, LightSamplerKind, SamplerKind, Variant};
use rayflow_accel::Accel;
use rayflow_scenes::Scene;

use crate::bsdf::Bsdf;
use crate::camera::CameraModel;
use crate::lights::LightSampler;

#[derive(Clone, Debug)]
pub struct KernelSettings {
    pub seed: u64,
    pub sampler: SamplerKind,
    pub max_depth: u32,
    pub rr: bool,
    pub rr_start_depth: u32,
    pub shadow_rays: u32,
    /// How light samples pick their light (`lights.sampler`).
    pub light_sampler: LightSamplerKind,
    /// `direct`: no bounce after the first hit.
    pub direct_only: bool,
    /// `texture.mip`: primary hits read textures at their ray footprint's mip level.
    pub texture_mips: bool,
}

impl KernelSettings {
    pub fn from_variant(v: &Variant) -> KernelSettings {
        KernelSettings {
            seed: v.seed,
            sampler: v.sampler.kind,
            max_depth: v.path.max_depth,
            rr: v.path.rr,
            rr_start_depth: v.path.rr_start_depth,
            shadow_rays: v.shadow.rays,
            light_sampler: v.lights.sampler,
            direct_only: v.integrator == Integrator::Direct,
            texture_mips: v.texture.mip,
        }
    }
}

pub struct SceneResources {
    pub scene: Arc<Scene>,
    pub accel: Box<dyn Accel>,
    pub lights: LightSampler,
    pub bsdfs: Vec<Bsdf>,
    pub camera: CameraModel,
    pub settings: KernelSettings,
}

impl SceneResources {
    pub fn new(
        scene: Arc<Scene>,
        accel: Box<dyn Accel>,
        width: u32,
        height: u32,
        settings: KernelSettings,
    ) -> Self {
        let lights = LightSampler::with_kind(&scene, settings.light_sampler);
        let bsdfs = scene.materials.iter().map(Bsdf::from_material).collect();
        let camera = CameraModel::new(&scene.camera, width, height);
        SceneResources {
            scene,
            accel,
            lights,
            bsdfs,
            camera,
            settings,
        }
    }

    /// The spread angle of a camera ray's cone (a pixel's height at unit distance along the
    /// view axis), what a primary hit's texture lookups filter over (texture.rs's
    /// `lod_base`); 0, level 0 everywhere, where `texture.mip` is off.
    pub fn pixel_spread(&self) -> f32 {
        if self.settings.texture_mips {
            2.0 * self.camera.tan_half_y / self.camera.height as f32
        } else {
            0.0
        }
    }
}
