//! Pod structs shared with WGSL (declared again in scene.wgsl; tests/gpu_layout.rs checks
//! each size and member offset against naga's layouter). accel's `Bvh2Node` and `TriVerts`
//! are uploaded as they are.

use bytemuck::{Pod, Zeroable};

pub use rayflow_accel::{Bvh2Node, TriVerts};

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuCamera {
    pub eye: [f32; 3],
    pub tan_half_x: f32,
    pub forward: [f32; 3],
    pub tan_half_y: f32,
    pub right: [f32; 3],
    pub lens_radius: f32,
    pub up: [f32; 3],
    pub focus_distance: f32,
    pub width: u32,
    pub height: u32,
    pub thin_lens: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuScene {
    pub camera: GpuCamera,
    pub seed_lo: u32,
    pub seed_hi: u32,
    /// 0: Sobol, 1: independent.
    pub sampler_kind: u32,
    pub num_lights: u32,
    pub num_triangles: u32,
    pub has_normals: u32,
    pub scene_abs_max: f32,
    pub num_materials: u32,
    /// 1.0, a value the shader compiler cannot fold (triangle.wgsl's `mul_rn`).
    pub one: f32,
    /// `lights.sampler`: [`LIGHT_SAMPLER_POWER`] or [`LIGHT_SAMPLER_BVH`].
    pub light_sampler: u32,
    /// The light BVH's root record in `lights` (bvh only).
    pub light_root: u32,
    /// The directional lights' first record: they are records `first_directional..num_lights`.
    pub first_directional: u32,
    /// The environment's constant radiance, or its map's scale (environment.wgsl).
    pub env_radiance: [f32; 3],
    /// `environment::ENV_NONE`, `ENV_CONSTANT` or `ENV_MAP`.
    pub env_kind: u32,
    /// Cosine and sine of the environment's rotation about +y.
    pub env_cos: f32,
    pub env_sin: f32,
    /// The probability that a light sample picks the environment.
    pub env_pmf: f32,
    /// The map's first word in `bvh_nodes`.
    pub env_base: u32,
    pub env_width: u32,
    pub env_height: u32,
    /// The texture headers' first word in `bvh_nodes` (texture.wgsl).
    pub tex_base: u32,
    /// The triangles' texture-coordinate words' first word in `bvh_nodes`.
    pub uv_base: u32,
    /// `bvh` only: the probability of picking a directional light, which the light BVH does
    /// not hold (0 without one, and for `power`, whose CDF holds them).
    pub directional_pmf: f32,
    pub _pad3: u32,
    pub _pad4: u32,
    pub _pad5: u32,
}

/// A triangle in the scene's original order.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuTriangle {
    pub p0: [f32; 3],
    pub material: u32,
    pub p1: [f32; 3],
    /// Selection probability of this triangle as a light (0 if it is none).
    pub light_pmf: f32,
    pub p2: [f32; 3],
    /// Area (emissive triangles only, as LightSampler keeps it).
    pub area: f32,
    pub n0: [f32; 3],
    /// The light's bit trail in the light BVH (emissive triangles, bvh only).
    pub light_trail: u32,
    pub n1: [f32; 3],
    pub _pad1: u32,
    pub n2: [f32; 3],
    pub _pad2: u32,
}

/// `Bsdf::from_material` plus the emission.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMaterial {
    pub kd: [f32; 3],
    /// 0 diffuse, 1 glossy, 2 mirror, 3 dielectric.
    pub kind: u32,
    pub ks: [f32; 3],
    pub alpha: f32,
    pub ke: [f32; 3],
    pub ior: f32,
    pub p_spec: f32,
    pub emissive: u32,
    /// The texture multiplying `kd`: its index + 1, 0 for none.
    pub kd_texture: u32,
    /// The normal map: its index + 1, 0 for none.
    pub normal_texture: u32,
    /// The opacity factor, and how it cuts rays out: [`ALPHA_OPAQUE`], [`ALPHA_MASK`] (below
    /// `alpha_cutoff`) or [`ALPHA_BLEND`] (stochastically).
    pub opacity: f32,
    pub alpha_mode: u32,
    pub alpha_cutoff: f32,
    /// Where its emissive and metallic-roughness textures are described: the offset of its
    /// record from `GpuScene::tex_base` (kernels/src/gpu/upload.rs), 0 for none.
    pub texture_record: u32,
}

pub const ALPHA_OPAQUE: u32 = 0;
pub const ALPHA_MASK: u32 = 1;
pub const ALPHA_BLEND: u32 = 2;

/// One record of the light table: records 0..num_lights are the lights (in the order of
/// `LightSampler::lights`, with their power CDF), the light BVH's interior nodes follow
/// (bvh only). Every record carries the bounds importance reads (`LightNode`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuLight {
    /// Bounding sphere; a point light's position (radius 0).
    pub center: [f32; 3],
    pub radius: f32,
    /// Emission cone axis and bounded power; a spot light's axis, the way a directional
    /// light travels.
    pub axis: [f32; 3],
    pub phi: f32,
    /// A point or spot light's intensity (W/sr), a directional light's irradiance (W/m²).
    pub intensity: [f32; 3],
    /// Power CDF (inclusive prefix sum), lights only.
    pub cdf: f32,
    pub cos_theta_o: f32,
    pub cos_theta_e: f32,
    /// Selection probability by power, lights only.
    pub pmf: f32,
    /// [`LIGHT_TRIANGLE`], [`LIGHT_POINT`], [`LIGHT_SPOT`], [`LIGHT_DIRECTIONAL`] or
    /// [`LIGHT_NODE`].
    pub kind: u32,
    /// A light's index among the scene's triangles or lights of its kind; a node's first
    /// child record.
    pub index: u32,
    /// A node's second child record.
    pub second: u32,
    /// A spot light's cone: the cosines of its outer and inner angles.
    pub cos_outer: f32,
    pub cos_inner: f32,
}

pub const LIGHT_TRIANGLE: u32 = 0;
pub const LIGHT_POINT: u32 = 1;
/// An interior node of the light BVH.
pub const LIGHT_NODE: u32 = 2;
pub const LIGHT_SPOT: u32 = 3;
pub const LIGHT_DIRECTIONAL: u32 = 4;

pub const LIGHT_SAMPLER_POWER: u32 = 0;
pub const LIGHT_SAMPLER_BVH: u32 = 1;

const _: () = assert!(std::mem::size_of::<GpuCamera>() == 80);
const _: () = assert!(std::mem::size_of::<GpuScene>() == 192);
const _: () = assert!(std::mem::size_of::<GpuTriangle>() == 96);
const _: () = assert!(std::mem::size_of::<GpuMaterial>() == 80);
const _: () = assert!(std::mem::size_of::<GpuLight>() == 80);
