//! The compact kd-tree layout shared by the CPU traversal and the GPU upload.
//!
//! # Nodes (8 bytes)
//! Depth-first order, root at 0; the *below* child of an inner node (coordinates `<= split`)
//! is the next node, the *above* child (`>= split`) is stored. `flags = b & 3`:
//! * `0, 1, 2`: an inner node splitting that axis; `a` holds the split position (f32 bits),
//!   `b >> 2` the index of the above child.
//! * `3`: a leaf; `a` is the first entry in `leaf_prims`, `b >> 2` the number of triangles.
//!
//! # Triangles
//! `leaf_prims[i]` is an original triangle index; a triangle is referenced by every leaf
//! whose cell it touches. The triangles themselves are stored once, in input order, as
//! [`crate::TriVerts`] (so `tris[leaf_prims[i]]`).

use bytemuck::{Pod, Zeroable};

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct KdNode {
    pub a: u32,
    pub b: u32,
}

const _: () = assert!(std::mem::size_of::<KdNode>() == 8);

/// Largest child index / leaf count representable in 30 bits.
pub const KD_MAX_INDEX: u32 = (1 << 30) - 1;

impl KdNode {
    pub fn inner(axis: u32, split: f32, above: u32) -> KdNode {
        assert!(axis < 3 && above <= KD_MAX_INDEX, "kd-tree too large");
        KdNode {
            a: split.to_bits(),
            b: axis | (above << 2),
        }
    }

    pub fn leaf(first: u32, count: u32) -> KdNode {
        assert!(count <= KD_MAX_INDEX, "kd-tree leaf too large");
        KdNode {
            a: first,
            b: 3 | (count << 2),
        }
    }

    #[inline(always)]
    pub fn is_leaf(&self) -> bool {
        self.b & 3 == 3
    }
    /// Split axis of an inner node.
    #[inline(always)]
    pub fn axis(&self) -> usize {
        (self.b & 3) as usize
    }
    #[inline(always)]
    pub fn split(&self) -> f32 {
        f32::from_bits(self.a)
    }
    /// Index of the above child of an inner node.
    #[inline(always)]
    pub fn above(&self) -> u32 {
        self.b >> 2
    }
    /// First entry in `leaf_prims` of a leaf.
    #[inline(always)]
    pub fn first(&self) -> u32 {
        self.a
    }
    /// Number of triangles of a leaf.
    #[inline(always)]
    pub fn count(&self) -> u32 {
        self.b >> 2
    }
}
