//! Binary BVH: built by obvhs, flattened into our GPU-friendly layout ([`layout`]), traversed
//! by our own CPU code ([`traverse`]).

pub mod build;
pub mod layout;
pub mod traverse;

use std::time::Instant;

use glam::Vec3;
use obvhs::BvhBuildParams;

pub use layout::{Bvh2Node, TriVerts};
use layout::NodePair;

use crate::ray::{Hit, Ray, TraversalCounters};
use crate::stats::AccelStats;
use crate::{validate_input, Accel, AccelError};

/// Maximum tree depth (root = 0) guaranteed by the builder; a traversal stack of this many
/// entries is always enough.
pub const MAX_DEPTH: u32 = 64;

/// Build quality presets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bvh2Quality {
    /// `BvhBuildParams::fast_build()`: PLOC (search radius 6), a little reinsertion, no splits.
    Fast,
    /// `BvhBuildParams::slow_build()`: spatial pre-splits, PLOC (radius 24), more reinsertion.
    High,
}

impl Bvh2Quality {
    pub fn params(self) -> BvhBuildParams {
        match self {
            Bvh2Quality::Fast => BvhBuildParams::fast_build(),
            Bvh2Quality::High => BvhBuildParams::slow_build(),
        }
    }
}

/// A flattened BVH2 (see [`layout`] for the conventions of `nodes()` and `tris()`).
pub struct Bvh2 {
    pairs: Vec<NodePair>,
    tris: Vec<TriVerts>,
    prim_ids: Vec<u32>,
    scene_abs_max: f32,
    stats: AccelStats,
}

impl Bvh2 {
    /// Validate the input and build.
    pub fn build(
        quality: Bvh2Quality,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
    ) -> Result<Bvh2, AccelError> {
        let t0 = Instant::now();
        validate_input(positions, triangles)?;
        let flat = build::build_flat(positions, triangles, quality.params());
        let build_ms = t0.elapsed().as_secs_f64() * 1e3;
        let bytes = flat.pairs.len() * std::mem::size_of::<NodePair>()
            + flat.tris.len() * std::mem::size_of::<TriVerts>();
        let stats = AccelStats {
            backend: match quality {
                Bvh2Quality::Fast => "bvh2".to_string(),
                Bvh2Quality::High => "bvh2-hq".to_string(),
            },
            build_ms,
            bytes,
            nodes: flat.nodes,
            leaves: flat.leaves,
            max_depth: flat.max_depth,
            sah_cost: flat.sah_cost,
            triangles: triangles.len(),
        };
        let _ = (flat.obvhs_ms, flat.rebuilt_subtrees);
        let root = flat.pairs[0].0[0];
        let scene_abs_max = (0..3)
            .map(|k| root.min[k].abs().max(root.max[k].abs()))
            .fold(0.0f32, f32::max);
        Ok(Bvh2 { pairs: flat.pairs, tris: flat.tris, prim_ids: flat.prim_ids, scene_abs_max, stats })
    }

    /// All nodes; `nodes()[0]` is the root, `nodes()[1]` padding. Length is even.
    pub fn nodes(&self) -> &[Bvh2Node] {
        bytemuck::cast_slice(&self.pairs)
    }

    /// Triangles in leaf order (with duplicates when spatial splits were used).
    pub fn tris(&self) -> &[TriVerts] {
        &self.tris
    }

    /// Original triangle index of each slot of `tris()`.
    pub fn prim_ids(&self) -> &[u32] {
        &self.prim_ids
    }

    /// The node array as bytes (for a GPU upload).
    pub fn nodes_bytes(&self) -> &[u8] {
        bytemuck::cast_slice(&self.pairs)
    }

    /// Largest |coordinate| of the scene bounds: GPU traversals must dilate boxes by
    /// `16·f32::EPSILON·(max|origin| + scene_abs_max())` like the CPU one
    /// (see [`traverse::box_dilation`]) to return the same hits.
    pub fn scene_abs_max(&self) -> f32 {
        self.scene_abs_max
    }

    /// The triangle array as bytes (for a GPU upload).
    pub fn tris_bytes(&self) -> &[u8] {
        bytemuck::cast_slice(&self.tris)
    }

    #[inline(always)]
    fn view(&self) -> traverse::View<'_> {
        traverse::View { pairs: &self.pairs, tris: &self.tris, scene_abs_max: self.scene_abs_max }
    }
}

impl Accel for Bvh2 {
    fn stats(&self) -> &AccelStats {
        &self.stats
    }

    fn intersect(&self, ray: &Ray) -> Hit {
        traverse::traverse::<false, false>(&self.view(), ray, &mut TraversalCounters::default())
    }

    fn occluded(&self, ray: &Ray) -> bool {
        traverse::traverse::<true, false>(&self.view(), ray, &mut TraversalCounters::default())
            .is_hit()
    }

    fn intersect_counted(&self, ray: &Ray, c: &mut TraversalCounters) -> Hit {
        traverse::traverse::<false, true>(&self.view(), ray, c)
    }

    fn occluded_counted(&self, ray: &Ray, c: &mut TraversalCounters) -> bool {
        traverse::traverse::<true, true>(&self.view(), ray, c).is_hit()
    }

    fn as_bvh2(&self) -> Option<&Bvh2> {
        Some(self)
    }
}
