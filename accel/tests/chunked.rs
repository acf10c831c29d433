//! The chunked BVH2 builder: whole meshes up to twice its chunk size get obvhs' own tree
//! (bit for bit the `Ploc` builder's), cut meshes a tree that does not depend on the thread
//! count and whose SAH cost stays near the whole build's. Its hits are checked against brute
//! force in `vs_brute.rs` and `robustness.rs`.

mod common;

use std::path::Path;

use common::*;
use rayflow_accel::*;

fn teapot() -> Mesh {
    let path = Path::new(WORKSPACE).join("scenes/data/cornell_teapot/scene.obj");
    load_obj(&path).unwrap_or_else(|| panic!("cannot read {}", path.display()))
}

fn build(mesh: &Mesh, builder: Bvh2Builder) -> Bvh2 {
    Bvh2::build_with(
        builder,
        Bvh2Quality::Fast,
        &mesh.positions,
        &mesh.triangles,
        AccelUse::Cpu,
    )
    .unwrap()
}

#[test]
fn one_chunk_is_the_whole_obvhs_tree() {
    let m = teapot();
    let whole = build(&m, Bvh2Builder::Ploc);
    // The default and a chunk of half the mesh (the largest that still keeps it whole).
    for max_chunk in [None, Some(m.triangles.len().div_ceil(2))] {
        let b = match max_chunk {
            None => Bvh2::build(Bvh2Quality::Fast, &m.positions, &m.triangles).unwrap(),
            Some(max_chunk) => build(&m, Bvh2Builder::Chunked { max_chunk }),
        };
        assert_eq!(b.nodes(), whole.nodes(), "{max_chunk:?}");
        assert_eq!(b.tris(), whole.tris(), "{max_chunk:?}");
        assert_eq!(b.prim_ids(), whole.prim_ids(), "{max_chunk:?}");
    }
    // One triangle fewer per chunk: cut, another tree.
    let cut = build(
        &m,
        Bvh2Builder::Chunked {
            max_chunk: m.triangles.len().div_ceil(2) - 1,
        },
    );
    assert_ne!(cut.nodes(), whole.nodes());
    check_structure(&cut, &m, false);
}

#[test]
fn cut_tree_does_not_depend_on_the_thread_count() {
    let m = teapot();
    let builder = Bvh2Builder::Chunked { max_chunk: 300 };
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| build(&m, builder))
    };
    let (one, three) = (on(1), on(3));
    assert_eq!(one.nodes(), three.nodes());
    assert_eq!(one.tris(), three.tris());
    assert_eq!(one.stats().sah_cost, three.stats().sah_cost);
}

#[test]
fn cut_tree_keeps_the_sah_cost_near_the_whole_build() {
    let m = teapot();
    let whole = build(&m, Bvh2Builder::Ploc).stats().sah_cost;
    for max_chunk in [m.triangles.len() / 8, m.triangles.len() / 40] {
        let cut = build(&m, Bvh2Builder::Chunked { max_chunk });
        let sah = cut.stats().sah_cost;
        println!("chunks of {max_chunk}: SAH {sah:.2} (whole {whole:.2})");
        assert!(
            sah < 1.15 * whole,
            "chunks of {max_chunk}: SAH {sah} vs {whole}"
        );
    }
}
