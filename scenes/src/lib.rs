//! rayflow-scenes: the scene model (camera, materials, flattened world-space triangles,
//! point lights), loaders for Wavefront OBJ/MTL (also `.obj.gz`), TOML scene files and scene
//! folders, the built-in scenes, and `SceneFeatures` (what a scene needs from the pipeline).
//!
//! Conventions (DESIGN §6): right-handed, y up; `Ke` is emitted from the front face only,
//! front = counter-clockwise winding seen from the viewer; reflection is two-sided.

mod builtins;
mod camera;
mod error;
mod features;
mod geometry;
mod load;
mod material;
mod mtl_check;
mod obj;
mod obj_check;
mod shapes;
mod toml_scene;
mod validate;

pub use glam::{Vec2, Vec3};

pub use builtins::{builtin, builtin_names, furnace};
pub use error::SceneError;
pub use features::SceneFeatures;
pub use load::load_scene;
pub use obj::{load_obj, load_obj_str};
pub use shapes::{box_mesh, uv_sphere};

/// A thin-lens camera; `aperture == 0` is a pinhole.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    /// Full vertical field of view, degrees.
    pub vfov_deg: f32,
    /// Lens radius in scene units; 0 = pinhole.
    pub aperture: f32,
    /// Distance to the plane in focus; by default |target - eye|.
    pub focus_distance: f32,
    /// Shutter open and close times; [0, 0] by default.
    pub shutter: [f32; 2],
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum MaterialKind {
    /// Lambert, albedo `kd`.
    Diffuse,
    /// `kd`/π plus `ks` times a GGX lobe (Smith G, no Fresnel), roughness `alpha`.
    Glossy,
    /// Perfect specular reflection with reflectance `ks`.
    Mirror,
    /// Smooth dielectric with index of refraction `ior`.
    Dielectric,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    pub kind: MaterialKind,
    pub kd: Vec3,
    pub ks: Vec3,
    pub ns: f32,
    /// GGX roughness, sqrt(2/(ns+2)).
    pub alpha: f32,
    /// Emitted radiance from the front face (linear RGB).
    pub ke: Vec3,
    pub ior: f32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointLight {
    pub position: Vec3,
    /// Radiant intensity, W/sr per channel.
    pub intensity: Vec3,
}

/// World-space geometry of the whole scene, flattened (transforms applied).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Geometry {
    /// Vertices.
    pub positions: Vec<Vec3>,
    /// Per-vertex unit shading normals: either empty or `positions.len()`.
    pub normals: Vec<Vec3>,
    /// Indices into `positions` (and `normals`); counter-clockwise = front.
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle, index into `Scene::materials`.
    pub tri_material: Vec<u32>,
    /// Per triangle, index into `Scene::objects`.
    pub tri_object: Vec<u32>,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObjectInfo {
    pub name: String,
    /// The file it came from, or "builtin".
    pub source: String,
}

#[derive(Clone, Debug)]
pub struct Scene {
    pub name: String,
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    pub geometry: Geometry,
    pub materials: Vec<Material>,
    pub objects: Vec<ObjectInfo>,
    pub point_lights: Vec<PointLight>,
}

impl Scene {
    /// What this scene needs: see [`SceneFeatures`].
    pub fn features(&self) -> SceneFeatures {
        features::compute(self)
    }

    /// The three world-space vertices of triangle `i`.
    pub fn triangle(&self, i: usize) -> [Vec3; 3] {
        let t = self.geometry.triangles[i];
        let p = &self.geometry.positions;
        [p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]]
    }

    /// The material of triangle `i`.
    pub fn triangle_material(&self, i: usize) -> &Material {
        &self.materials[self.geometry.tri_material[i] as usize]
    }

    /// Finite positions and normals, indices and material/object ids in range, a usable
    /// camera and film, sane material parameters, at least one triangle.
    pub fn validate(&self) -> Result<(), SceneError> {
        validate::validate(self)
    }
}
