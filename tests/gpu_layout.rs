//! Every Pod struct shared with WGSL has the size and member offsets that naga's layouter
//! computes for its WGSL declaration (scene.wgsl).

use std::mem::{offset_of, size_of};

use rayflow::kernels::gpu::library;
use rayflow::kernels::gpu::types::*;
use rayflow::pipeline::gpu::validate_wgsl;
use rayflow::pipeline::gpu::wgpu::naga;

/// (struct name, Rust size, [(member, Rust offset)]).
type Expect = (&'static str, usize, Vec<(&'static str, usize)>);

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
            fields!(GpuScene; camera, seed_lo, seed_hi, sampler_kind, num_lights, num_triangles, has_normals, scene_abs_max, num_materials, one, _pad0, _pad1, _pad2),
        ),
        (
            "GpuTriangle",
            size_of::<GpuTriangle>(),
            fields!(GpuTriangle; p0, material, p1, light_pmf, p2, area, n0, _pad0, n1, _pad1, n2, _pad2),
        ),
        (
            "GpuMaterial",
            size_of::<GpuMaterial>(),
            fields!(GpuMaterial; kd, kind, ks, alpha, ke, ior, p_spec, emissive, _pad0, _pad1),
        ),
        (
            "GpuLight",
            size_of::<GpuLight>(),
            fields!(GpuLight; position, cdf, intensity, pmf, kind, index, _pad0, _pad1),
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
