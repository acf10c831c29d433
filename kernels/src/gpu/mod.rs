//! The GPU side of the kernels: the WGSL library (every `.wgsl` next to its CPU kernel), the
//! Pod structs shared with it, and the upload of SceneResources into bind group 1.

pub mod cache;
pub mod cwbvh;
pub mod fit;
pub mod float_caps;
pub mod gbuffer_io;
pub mod kdtree;
pub mod pages;
pub mod raytrace;
pub mod threaded;
pub mod tile_stats;
pub mod two_level;
pub mod types;
pub mod upload;

use rayflow_pipeline::gpu::ShaderLibrary;

use rayflow_gi::cache::LookupKind;

use crate::accels::{Accel, GpuWalk};

/// Every WGSL module of the kernels, by name (file stem), but the accels' walks, which
/// come with their registry entries ([`crate::accels::walks`]).
pub const MODULES: &[(&str, &str)] = &[
    ("scene", include_str!("../scene.wgsl")),
    ("frame", include_str!("../frame.wgsl")),
    ("sampler", include_str!("../sampler.wgsl")),
    ("camera", include_str!("../camera.wgsl")),
    ("offset", include_str!("../offset.wgsl")),
    ("triangle", include_str!("../triangle.wgsl")),
    ("slab", include_str!("../slab.wgsl")),
    ("accel", include_str!("../accel.wgsl")),
    ("pose", include_str!("../pose.wgsl")),
    ("accel_at", include_str!("../accel_at.wgsl")),
    ("two_level", include_str!("../two_level.wgsl")),
    ("environment", include_str!("../environment.wgsl")),
    ("texture", include_str!("../texture.wgsl")),
    ("lights", include_str!("../lights.wgsl")),
    ("bsdf", include_str!("../bsdf.wgsl")),
    ("raygen", include_str!("../raygen.wgsl")),
    ("traverse", include_str!("../traverse.wgsl")),
    ("intersect", include_str!("../intersect.wgsl")),
    ("shadow", include_str!("../shadow.wgsl")),
    ("shade", include_str!("../shade.wgsl")),
    ("material", include_str!("../material.wgsl")),
    ("store", include_str!("../store.wgsl")),
    ("cache_lookup", include_str!("../cache_lookup.wgsl")),
    ("gbuffer", include_str!("../gbuffer.wgsl")),
    ("gather", include_str!("../gather.wgsl")),
];

/// The library with the assumed float behaviour ([`float_caps::FloatCaps::ASSUMED`]) and
/// the default accel's walk; an upload replaces module `float_caps` with what the device
/// was probed to do.
pub fn library() -> ShaderLibrary {
    library_for(float_caps::FloatCaps::ASSUMED, default_walk())
}

/// The walk of the default accel.
pub fn default_walk() -> &'static GpuWalk {
    Accel::default()
        .gpu_walk()
        .expect("the default accel runs on the GPU")
}

/// The library for a device's float behaviour and an accel's walk: every module, every
/// walk, and the generated `float_caps`, `walk_stack` (sized for the walk), `bvh_layout`,
/// which imports the walk's module for accel.wgsl, and `scene_tables` with every scene table
/// in one page.
pub fn library_for(caps: float_caps::FloatCaps, walk: &GpuWalk) -> ShaderLibrary {
    let mut lib = ShaderLibrary::new();
    for (name, src) in MODULES {
        lib.add(name, *src);
    }
    for w in crate::accels::walks() {
        lib.add(w.module, w.wgsl);
    }
    // Every lookup's walk, and a scan as the cache walk until a cache is uploaded (a scan
    // reads any structure's tables right).
    for &kind in &LookupKind::ALL {
        let e = crate::lookups::entry(kind);
        lib.add(e.module, e.wgsl);
    }
    lib.add("cache_walk", crate::lookups::walk_module(LookupKind::Brute));
    lib.add("float_caps", caps.wgsl());
    lib.add(
        "walk_stack",
        walk_stack_wgsl(walk.max_stack, StackMemory::Private),
    );
    lib.add(
        "bvh_layout",
        format!(
            "// bvh_layout: walked by {m}.wgsl\n// #import {m}\n",
            m = walk.module
        ),
    );
    lib.add(
        "two_level_layout",
        two_level::layout_wgsl(0, 0, 0, 0, 1, 1, [0.0; 2]),
    );
    lib.add("scene_tables", pages::PagePlan::single([1; 5]).wgsl());
    lib
}

