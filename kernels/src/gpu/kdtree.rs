//! The GPU layout of accel's kd-tree, walked by kernels/src/kdtree.wgsl (see its header for
//! the word layout): the root cell in node words 0 and 1, two 8-byte nodes per vec4 after
//! them, and the leaves' triangles copied in leaf order into `bvh_tris` (so a leaf is a
//! contiguous range, as the walk interface wants).

use rayflow_accel::{Accel, KdTree, TriVerts};

/// What the upload needs from a kd-tree.
pub struct KdTables {
    /// `bvh_nodes` words.
    pub node_words: Vec<[u32; 4]>,
    /// `bvh_tris`: the triangles of every leaf, in leaf order (prim id in `v0.w`).
    pub tris: Vec<TriVerts>,
    /// For the slab test's dilation, as on the CPU.
    pub scene_abs_max: f32,
    /// `WALK_STACK` slots the walk needs: two per level of the tree.
    pub walk_stack: u32,
}

/// Stack slots enough for any kd-tree accel builds (its depth bound).
pub const KD_MAX_STACK: u32 = 2 * rayflow_accel::KD_MAX_DEPTH;

pub fn kdtree_tables(kd: &KdTree) -> KdTables {
    let b = kd.bounds();
    let nodes = kd.nodes();
    let mut words = Vec::with_capacity(2 + nodes.len().div_ceil(2));
    words.push([
        b.min[0].to_bits(),
        b.min[1].to_bits(),
        b.min[2].to_bits(),
        nodes.len() as u32,
    ]);
    words.push([
        b.max[0].to_bits(),
        b.max[1].to_bits(),
        b.max[2].to_bits(),
        kd.stats().max_depth,
    ]);
    for pair in nodes.chunks(2) {
        let second = pair.get(1).copied().unwrap_or_default();
        words.push([pair[0].a, pair[0].b, second.a, second.b]);
    }
    let mut tris: Vec<TriVerts> = kd.leaf_tris().to_vec();
    if tris.is_empty() {
        // No zero-sized buffer: one triangle no ray can hit (never referenced by a leaf).
        tris.push(TriVerts::new([0.0; 3], [0.0; 3], [0.0; 3], u32::MAX));
    }
    KdTables {
        node_words: words,
        tris,
        scene_abs_max: kd.scene_abs_max(),
        walk_stack: 2 * kd.stats().max_depth.max(1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayflow_accel::{KdBuildParams, Vec3};

    #[test]
    fn words_hold_the_root_cell_and_two_nodes_each() {
        let p = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(5.0, 0.0, 1.0),
            Vec3::new(6.0, 0.0, 1.0),
            Vec3::new(5.0, 1.0, 1.0),
        ];
        let kd = KdTree::build(
            "kdtree",
            KdBuildParams::default(),
            &p,
            &[[0, 1, 2], [3, 4, 5]],
        )
        .unwrap();
        let t = kdtree_tables(&kd);
        assert_eq!(f32::from_bits(t.node_words[0][0]), 0.0);
        assert_eq!(f32::from_bits(t.node_words[1][0]), 6.0);
        assert_eq!(t.node_words[0][3] as usize, kd.nodes().len());
        assert_eq!(t.node_words.len(), 2 + kd.nodes().len().div_ceil(2));
        for (i, n) in kd.nodes().iter().enumerate() {
            let w = t.node_words[2 + i / 2];
            let (a, b) = if i % 2 == 0 {
                (w[0], w[1])
            } else {
                (w[2], w[3])
            };
            assert_eq!((a, b), (n.a, n.b));
        }
        assert_eq!(t.tris.len(), kd.leaf_prims().len());
        for (j, &prim) in kd.leaf_prims().iter().enumerate() {
            assert_eq!(t.tris[j].prim(), prim);
        }
    }
}
