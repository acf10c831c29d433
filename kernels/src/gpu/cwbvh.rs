//! The CWBVH GPU layout: obvhs' compressed wide BVH8 (Ylitie et al. 2017), built from the
//! scene's triangles, uploaded as obvhs lays it out (80-byte `CwBvhNode`s, five `vec4<u32>`
//! words each; cwbvh.wgsl decodes them) with the triangles in obvhs' primitive order as
//! [`TriVerts`] (original prim index in `v0.w`), so the walk hands out leaves as ranges of
//! triangles like the BVH2 layouts do.

use glam::{Vec3, Vec3A};
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
pub use obvhs::cwbvh::node::CwBvhNode;
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use rayflow_accel::TriVerts;

/// Node-group stack entries of the WGSL walk (cwbvh.wgsl's `CW_STACK`).
pub const CW_STACK: u32 = 32;

/// A CWBVH laid out for the GPU.
pub struct CwbvhLayout {
    /// The nodes as `vec4<u32>` words (five per node).
    pub node_words: Vec<[u32; 4]>,
    pub tris: Vec<TriVerts>,
    pub nodes: usize,
    /// Deepest node (root = 1); the walk's stack needs at most this many entries.
    pub depth: u32,
    /// Largest absolute box coordinate (the slab test's dilation scale).
    pub scene_abs_max: f32,
}

fn node_depth(nodes: &[CwBvhNode]) -> u32 {
    let mut best = 0;
    let mut todo = vec![(0usize, 1u32)];
    while let Some((i, d)) = todo.pop() {
        best = best.max(d);
        let n = &nodes[i];
        for c in 0..8 {
            if n.child_meta[c] != 0 && !n.is_leaf(c) {
                todo.push((n.child_node_index(c) as usize, d + 1));
            }
        }
    }
    best
}

/// Build with obvhs' `fast_build` preset (at most 3 triangles per leaf, as the format
/// allows). Errors name the limit that the scene exceeds.
pub fn build_cwbvh(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<CwbvhLayout, String> {
    if triangles.is_empty() {
        return Err("the CWBVH layout needs at least one triangle".into());
    }
    let tris: Vec<Triangle> = triangles
        .iter()
        .map(|t| Triangle {
            v0: Vec3A::from(positions[t[0] as usize]),
            v1: Vec3A::from(positions[t[1] as usize]),
            v2: Vec3A::from(positions[t[2] as usize]),
        })
        .collect();
    let mut build_time = std::time::Duration::default();
    let bvh = build_cwbvh_from_tris(&tris, BvhBuildParams::fast_build(), &mut build_time);
    let depth = node_depth(&bvh.nodes);
    if depth > CW_STACK {
        return Err(format!(
            "the CWBVH is {depth} nodes deep, more than the GPU walk's stack of {CW_STACK} node groups"
        ));
    }
    let gpu_tris = bvh
        .primitive_indices
        .iter()
        .map(|&p| {
            let t = triangles[p as usize];
            let v = |k: usize| positions[t[k] as usize].to_array();
            TriVerts::new(v(0), v(1), v(2), p)
        })
        .collect();
    let (lo, hi) = positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let scene_abs_max = lo.abs().max(hi.abs()).max_element();
    Ok(CwbvhLayout {
        node_words: bytemuck::cast_slice(&bvh.nodes).to_vec(),
        tris: gpu_tris,
        nodes: bvh.nodes.len(),
        depth,
        scene_abs_max,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_triangle_is_in_a_leaf_and_nodes_are_five_words() {
        // A 6 x 6 grid of quads: 72 triangles.
        let mut p = Vec::new();
        for y in 0..7 {
            for x in 0..7 {
                p.push(Vec3::new(x as f32, y as f32, (x * y) as f32 * 0.1));
            }
        }
        let mut t = Vec::new();
        for y in 0..6u32 {
            for x in 0..6u32 {
                let i = y * 7 + x;
                t.push([i, i + 1, i + 8]);
                t.push([i, i + 8, i + 7]);
            }
        }
        let l = build_cwbvh(&p, &t).unwrap();
        assert_eq!(l.node_words.len(), 5 * l.nodes);
        let mut seen: Vec<u32> = l.tris.iter().map(|v| v.prim()).collect();
        seen.sort_unstable();
        seen.dedup();
        assert_eq!(seen, (0..72).collect::<Vec<_>>());
        assert!(l.depth >= 2 && l.depth <= CW_STACK);
        assert_eq!(l.scene_abs_max, 6.0);
    }
}
