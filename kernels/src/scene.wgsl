// scene: the GPU resources every stage binds in group 1 (uploaded by kernels/src/gpu/upload.rs),
// and the shared constants. The structs mirror the Pod structs of kernels/src/gpu/types.rs
// (and accel's Bvh2Node / TriVerts); tests/gpu_layout.rs checks their layouts with naga.

struct GpuCamera {
    eye: vec3<f32>,
    tan_half_x: f32,
    forward: vec3<f32>,
    tan_half_y: f32,
    right: vec3<f32>,
    lens_radius: f32,
    up: vec3<f32>,
    focus_distance: f32,
    width: u32,
    height: u32,
    thin_lens: u32,
    _pad: u32,
}

struct GpuScene {
    camera: GpuCamera,
    seed_lo: u32,
    seed_hi: u32,
    sampler_kind: u32,
    num_lights: u32,
    num_triangles: u32,
    has_normals: u32,
    scene_abs_max: f32,
    num_materials: u32,
    // 1.0, as a value the shader compiler cannot fold (see triangle.wgsl's mul_rn).
    one: f32,
    // lights.sampler: LIGHT_SAMPLER_POWER or LIGHT_SAMPLER_BVH; the light BVH's root record.
    light_sampler: u32,
    light_root: u32,
    // The directional lights are records first_directional..num_lights.
    first_directional: u32,
    // The environment (environment.wgsl): constant radiance or the map's scale, ENV_* kind,
    // rotation, selection probability, and the map's words in bvh_nodes.
    env_radiance: vec3<f32>,
    env_kind: u32,
    env_cos: f32,
    env_sin: f32,
    env_pmf: f32,
    env_base: u32,
    env_width: u32,
    env_height: u32,
    // Texture headers and triangle texture coordinates in bvh_nodes (texture.wgsl).
    tex_base: u32,
    uv_base: u32,
    // bvh only: the probability of picking a directional light (the BVH does not hold them).
    directional_pmf: f32,
    _pad3: u32,
    _pad4: u32,
    _pad5: u32,
}

// 256 Sobol dimensions in sets of 4, 16 direction vectors each (bit-reversed), as in
// sobol_burley's REV_VECTORS: v[set * 16 + k][dim % 4].
struct SobolTable {
    v: array<vec4<u32>, 1024>,
}

struct Bvh2Node {
    min: vec3<f32>,
    left_or_first: u32,
    max: vec3<f32>,
    count: u32,
}

struct TriVerts {
    v0: vec4<f32>,
    v1: vec4<f32>,
    v2: vec4<f32>,
}

// One triangle in the scene's original order: positions, per-vertex normals, material,
// light selection probability by power, area and bit trail in the light BVH (emitters only).
struct GpuTriangle {
    p0: vec3<f32>,
    material: u32,
    p1: vec3<f32>,
    light_pmf: f32,
    p2: vec3<f32>,
    area: f32,
    n0: vec3<f32>,
    light_trail: u32,
    n1: vec3<f32>,
    _pad1: u32,
    n2: vec3<f32>,
    _pad2: u32,
}

struct GpuMaterial {
    kd: vec3<f32>,
    kind: u32,
    ks: vec3<f32>,
    alpha: f32,
    ke: vec3<f32>,
    ior: f32,
    p_spec: f32,
    emissive: u32,
    // The texture multiplying kd: its index + 1, 0 for none (texture.wgsl).
    kd_texture: u32,
    // The normal map: its index + 1, 0 for none (texture.wgsl).
    normal_texture: u32,
    // Alpha cut-outs (texture.wgsl): the opacity factor, ALPHA_* mode, MASK's cut-off.
    opacity: f32,
    alpha_mode: u32,
    alpha_cutoff: f32,
    // The offset from scene.tex_base of its emissive / metallic-roughness texture record, 0
    // for none (texture.wgsl).
    texture_record: u32,
}

// One record of the light table (kernels/src/gpu/types.rs): records 0..num_lights are the
// lights with their power CDF (a directional light: axis = the way it travels, intensity =
// its irradiance), the light BVH's interior nodes (LIGHT_NODE) follow; every
// record carries the bounds light_importance reads (light_bvh.rs's LightNode).
struct GpuLight {
    center: vec3<f32>,
    radius: f32,
    axis: vec3<f32>,
    phi: f32,
    intensity: vec3<f32>,
    cdf: f32,
    cos_theta_o: f32,
    cos_theta_e: f32,
    pmf: f32,
    kind: u32,
    // A light's triangle / point-, spot- or directional-light index; a node's first child
    // record.
    index: u32,
    second: u32,
    // A spot light's cone (its axis is `axis`): cosines of the outer and inner angles.
    cos_outer: f32,
    cos_inner: f32,
}

@group(1) @binding(0) var<uniform> scene: GpuScene;
@group(1) @binding(1) var<uniform> sobol_table: SobolTable;
// The tables, read through their accessors (generated per scene by kernels/src/gpu/pages.rs,
// a table over one storage binding in pages): bindings 2-6 hold
//   bvh_nodes_get(i) -> vec4<u32>: the accel layout's node words (Bvh2Node as two vec4s,
//     CwBvhNode as five, ...; each layout module decodes its own), bvh_nodes_len();
//   bvh_tris_get(k) -> TriVerts; triangles_get(i) -> GpuTriangle;
//   materials_get(m) -> GpuMaterial; lights_get(k) -> GpuLight.
// #import scene_tables

const NO_MATERIAL: u32 = 0xffffffffu;
const MISS_PRIM: u32 = 0xffffffffu;
const LIGHT_TRIANGLE: u32 = 0u;
const LIGHT_POINT: u32 = 1u;
const LIGHT_NODE: u32 = 2u;
const LIGHT_SPOT: u32 = 3u;
const LIGHT_DIRECTIONAL: u32 = 4u;
const LIGHT_SAMPLER_POWER: u32 = 0u;
const LIGHT_SAMPLER_BVH: u32 = 1u;
const ALPHA_OPAQUE: u32 = 0u;
const ALPHA_MASK: u32 = 1u;
const ALPHA_BLEND: u32 = 2u;
const MAT_DIFFUSE: u32 = 0u;
const MAT_GLOSSY: u32 = 1u;
const MAT_MIRROR: u32 = 2u;
const MAT_DIELECTRIC: u32 = 3u;
// Path flags (kernels/src/slots.rs).
const FLAG_SPECULAR: u32 = 1u;
const FLAG_DONE: u32 = 2u;
