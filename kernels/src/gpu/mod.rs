//! The GPU side of the kernels: the WGSL library (every `.wgsl` next to its CPU kernel), the
//! Pod structs shared with it, and the upload of SceneResources into bind group 1.

pub mod float_caps;
pub mod threaded;
pub mod types;
pub mod upload;

use rayflow_pipeline::gpu::ShaderLibrary;

/// Every WGSL module of the kernels, by name (file stem).
pub const MODULES: &[(&str, &str)] = &[
    ("scene", include_str!("../scene.wgsl")),
    ("frame", include_str!("../frame.wgsl")),
    ("sampler", include_str!("../sampler.wgsl")),
    ("camera", include_str!("../camera.wgsl")),
    ("offset", include_str!("../offset.wgsl")),
    ("triangle", include_str!("../triangle.wgsl")),
    ("bvh2", include_str!("../bvh2.wgsl")),
    ("lights", include_str!("../lights.wgsl")),
    ("bsdf", include_str!("../bsdf.wgsl")),
    ("raygen", include_str!("../raygen.wgsl")),
    ("traverse", include_str!("../traverse.wgsl")),
    ("intersect", include_str!("../intersect.wgsl")),
    ("shadow", include_str!("../shadow.wgsl")),
    ("shade", include_str!("../shade.wgsl")),
    ("material", include_str!("../material.wgsl")),
    ("store", include_str!("../store.wgsl")),
];

/// The library with the assumed float behaviour ([`float_caps::FloatCaps::ASSUMED`]); an
/// upload replaces module `float_caps` with what the device was probed to do.
pub fn library() -> ShaderLibrary {
    library_for(float_caps::FloatCaps::ASSUMED, BvhLayout::Stack)
}

/// The library for a device's float behaviour and a BVH layout (generated modules
/// `float_caps` and `bvh_layout`).
pub fn library_for(caps: float_caps::FloatCaps, layout: BvhLayout) -> ShaderLibrary {
    let mut lib = ShaderLibrary::new();
    for (name, src) in MODULES {
        lib.add(name, *src);
    }
    lib.add("float_caps", caps.wgsl());
    lib.add(
        "bvh_layout",
        format!(
            "// bvh_layout: {layout:?}\nconst BVH_STACKLESS: bool = {};\n",
            layout == BvhLayout::Stackless
        ),
    );
    lib
}

/// How the BVH2 is laid out on the GPU.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BvhLayout {
    /// accel's layout, near-first traversal with a stack of MAX_DEPTH entries.
    #[default]
    Stack,
    /// Depth-first with escape indices, no stack ([`threaded`]).
    Stackless,
}

impl BvhLayout {
    pub fn parse(s: &str) -> Option<BvhLayout> {
        match s.trim().to_ascii_lowercase().as_str() {
            "stack" | "bvh2" => Some(BvhLayout::Stack),
            "stackless" | "escape" | "threaded" => Some(BvhLayout::Stackless),
            _ => None,
        }
    }
}

pub use upload::{upload, upload_with, SceneTables};
