//! rayflow-scenes: the scene model (camera, materials, flattened world-space triangles,
//! point, spot and directional lights), loaders for Wavefront OBJ/MTL (also `.obj.gz`), TOML
//! scene files and scene folders, the built-in scenes, and `SceneFeatures` (what a scene
//! needs from the pipeline).
//!
//! Conventions (DESIGN §6): right-handed, y up; `Ke` is emitted from the front face only,
//! front = counter-clockwise winding seen from the viewer; reflection is two-sided.
//!
//! MTL: `Kd` Lambert albedo; `Ks` > 0 → Glossy (GGX, α = sqrt(2/(Ns+2))); `illum 3`/`5` →
//! Mirror (reflectance `Ks`, or 1 if zero); `illum 7` → Dielectric (`Ni`, default 1.5);
//! precedence illum 7 > illum 3/5 > Ks > 0 > Diffuse. `Ke` emission. No `Kd`: grey 0.8 if the
//! material gives no `Ks`/`Ke` either, else 0. Objects without a material: grey 0.8.
//!
//! TOML scene file (all tables deny unknown keys; paths relative to the file):
//! ```toml
//! name = "optional"                 # default: the file stem
//! [camera]                          # optional: default the first built-in mesh's, else framed
//! eye = [278, 273, -800]
//! target = [278, 273, -799]
//! up = [0, 1, 0]                    # optional
//! vfov = 39.3                       # degrees, full vertical (alias vfov_deg); default 40
//! aperture = 0.0                    # lens radius; optional
//! focus_distance = 800              # optional, default |target - eye|
//! shutter = [0, 0]                  # optional; [open, close], close >= open
//! [film]                            # optional: default the built-in's, else 512x512
//! width = 256
//! height = 256
//! [[mesh]]                          # exactly one of file / builtin / shape
//! file = "scene.obj"                # .obj or .obj.gz; smooth = false drops its vertex normals
//! # builtin = "cornell"
//! # shape = "sphere", center = [..], radius = r, segments = 64, rings = 32, inward = false,
//! #         smooth = true (radial shading normals)
//! # shape = "box", min = [..], max = [..]
//! name = "optional object name (prefix for file/builtin objects)"
//! translate = [0, 0, 0]             # p' = translate + R · (scale ∘ p)
//! rotate_y_deg = 0                  # or rotate = [ax, ay, az] degrees: x first, then y, then z
//! scale = 1.0                       # scalar or [x, y, z]; a mirroring scale keeps front faces
//! material = "name"                 # all triangles get the [material.name] table's material
//! prototype = false                 # true: placed only by [[instance]] tables (needs name)
//! [[instance]]                      # a placement of a prototype mesh (see toml_instance.rs)
//! mesh = "name"                     # translate / rotate | rotate_y_deg / scale (> 0): pose at
//! [instance.close]                  # shutter open; close: pose at shutter close (moving)
//! [material.name]                   # overrides every MTL material of that name, or defines
//! kd = [0.6, 0.1, 0.1]              # one for `material = ...`; each key optional
//! ks = [0.3, 0.3, 0.3]
//! ns = 200
//! ke = [0, 0, 0]
//! ior = 1.5
//! kind = "glossy"                   # diffuse|glossy|mirror|dielectric; default derived
//! [environment]                     # optional: light from rays that leave the scene
//! radiance = [1, 1, 1]              # constant radiance; with a map, its per-channel scale
//! map = "sky.exr"                   # optional: equirectangular .exr or .hdr (environment.rs)
//! scale = 1.0                       # optional multiplier
//! rotation = 0                      # optional, degrees about +y
//! [[light]]
//! type = "point"                    # position, intensity (W/sr)
//! [[light]]
//! type = "spot"                     # a point shining into a cone, glTF's smooth falloff
//! position = [0, 5, 0]
//! direction = [0, -1, 0]            # the way it shines (any length > 0)
//! intensity = [100, 100, 100]       # W/sr on the axis
//! inner_angle = 0                   # degrees from the axis: full intensity inside, optional
//! outer_angle = 45                  # none beyond; 0 <= inner <= outer <= 90, outer > 0
//! [[light]]
//! type = "directional"              # parallel light from infinitely far
//! direction = [0, -1, 0]            # the way the light travels (any length > 0)
//! irradiance = [2, 2, 2]            # W/m² on a surface facing the light
//! [[light]]
//! type = "quad"                     # two emissive triangles facing cross(edge1, edge2)
//! corner = [213, 548.7, 227]
//! edge1 = [130, 0, 0]
//! edge2 = [0, 0, 105]
//! radiance = [17, 12, 4]
//! ```
//! A `[material.*]` table that neither overrides nor is used is an error (likely a typo).

