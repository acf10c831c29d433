//! The paper's multiple-reference octree: each record is referenced from every node of one
//! level whose cube its influence sphere overlaps, the level whose cells are at least the
//! sphere's diameter (so at most 2×2×2 nodes). A lookup walks from the root to the leaf
//! that contains the point, without a stack, testing the records of each node on the way.
//!
//! Points are quantised once to 2^DEPTH cells per axis; the child taken at each level is a
//! bit of those integer coordinates, and insertion uses the same quantisation of the
//! sphere's bounds, so a sphere's nodes always lie on the path of every point inside it.

use glam::{UVec3, Vec3};

use super::index::{bounding_cube, IndexView, LookupKind, RecordIndex, Sphere};

/// Levels below the root: points are quantised to 2^DEPTH cells per axis.
pub const DEPTH: u32 = 20;

/// A node as the GPU reads it: children stored contiguously for the octants set in
/// `child_mask`, the records in `refs[ref_start .. ref_start + ref_count]`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct OctreeNode {
    pub child_base: u32,
    pub child_mask: u32,
    pub ref_start: u32,
    pub ref_count: u32,
}

pub struct MultiRefOctree {
    pub origin: Vec3,
    pub side: f32,
    pub nodes: Vec<OctreeNode>,
    pub refs: Vec<u32>,
    pub max_level: u32,
}

struct BuildNode {
    children: [u32; 8],
    refs: Vec<u32>,
}

impl MultiRefOctree {
    #[inline]
    fn quantise(&self, p: Vec3) -> UVec3 {
        quantise(self.origin, self.side, p)
    }

    pub fn build(spheres: &[Sphere]) -> MultiRefOctree {
        let (origin, side) = bounding_cube(spheres);
        let mut nodes = vec![BuildNode {
            children: [u32::MAX; 8],
            refs: Vec::new(),
        }];
        let mut max_level = 0;
        for (i, s) in spheres.iter().enumerate() {
            // Deepest level whose cell side (side / 2^L) is at least the diameter.
            let ratio = side / (2.0 * s.radius).max(side * 1e-30);
            let level = (ratio.log2().floor().max(0.0) as u32).min(DEPTH);
            max_level = max_level.max(level);
            let lo = quantise(origin, side, s.centre - s.radius) >> (DEPTH - level);
            let hi = quantise(origin, side, s.centre + s.radius) >> (DEPTH - level);
            for z in lo.z..=hi.z {
                for y in lo.y..=hi.y {
                    for x in lo.x..=hi.x {
                        let mut node = 0usize;
                        for l in 1..=level {
                            let sh = level - l;
                            let oct =
                                (((x >> sh) & 1) | (((y >> sh) & 1) << 1) | (((z >> sh) & 1) << 2))
                                    as usize;
                            if nodes[node].children[oct] == u32::MAX {
                                nodes[node].children[oct] = nodes.len() as u32;
                                nodes.push(BuildNode {
                                    children: [u32::MAX; 8],
                                    refs: Vec::new(),
                                });
                            }
                            node = nodes[node].children[oct] as usize;
                        }
                        nodes[node].refs.push(i as u32);
                    }
                }
            }
        }
        // Flatten breadth first so each node's children are contiguous.
        let mut flat = Vec::with_capacity(nodes.len());
        let mut refs = Vec::new();
        let mut order = vec![0u32];
        let mut head = 0;
        flat.push(OctreeNode::default());
        while head < order.len() {
            let b = &nodes[order[head] as usize];
            let mut mask = 0u32;
            let base = order.len() as u32;
            for (oct, &c) in b.children.iter().enumerate() {
                if c != u32::MAX {
                    mask |= 1 << oct;
                    order.push(c);
                    flat.push(OctreeNode::default());
                }
            }
            flat[head] = OctreeNode {
                child_base: if mask == 0 { 0 } else { base },
                child_mask: mask,
                ref_start: refs.len() as u32,
                ref_count: b.refs.len() as u32,
            };
            refs.extend_from_slice(&b.refs);
            head += 1;
        }
        MultiRefOctree {
            origin,
            side,
            nodes: flat,
            refs,
            max_level,
        }
    }
}

/// Quantisation cells per unit length for a cube of `side` (the GPU table stores this
/// value, so both sides quantise with the same multiplication).
#[inline]
pub fn quantise_scale(side: f32) -> f32 {
    (1u32 << DEPTH) as f32 / side
}

#[inline]
fn quantise(origin: Vec3, side: f32, p: Vec3) -> UVec3 {
    let scale = quantise_scale(side);
    let q = ((p - origin) * scale).floor();
    let max = ((1u32 << DEPTH) - 1) as f32;
    q.clamp(Vec3::ZERO, Vec3::splat(max)).as_uvec3()
}

impl RecordIndex for MultiRefOctree {
    fn kind(&self) -> LookupKind {
        LookupKind::Octree
    }

    fn for_each_candidate(&self, p: Vec3, visit: &mut dyn FnMut(u32)) {
        let rel = p - self.origin;
        if self.nodes.is_empty()
            || rel.min_element() < 0.0
            || rel.max_element() > self.side
            || !rel.is_finite()
        {
            return; // outside every sphere
        }
        let q = self.quantise(p);
        let mut node = 0usize;
        let mut level = 0u32;
        loop {
            let n = self.nodes[node];
            for &r in &self.refs[n.ref_start as usize..(n.ref_start + n.ref_count) as usize] {
                visit(r);
            }
            if n.child_mask == 0 || level == DEPTH {
                return;
            }
            level += 1;
            let sh = DEPTH - level;
            let oct = ((q.x >> sh) & 1) | (((q.y >> sh) & 1) << 1) | (((q.z >> sh) & 1) << 2);
            if n.child_mask & (1 << oct) == 0 {
                return;
            }
            node = (n.child_base + (n.child_mask & ((1 << oct) - 1)).count_ones()) as usize;
        }
    }

    fn bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<OctreeNode>() + self.refs.len() * 4
    }

    fn view(&self) -> IndexView<'_> {
        IndexView::Octree(self)
    }

    fn describe(&self) -> String {
        format!(
            "multiple-reference octree: {} nodes, {} references, {} levels",
            self.nodes.len(),
            self.refs.len(),
            self.max_level + 1
        )
    }
}
