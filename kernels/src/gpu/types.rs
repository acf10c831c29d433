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
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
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
    pub _pad0: u32,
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
    pub _pad0: u32,
    pub _pad1: u32,
}

/// One entry of the light CDF.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuLight {
    pub position: [f32; 3],
    pub cdf: f32,
    pub intensity: [f32; 3],
    pub pmf: f32,
    /// 0: triangle `index`, 1: point light (position, intensity).
    pub kind: u32,
    pub index: u32,
    pub _pad0: u32,
    pub _pad1: u32,
}

pub const LIGHT_TRIANGLE: u32 = 0;
pub const LIGHT_POINT: u32 = 1;

const _: () = assert!(std::mem::size_of::<GpuCamera>() == 80);
const _: () = assert!(std::mem::size_of::<GpuScene>() == 128);
const _: () = assert!(std::mem::size_of::<GpuTriangle>() == 96);
const _: () = assert!(std::mem::size_of::<GpuMaterial>() == 64);
const _: () = assert!(std::mem::size_of::<GpuLight>() == 48);