mod builtins;
mod camera;
mod environment;
mod error;
mod features;
mod geometry;
mod gltf_scene;
mod instance;
mod load;
mod material;
mod mtl_check;
mod obj;
mod obj_check;
mod shapes;
pub mod stress;
mod texture;
mod toml_instance;
mod toml_scene;
mod validate;

pub use glam::{Vec2, Vec3};

pub use builtins::{builtin, builtin_names, furnace};
pub use environment::{load_env_map, EnvMap, Environment};
pub use error::{GltfProblem, SceneError};

pub use features::SceneFeatures;
pub use instance::{Instance, Instancing, Pose};
pub use load::load_scene;
pub use obj::{load_obj, load_obj_str, ObjData};
pub use shapes::{box_mesh, uv_sphere};
pub use texture::{srgb_to_linear, MipLevel, Texture, UvTransform, Wrap};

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

/// How a material's opacity (`Material::opacity` times its base texture's alpha) cuts it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum AlphaMode {
    /// Opaque whatever the opacity.
    #[default]
    Opaque,
    /// Rays pass through where the opacity is below the cut-off.
    Mask(f32),
    /// Rays pass through with probability 1 − opacity (a stochastic cut-out).
    Blend,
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
    /// Index into `Scene::textures` whose RGB multiplies `kd` at the hit's texture
    /// coordinates.
    pub kd_texture: Option<u32>,
    /// Index into `Scene::textures` of a tangent-space normal map (linear RGB, +x along
    /// increasing u, +y along decreasing v: glTF's convention) perturbing the shading normal.
    pub normal_texture: Option<u32>,
    /// Index into `Scene::textures` whose RGB multiplies `ke` at the hit (glTF's
    /// `emissiveTexture`, MTL's `map_Ke`; sRGB-decoded).
    pub emissive_texture: Option<u32>,
    /// glTF's `metallicRoughnessTexture` with the factors it multiplies; the BSDF at a hit
    /// is then the glossy mapping of the factors times the texel (docs/scenes.md).
    pub metal_rough: Option<MetalRough>,
    /// The opacity factor (glTF's base colour alpha); what it does says `alpha_mode`.
    pub opacity: f32,
    pub alpha_mode: AlphaMode,
}

/// A metallic-roughness texture (linear; G roughness, B metallic) and the glTF factors it
/// multiplies. At a hit with metallic m = `metallic` × B and roughness r = `roughness` × G
/// the material is glossy with kd = `base`·(1 − m) (times the base colour texture), ks =
/// mix(0.04, `base`, m) and GGX α = max(r², 0.001); its lobe-selection probability follows
/// from that kd (the factor's, without the base texture) and ks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MetalRough {
    /// Index into `Scene::textures`.
    pub texture: u32,
    /// `baseColorFactor`'s RGB.
    pub base: Vec3,
    pub metallic: f32,
    pub roughness: f32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointLight {
    pub position: Vec3,
    /// Radiant intensity, W/sr per channel.
    pub intensity: Vec3,
}

/// A point light that shines into a cone about `direction` (glTF's `KHR_lights_punctual`
/// spot): `intensity` × [`SpotLight::falloff`] W/sr towards a direction at angle θ from the axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpotLight {
    pub position: Vec3,
    /// Unit axis of the cone, the way the light shines.
    pub direction: Vec3,
    /// Radiant intensity on the axis, W/sr per channel.
    pub intensity: Vec3,
    /// Angles from the axis, radians, 0 ≤ inner ≤ outer ≤ π/2 and outer > 0: full
    /// intensity inside `inner_angle`, none beyond `outer_angle`.
    pub inner_angle: f32,
    pub outer_angle: f32,
}

