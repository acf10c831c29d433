//! The flat BVH2 layout shared by the CPU traversal and the GPU upload.
//!
//! # Nodes
//! `nodes()[0]` is the root. Node 1 is padding (all zero) so that every sibling pair starts
//! at an even index; with the 64-byte aligned storage used here a sibling pair then fills
//! exactly one cache line. For an inner node (`count == 0`) the two children are at
//! `left_or_first` (always even) and `left_or_first + 1`. For a leaf (`count > 0`) the
//! triangles are `tris()[left_or_first .. left_or_first + count]`. Boxes are conservative
//! (every triangle referenced below a node lies inside its box). Depth is at most
//! [`super::MAX_DEPTH`] (root = depth 0), so a traversal stack of `MAX_DEPTH` entries is enough
//! for a near-first traversal that pushes the far child.
//!
//! An empty scene is a single root leaf holding one degenerate triangle (all three vertices at
//! the origin, prim id `u32::MAX`) that can never be hit, so GPU code needs no special case.
//!
//! # Triangles
//! `tris()` is in leaf order. A triangle may appear several times when spatial splits were
//! used (`Bvh2Hq`); `prim_ids()[i]` (equal to `tris()[i].v0[3].to_bits()`) is the original
//! triangle index of slot `i`.

use bytemuck::{Pod, Zeroable};

/// One BVH2 node, 32 bytes. See the module documentation for the conventions.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Bvh2Node {
    pub min: [f32; 3],
    /// Inner: index of the first child (even; the second is at `+1`). Leaf: first triangle.
    pub left_or_first: u32,
    pub max: [f32; 3],
    /// 0 for an inner node, else the number of triangles in the leaf.
    pub count: u32,
}

impl Bvh2Node {
    #[inline(always)]
    pub fn is_leaf(&self) -> bool {
        self.count != 0
    }
}

/// One triangle, 48 bytes, 16-byte aligned, ready for a GPU storage buffer
/// (`array<vec4<f32>, 3>`). `v0[3]` holds the original triangle index as `f32` bits
/// (`f32::from_bits(prim)`, read back with `.to_bits()` / `bitcast<u32>`); `v1[3]` and
/// `v2[3]` are 0.
#[repr(C, align(16))]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct TriVerts {
    pub v0: [f32; 4],
    pub v1: [f32; 4],
    pub v2: [f32; 4],
}

impl TriVerts {
    #[inline]
    pub fn new(a: [f32; 3], b: [f32; 3], c: [f32; 3], prim: u32) -> TriVerts {
        TriVerts {
            v0: [a[0], a[1], a[2], f32::from_bits(prim)],
            v1: [b[0], b[1], b[2], 0.0],
            v2: [c[0], c[1], c[2], 0.0],
        }
    }

    /// The original triangle index stored in `v0[3]`.
    #[inline(always)]
    pub fn prim(&self) -> u32 {
        self.v0[3].to_bits()
    }
}

/// Two sibling nodes in one 64-byte aligned cache line (storage only; `nodes()` is the
/// public view).
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct NodePair(pub [Bvh2Node; 2]);

const _: () = assert!(std::mem::size_of::<Bvh2Node>() == 32);
const _: () = assert!(std::mem::size_of::<NodePair>() == 64);
const _: () = assert!(std::mem::size_of::<TriVerts>() == 48);
const _: () = assert!(std::mem::align_of::<TriVerts>() == 16);
