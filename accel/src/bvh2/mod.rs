//! Binary BVH: built by obvhs, flattened into our GPU-friendly layout ([`layout`]), traversed
//! by our own CPU code: [`traverse`] walks the binary layout (the reference for GPU kernels,
//! [`Bvh2::intersect_binary`]); [`wide`] is the CPU hot path over a 4-wide collapse.
//!
//! GPU kernels that want the same answers as the CPU must use the same slab test
//! ([`traverse`] module docs: `inv = 1/(d+0)`, NaN-dropping min/max, `tfar *= 1+4·2⁻²³`,
//! boxes dilated by [`traverse::box_dilation`]), the same triangle test and the same tie
//! policy.

pub mod build;
pub mod layout;
pub mod traverse;
pub mod wide;

use std::time::Instant;

use glam::Vec3;

use layout::NodePair;
pub use layout::{Bvh2Node, TriVerts};
pub use obvhs::BvhBuildParams;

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

/// How the tree over the triangles is made (both flatten into the same [`layout`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bvh2Builder {
    /// obvhs over all the triangles at once (PLOC, reinsertion, leaf collapse), flattened in
    /// one walk. Parts of obvhs' PLOC and reinsertion and the whole flattening run on one
    /// thread.
    Ploc,
    /// The triangles Morton-sorted and cut into Morton-cell chunks of at most `max_chunk`,
    /// each built by obvhs and flattened on its own thread, under a top built by obvhs over
    /// the chunks' halves (`build.rs`: `build_flat_chunked`). A mesh of at most
    /// `2·max_chunk` triangles is one chunk: the tree of [`Bvh2Builder::Ploc`]. For spatial
    /// splits (`Bvh2Quality::High`) it is [`Bvh2Builder::Ploc`].
    Chunked { max_chunk: usize },
}

impl Bvh2Builder {
    /// The default: chunks of at most 2^18 triangles, so meshes of up to 2^19 (the
    /// Conference room, the dragon) keep obvhs' tree and larger ones spread over the threads.
    pub const CHUNKED: Bvh2Builder = Bvh2Builder::Chunked { max_chunk: 1 << 18 };
}

/// A flattened BVH2 (see [`layout`] for the conventions of `nodes()` and `tris()`).
pub struct Bvh2 {
    pairs: Vec<NodePair>,
    tris: Vec<TriVerts>,
    prim_ids: Vec<u32>,
    scene_abs_max: f32,
    /// CPU-only 4-wide collapse of `pairs` (empty when the root is a leaf, or for a GPU
    /// build).
    wide: wide::Wide,
    rebuilt_subtrees: usize,
    stats: AccelStats,
}

impl Bvh2 {
    /// Validate the input and build, for the CPU.
    pub fn build(
        quality: Bvh2Quality,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
    ) -> Result<Bvh2, AccelError> {
        Self::build_for(quality, positions, triangles, crate::AccelUse::Cpu)
    }

    /// Validate the input and build for `user`: for the GPU without the 4-wide CPU view
    /// (the CPU queries then walk the binary tree, with the same hits).
    pub fn build_for(
        quality: Bvh2Quality,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        user: crate::AccelUse,
    ) -> Result<Bvh2, AccelError> {
        Self::build_with(Bvh2Builder::CHUNKED, quality, positions, triangles, user)
    }

    /// Validate the input and build with `builder` for `user`.
    pub fn build_with(
        builder: Bvh2Builder,
        quality: Bvh2Quality,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        user: crate::AccelUse,
    ) -> Result<Bvh2, AccelError> {
        let (name, builder) = match (quality, builder) {
            (Bvh2Quality::Fast, b @ Bvh2Builder::Chunked { .. }) => ("bvh2", b),
            (Bvh2Quality::Fast, Bvh2Builder::Ploc) => ("bvh2-ploc", Bvh2Builder::Ploc),
            (Bvh2Quality::High, _) => ("bvh2-hq", Bvh2Builder::Ploc),
        };
        Self::build_with_params_for(name, quality.params(), builder, positions, triangles, user)
    }