/// [`library`] with `cache_walk` walking `lookup`'s structure: for the kernels that look
/// up a cache outside a render ([`cache`]).
pub fn library_with_cache(lookup: LookupKind) -> ShaderLibrary {
    let mut lib = library();
    lib.add("cache_walk", crate::lookups::walk_module(lookup));
    lib
}

/// [`library_for`] for a scene: its tables as `plan` pages them (module `scene_tables`),
/// and with `two_level_layout` (a scene with instances, see
/// [`two_level::TwoLevelTables::layout_wgsl`]) module `accel_at` is the two-level walk.
pub fn library_for_scene(
    caps: float_caps::FloatCaps,
    walk: &GpuWalk,
    two_level_layout: Option<&str>,
    plan: &pages::PagePlan,
) -> ShaderLibrary {
    let mut lib = library_for(caps, walk);
    lib.add("scene_tables", plan.wgsl());
    if let Some(consts) = two_level_layout {
        lib.add("two_level_layout", consts);
        lib.add("accel_at", include_str!("../two_level.wgsl"));
    }
    lib
}

/// Where a walk keeps its stack.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StackMemory {
    /// An array per invocation at module scope (WGSL `private` space: local memory,
    /// zero-initialised once when the invocation starts, as WGSL initialises every `var`;
    /// inside the walk's `TravWalk` it would be zero-filled on every walk). Flat walks never
    /// nest, so one array serves them all.
    #[default]
    Private,
    /// Workgroup memory, `lanes` (the workgroup size) interleaved stacks, entry-major so a
    /// subgroup's accesses to one depth are consecutive; the entry point sets `walk_lane`.
    /// Not zero-initialised when the pipeline turns that off.
    Workgroup { lanes: u32 },
}

/// The private stack's variable in the generated `walk_stack` module (a kernel may leave it
/// uninitialised: [`raytrace::TraceConfig::uninit_stack`]).
pub const WALK_STACK_VAR: &str = "walk_stack_mem";

/// The generated `walk_stack` module: `WALK_STACK` entries of `vec2<u32>` per walk behind
/// `stack_get(w, k)` / `stack_set(w, k, v)` on the layout's `TravWalk` (whose `stack`
/// member is a `WalkStack`); the layouts' walks touch their stack only through these.
/// (They take the walk, not `&(*w).stack`: naga 30's SPIR-V writer panics on a pointer to
/// a struct member passed to a function.)
pub fn walk_stack_wgsl(entries: u32, memory: StackMemory) -> String {
    let n = entries.max(1);
    match memory {
        StackMemory::Private => format!(
            "// walk_stack: {n} entries per walk in private memory (generated by kernels/src/gpu/mod.rs)\n\
             const WALK_STACK: u32 = {n}u;\n\
             var<private> walk_stack_mem: array<vec2<u32>, WALK_STACK>;\n\
             struct WalkStack {{ unused: u32 }}\n\
             fn stack_get(w: ptr<function, TravWalk>, k: u32) -> vec2<u32> {{ return walk_stack_mem[k]; }}\n\
             fn stack_set(w: ptr<function, TravWalk>, k: u32, v: vec2<u32>) {{ walk_stack_mem[k] = v; }}\n"
        ),
        StackMemory::Workgroup { lanes } => format!(
            "// walk_stack: {n} entries per walk in workgroup memory, {lanes} lanes (generated by kernels/src/gpu/mod.rs)\n\
             const WALK_STACK: u32 = {n}u;\n\
             const WALK_LANES: u32 = {lanes}u;\n\
             var<workgroup> walk_stack_mem: array<vec2<u32>, {total}>;\n\
             var<private> walk_lane: u32;\n\
             struct WalkStack {{ unused: u32 }}\n\
             fn stack_get(w: ptr<function, TravWalk>, k: u32) -> vec2<u32> {{ return walk_stack_mem[k * WALK_LANES + walk_lane]; }}\n\
             fn stack_set(w: ptr<function, TravWalk>, k: u32, v: vec2<u32>) {{ walk_stack_mem[k * WALK_LANES + walk_lane] = v; }}\n",
            total = n * lanes
        ),
    }
}

pub use upload::{upload, upload_with, SceneTables};
