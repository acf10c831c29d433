//! `SceneFeatures`: what a scene needs, for pruning pipeline stages.

use crate::{MaterialKind, Scene};

/// Facts about a scene that decide which pipeline stages it needs.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SceneFeatures {
    pub triangle_count: usize,
    /// Triangles whose material has `ke > 0`.
    pub emissive_triangles: usize,
    pub point_lights: usize,
    pub spot_lights: usize,
    pub directional_lights: usize,
    /// Material kinds among the materials that triangles use.
    pub has_diffuse: bool,
    pub has_glossy: bool,
    pub has_mirror: bool,
    pub has_dielectric: bool,
    /// A thin lens (aperture > 0).
    pub has_aperture: bool,
    /// Moving instances under a shutter interval of non-zero length: rays need a time.
    pub has_motion: bool,
    /// Triangles placed by instances (static or moving): a two-level accel.
    pub instances: usize,
    /// Per-vertex shading normals present.
    pub has_shading_normals: bool,
    /// An environment that emits (rays that miss see it; light sampling picks it).
    pub has_environment: bool,
    /// A material that triangles use cuts rays out (`AlphaMode::Mask` or `Blend`).
    pub has_cutouts: bool,
}

impl SceneFeatures {
    /// Point, spot and directional lights: delta lights, which only light sampling reaches.
    pub fn delta_lights(&self) -> usize {
        self.point_lights + self.spot_lights + self.directional_lights
    }
}

pub(crate) fn compute(scene: &Scene) -> SceneFeatures {
    let g = &scene.geometry;
    let mut used = vec![0usize; scene.materials.len()];
    for &m in &g.tri_material {
        if let Some(u) = used.get_mut(m as usize) {
            *u += 1;
        }
    }
    let mut f = SceneFeatures {
        triangle_count: g.triangles.len(),
        point_lights: scene.point_lights.len(),
        spot_lights: scene.spot_lights.len(),
        directional_lights: scene.directional_lights.len(),
        has_aperture: scene.camera.aperture > 0.0,
        has_motion: g.instancing.has_motion() && scene.camera.shutter[1] > scene.camera.shutter[0],
        instances: g.instancing.instances.len(),
        has_shading_normals: !g.normals.is_empty(),
        has_environment: scene.environment.as_ref().is_some_and(|e| !e.is_black()),
        ..Default::default()
    };
    for (m, &n) in scene.materials.iter().zip(&used) {
        if n == 0 {
            continue;
        }
        if m.is_emissive() {
            f.emissive_triangles += n;
        }
        if m.alpha_mode != crate::AlphaMode::Opaque {
            f.has_cutouts = true;
        }
        match m.kind {
            MaterialKind::Diffuse => f.has_diffuse = true,
            MaterialKind::Glossy => f.has_glossy = true,
            MaterialKind::Mirror => f.has_mirror = true,
            MaterialKind::Dielectric => f.has_dielectric = true,
        }
    }
    f
}