    /// Build with explicit obvhs parameters (for experiments) by [`Bvh2Builder::Ploc`];
    /// `name` goes to the stats.
    pub fn build_with_params(
        name: &str,
        params: BvhBuildParams,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
    ) -> Result<Bvh2, AccelError> {
        Self::build_with_params_for(
            name,
            params,
            Bvh2Builder::Ploc,
            positions,
            triangles,
            crate::AccelUse::Cpu,
        )
    }

    fn build_with_params_for(
        name: &str,
        params: BvhBuildParams,
        builder: Bvh2Builder,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        user: crate::AccelUse,
    ) -> Result<Bvh2, AccelError> {
        let t0 = Instant::now();
        validate_input(positions, triangles)?;
        let mut phases = vec![("validate", t0.elapsed().as_secs_f64() * 1e3)];
        let flat = match builder {
            Bvh2Builder::Chunked { max_chunk } if !params.pre_split => {
                build::build_flat_chunked(positions, triangles, params, max_chunk)
            }
            _ => build::build_flat(positions, triangles, params),
        };
        phases.extend_from_slice(&flat.phases);
        let t_wide = Instant::now();
        let wide = match user {
            crate::AccelUse::Cpu => wide::collapse(bytemuck::cast_slice(&flat.pairs), &flat.tris),
            crate::AccelUse::Gpu => wide::Wide::default(),
        };
        if user == crate::AccelUse::Cpu {
            phases.push(("wide", t_wide.elapsed().as_secs_f64() * 1e3));
        }
        let build_ms = t0.elapsed().as_secs_f64() * 1e3;
        let bytes = flat.pairs.len() * std::mem::size_of::<NodePair>()
            + flat.tris.len() * std::mem::size_of::<TriVerts>();
        let stats = AccelStats {
            backend: name.to_string(),
            build_ms,
            bytes,
            nodes: flat.nodes,
            leaves: flat.leaves,
            max_depth: flat.max_depth,
            sah_cost: flat.sah_cost,
            triangles: triangles.len(),
            cpu_bytes: wide.bytes(),
            build_phases: phases,
        };
        let root = flat.pairs[0].0[0];
        let scene_abs_max = (0..3)
            .map(|k| root.min[k].abs().max(root.max[k].abs()))
            .fold(0.0f32, f32::max);
        Ok(Bvh2 {
            pairs: flat.pairs,
            tris: flat.tris,
            prim_ids: flat.prim_ids,
            scene_abs_max,
            wide,
            rebuilt_subtrees: flat.rebuilt_subtrees,
            stats,
        })
    }

    /// Diagnostics: how many too-deep obvhs subtrees were rebuilt balanced to respect
    /// [`MAX_DEPTH`].
    pub fn rebuilt_subtrees(&self) -> usize {
        self.rebuilt_subtrees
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

    /// Closest hit by the binary traversal of `nodes()` (the GPU layout's algorithm); the
    /// `Accel` methods use the 4-wide CPU view and return the same hits.
    pub fn intersect_binary(&self, ray: &Ray, c: &mut TraversalCounters) -> Hit {
        traverse::traverse::<false, true>(&self.view(), ray, c)
    }

    /// Any hit by the binary traversal of `nodes()`.
    pub fn occluded_binary(&self, ray: &Ray, c: &mut TraversalCounters) -> bool {
        traverse::traverse::<true, true>(&self.view(), ray, c).is_hit()
    }

    #[inline(always)]
    fn run<const ANY: bool, const COUNT: bool>(&self, ray: &Ray, c: &mut TraversalCounters) -> Hit {
        if self.wide.nodes.is_empty() {
            traverse::traverse::<ANY, COUNT>(&self.view(), ray, c)
        } else {
            let v = wide::View4 {
                nodes: &self.wide.nodes,
                blocks: &self.wide.blocks,
                scene_abs_max: self.scene_abs_max,
            };
            wide::traverse4_dispatch::<ANY, COUNT>(&v, ray, c)
        }
    }

    #[inline(always)]
    fn view(&self) -> traverse::View<'_> {
        traverse::View {
            pairs: &self.pairs,
            tris: &self.tris,
            scene_abs_max: self.scene_abs_max,
        }
    }
}

impl Accel for Bvh2 {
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

    fn as_bvh2(&self) -> Option<&Bvh2> {
        Some(self)
    }
}
