//! Every Pod struct shared with WGSL has the size and member offsets that naga's layouter
//! computes for its WGSL declaration (scene.wgsl).

mod gpu_common;

use std::mem::{offset_of, size_of};

use rayflow::kernels::gpu::library;
use rayflow::kernels::gpu::types::*;
use rayflow::pipeline::gpu::validate_wgsl;
use rayflow::pipeline::gpu::wgpu::naga;

use gpu_common::StructLayout as Expect;

macro_rules! fields {
    ($t:ty; $($f:ident),* $(,)?) => {
        vec![$((stringify!($f), offset_of!($t, $f))),*]
    };
}

#[test]
fn pod_structs_match_naga_layout() {
    let composed = library().compose("scene", &[]).unwrap();
    let module = validate_wgsl(&composed).unwrap();
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let expect: Vec<Expect> = vec![
        (
            "Bvh2Node",
            size_of::<Bvh2Node>(),
            fields!(Bvh2Node; min, left_or_first, max, count),
        ),
        (
            "TriVerts",
            size_of::<TriVerts>(),
            fields!(TriVerts; v0, v1, v2),
        ),
        (
            "GpuCamera",
            size_of::<GpuCamera>(),
            fields!(GpuCamera; eye, tan_half_x, forward, tan_half_y, right, lens_radius, up, focus_distance, width, height, thin_lens, _pad),
        ),
        (
            "GpuScene",
            size_of::<GpuScene>(),
            fields!(GpuScene; camera, seed_lo, seed_hi, sampler_kind, num_lights, num_triangles, has_normals, scene_abs_max, num_materials, one, light_sampler, light_root, first_directional, env_radiance, env_kind, env_cos, env_sin, env_pmf, env_base, env_width, env_height, tex_base, uv_base, directional_pmf, _pad3, _pad4, _pad5),
        ),
        (
            "GpuTriangle",
            size_of::<GpuTriangle>(),
            fields!(GpuTriangle; p0, material, p1, light_pmf, p2, area, n0, light_trail, n1, _pad1, n2, _pad2),
        ),
        (
            "GpuMaterial",
            size_of::<GpuMaterial>(),
            fields!(GpuMaterial; kd, kind, ks, alpha, ke, ior, p_spec, emissive, kd_texture, normal_texture, opacity, alpha_mode, alpha_cutoff, texture_record),
        ),
        (
            "GpuLight",
            size_of::<GpuLight>(),
            fields!(GpuLight; center, radius, axis, phi, intensity, cdf, cos_theta_o, cos_theta_e, pmf, kind, index, second, cos_outer, cos_inner),
        ),
    ];
    for (name, size, members) in expect {
        let (h, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("scene.wgsl declares no struct {name}"));
        let naga::TypeInner::Struct { members: wm, span } = &ty.inner else {
            panic!("{name} is not a struct")
        };
        assert_eq!(
            layouter[h].size as usize, size,
            "{name}: naga size {} vs Rust size {size}",
            layouter[h].size
        );
        assert_eq!(*span as usize, size, "{name}: span");
        assert_eq!(wm.len(), members.len(), "{name}: member count");
        for (w, (rname, roff)) in wm.iter().zip(&members) {
            assert_eq!(w.name.as_deref(), Some(*rname), "{name}: member order");
            assert_eq!(
                w.offset as usize, *roff,
                "{name}.{rname}: naga offset {} vs Rust {roff}",
                w.offset
            );
        }
        // Arrays of it have the Rust stride.
        assert_eq!(
            layouter[h].to_stride() as usize,
            size,
            "{name}: array stride"
        );
    }
    // The Sobol table is 256 dimensions x 16 vectors.
    let sob = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("SobolTable"))
        .unwrap()
        .0;
    assert_eq!(
        layouter[sob].size as usize,
        rayflow::kernels::gpu::upload::sobol_table().len() * 16
    );
}

/// The ray tracer's uniform (raytrace.wgsl) and the CWBVH node words cwbvh.wgsl decodes.
#[test]
fn tracer_params_and_cwbvh_nodes_match_wgsl() {
    use rayflow::kernels::gpu::raytrace::{TraceParams, WGSL};
    let mut lib = library();
    lib.add("raytrace", WGSL);
    let src = "const ANY_HIT: bool = false;\nconst LEAF_K: u32 = 8u;\n// #import raytrace\n";
    let module = validate_wgsl(&lib.compose_source("layout test", src, &[]).unwrap()).unwrap();
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (h, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("TraceParams"))
        .expect("raytrace.wgsl declares TraceParams");
    let naga::TypeInner::Struct { members, .. } = &ty.inner else {
        panic!("TraceParams is not a struct")
    };
    assert_eq!(layouter[h].size as usize, size_of::<TraceParams>());
    let rust = fields!(TraceParams; ray_base, ray_count, chunk, _pad);
    for (w, (name, off)) in members.iter().zip(&rust) {
        assert_eq!(w.name.as_deref(), Some(*name));
        assert_eq!(w.offset as usize, *off, "TraceParams.{name}");
    }
    // cwbvh.wgsl reads obvhs' CwBvhNode as five vec4<u32>: (p, e | imask << 24),
    // (child base, prim base, meta 0..4, meta 4..8), then (lo, hi) bytes for x, y, z.
    use rayflow::kernels::gpu::cwbvh::CwBvhNode;
    assert_eq!(size_of::<CwBvhNode>(), 80);
    assert_eq!(offset_of!(CwBvhNode, p), 0);
    assert_eq!(offset_of!(CwBvhNode, e), 12);
    assert_eq!(offset_of!(CwBvhNode, imask), 15);
    assert_eq!(offset_of!(CwBvhNode, child_base_idx), 16);
    assert_eq!(offset_of!(CwBvhNode, primitive_base_idx), 20);
    assert_eq!(offset_of!(CwBvhNode, child_meta), 24);
    assert_eq!(offset_of!(CwBvhNode, child_min_x), 32);
    assert_eq!(offset_of!(CwBvhNode, child_max_x), 40);
    assert_eq!(offset_of!(CwBvhNode, child_min_y), 48);
    assert_eq!(offset_of!(CwBvhNode, child_max_y), 56);
    assert_eq!(offset_of!(CwBvhNode, child_min_z), 64);
    assert_eq!(offset_of!(CwBvhNode, child_max_z), 72);
}

/// two_level.wgsl's instance record and top-level node (read as TlBox) against their Pod
/// structs (kernels/src/gpu/two_level.rs, accel's TopNode).
#[test]
fn two_level_records_match_wgsl() {
    use rayflow::accel::two_level::TopNode;
    use rayflow::kernels::gpu::two_level::GpuInstance;
    let module = validate_wgsl(&library().compose("two_level", &[]).unwrap()).unwrap();
    let expect: Vec<Expect> = vec![
        (
            "GpuInstance",
            size_of::<GpuInstance>(),
            fields!(GpuInstance; open_translate, root, open_rotate, open_scale, first_prim, close_translate, moving, close_rotate, close_scale, _pad0, shutter, _pad1),
        ),
        (
            "TlBox",
            size_of::<TopNode>(),
            vec![
                ("lo", offset_of!(TopNode, lo)),
                ("link", offset_of!(TopNode, index)),
                ("hi", offset_of!(TopNode, hi)),
                ("count", offset_of!(TopNode, count)),
            ],
        ),
    ];
    gpu_common::assert_structs_match_naga(&module, "two_level.wgsl", &expect);
    // Seven vec4 words per instance, as tl_instance reads them.
    assert_eq!(size_of::<GpuInstance>(), 7 * 16);
}