impl SpotLight {
    /// glTF's smooth falloff at cos θ from the axis: with s = 1 / (cos inner − cos outer)
    /// and o = −cos outer · s (the spec's lightAngleScale and lightAngleOffset),
    /// clamp(cos θ · s + o, 0, 1)². At inner = outer it is the step at the cone's edge (the
    /// spec's 1e-3 floor on cos inner − cos outer is a real-time guard left out here).
    pub fn falloff(&self, cos_theta: f32) -> f32 {
        spot_falloff(cos_theta, self.outer_angle.cos(), self.inner_angle.cos())
    }
}

/// [`SpotLight::falloff`] from the cones' cosines; the kernels evaluate the same
/// operations (kernels/src/lights.rs, lights.wgsl).
#[inline]
pub fn spot_falloff(cos_theta: f32, cos_outer: f32, cos_inner: f32) -> f32 {
    if cos_theta <= cos_outer {
        0.0
    } else if cos_theta >= cos_inner {
        1.0
    } else {
        let scale = 1.0 / (cos_inner - cos_outer);
        let offset = -cos_outer * scale;
        let t = (cos_theta * scale + offset).clamp(0.0, 1.0);
        t * t
    }
}

/// Parallel light from infinitely far (glTF's `KHR_lights_punctual` directional).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DirectionalLight {
    /// Unit direction the light travels, from the light into the scene.
    pub direction: Vec3,
    /// Irradiance on a surface facing the light, W/m² per channel.
    pub irradiance: Vec3,
}

/// World-space geometry of the whole scene, flattened (transforms applied).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Geometry {
    /// Vertices.
    pub positions: Vec<Vec3>,
    /// Per-vertex unit shading normals: either empty or `positions.len()`.
    pub normals: Vec<Vec3>,
    /// Per-vertex texture coordinates: either empty or `positions.len()`.
    pub uvs: Vec<Vec2>,
    /// Indices into `positions` (and `normals`); counter-clockwise = front.
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle, index into `Scene::materials`.
    pub tri_material: Vec<u32>,
    /// Per triangle, index into `Scene::objects`.
    pub tri_object: Vec<u32>,
    /// Triangles placed by `[[instance]]` tables: their local meshes and poses (the
    /// triangles above are those instances flattened at shutter open).
    pub instancing: Instancing,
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
    pub spot_lights: Vec<SpotLight>,
    pub directional_lights: Vec<DirectionalLight>,
    /// The textures materials refer to.
    pub textures: Vec<Texture>,
    /// Radiance from rays that leave the scene; None: black (the kernels that sample it are
    /// then not compiled in).
    pub environment: Option<Environment>,
    /// What the loader approximated or ignored (a glTF material mapping, an unsupported
    /// extension), one line each, for the CLI to print once.
    pub warnings: Vec<String>,
}

/// The counts a scene's GPU tables grow with, known for some built-ins before the scene is
/// generated ([`known_size`]), and from a loaded scene ([`Scene::size`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SceneSize {
    /// Triangles, instances' flattened.
    pub triangles: u64,
    /// Triangles of the meshes placed by instances (their own space, each once); 0 without
    /// instances.
    pub mesh_triangles: u64,
    pub emissive_triangles: u64,
    pub point_lights: u64,
    pub materials: u64,
    pub instances: u64,
}

/// The size of the scene `spec` names without making it, where that is known: the
/// generated `stress:big:N` scenes.
pub fn known_size(spec: &str) -> Option<SceneSize> {
    stress::known_size(spec)
}

impl Scene {
    /// Its [`SceneSize`].
    pub fn size(&self) -> SceneSize {
        let g = &self.geometry;
        SceneSize {
            triangles: g.triangles.len() as u64,
            mesh_triangles: g
                .instancing
                .meshes
                .iter()
                .map(|m| m.triangles.len() as u64)
                .sum(),
            emissive_triangles: g
                .tri_material
                .iter()
                .filter(|&&m| self.materials[m as usize].is_emissive())
                .count() as u64,
            point_lights: self.point_lights.len() as u64,
            materials: self.materials.len() as u64,
            instances: g.instancing.instances.len() as u64,
        }
    }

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
