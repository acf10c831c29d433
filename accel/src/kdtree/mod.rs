//! SAH kd-tree: the acceleration structure of the paper, built in O(N log N) (Wald & Havran
//! 2006, [`build`]), stored in 8-byte nodes ([`layout`]), traversed front to back with a
//! stack bounded by the depth ([`traverse`]); optionally with perfect splits (triangles
//! clipped to the cells, [`clip`]).

pub mod build;
pub mod clip;
pub mod layout;
pub mod traverse;

use std::time::Instant;

use glam::Vec3;

pub use build::{depth_bound, KdBuildParams};
pub use clip::Aabb;
pub use layout::KdNode;

use crate::bvh2::TriVerts;
use crate::ray::{Hit, Ray, TraversalCounters};
use crate::stats::AccelStats;
use crate::{validate_input, Accel, AccelError};

/// Largest depth the builder produces (root = 0); the traversal stack has this many entries
/// plus one. `8 + 1.3·log2 N` stays below it for any `N < 2^32`.
pub const KD_MAX_DEPTH: u32 = 60;

/// A built kd-tree.
pub struct KdTree {
    nodes: Vec<KdNode>,
    leaf_prims: Vec<u32>,
    /// The triangles of every leaf in leaf order (`leaf_tris[i]` is `leaf_prims[i]`): a
    /// leaf's triangles are contiguous, as on the GPU, instead of an indirection per test.
    leaf_tris: Vec<TriVerts>,
    bounds: Aabb,
    scene_abs_max: f32,
    depth_limit: u32,
    empty_leaves: usize,
    stats: AccelStats,
}

impl KdTree {
    /// Validate the input and build; `name` goes to the stats.
    pub fn build(
        name: &str,
        params: KdBuildParams,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
    ) -> Result<KdTree, AccelError> {
        let t0 = Instant::now();
        validate_input(positions, triangles)?;
        let verts: Vec<[[f32; 3]; 3]> = triangles
            .iter()
            .map(|t| t.map(|i| positions[i as usize].to_array()))
            .collect();
        let built = build::build(&verts, params);
        let leaf_tris: Vec<TriVerts> = built
            .leaf_prims
            .iter()
            .map(|&p| {
                let v = &verts[p as usize];
                TriVerts::new(v[0], v[1], v[2], p)
            })
            .collect();
        let build_ms = t0.elapsed().as_secs_f64() * 1e3;
        let b = built.bounds;
        let scene_abs_max = (0..3)
            .map(|k| b.min[k].abs().max(b.max[k].abs()))
            .fold(0.0f32, f32::max);
        let stats = AccelStats {
            backend: name.to_string(),
            build_ms,
            bytes: built.nodes.len() * std::mem::size_of::<KdNode>()
                + leaf_tris.len() * std::mem::size_of::<TriVerts>(),
            nodes: built.nodes.len(),
            leaves: built.leaves,
            max_depth: built.max_depth,
            sah_cost: built.sah_cost as f32,
            triangles: triangles.len(),
            cpu_bytes: built.leaf_prims.len() * 4,
            build_phases: Vec::new(),
        };
        Ok(KdTree {
            nodes: built.nodes,
            leaf_prims: built.leaf_prims,
            leaf_tris,
            bounds: b,
            scene_abs_max,
            depth_limit: built.depth_limit,
            empty_leaves: built.empty_leaves,
            stats,
        })
    }

    /// All nodes, depth-first, root at 0 (see [`layout`]).
    pub fn nodes(&self) -> &[KdNode] {
        &self.nodes
    }
    /// Triangle references of the leaves (original indices), in leaf order.
    pub fn leaf_prims(&self) -> &[u32] {
        &self.leaf_prims
    }
    /// The leaves' triangles in leaf order (a leaf is `first..first + count` of this),
    /// each with its original index in `v0[3]`.
    pub fn leaf_tris(&self) -> &[TriVerts] {
        &self.leaf_tris
    }
    /// The root cell (bounds of all triangles).
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }
    /// Largest |coordinate| of the root cell (for the box dilation, as in the BVH).
    pub fn scene_abs_max(&self) -> f32 {
        self.scene_abs_max
    }
    /// The depth bound the builder used (`8 + 1.3·log2 N`); a GPU stack of this many
    /// entries is enough.
    pub fn depth_limit(&self) -> u32 {
        self.depth_limit
    }
    /// Leaves holding no triangle (cut-off empty space).
    pub fn empty_leaves(&self) -> usize {
        self.empty_leaves
    }

    #[inline(always)]
    fn run<const ANY: bool, const COUNT: bool>(&self, ray: &Ray, c: &mut TraversalCounters) -> Hit {
        let v = traverse::View {
            nodes: &self.nodes,
            leaf_tris: &self.leaf_tris,
            triangles: self.stats.triangles,
            bounds: self.bounds,
            scene_abs_max: self.scene_abs_max,
        };
        traverse::traverse::<ANY, COUNT>(&v, ray, c)
    }
}

impl Accel for KdTree {
    fn stats(&self) -> &AccelStats {
        &self.stats
    }
    fn intersect(&self, ray: &Ray) -> Hit {
        self.run::<false, false>(ray, &mut TraversalCounters::default())
    }
    fn occluded(&self, ray: &Ray) -> bool {
        self.run::<true, false>(ray, &mut TraversalCounters::default())
            .is_hit()
    }
    fn intersect_counted(&self, ray: &Ray, c: &mut TraversalCounters) -> Hit {
        self.run::<false, true>(ray, c)
    }
    fn occluded_counted(&self, ray: &Ray, c: &mut TraversalCounters) -> bool {
        self.run::<true, true>(ray, c).is_hit()
    }
    fn as_kdtree(&self) -> Option<&KdTree> {
        Some(self)
    }
}
