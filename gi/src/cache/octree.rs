//! The paper's multiple-reference octree: each record is referenced from every node of one
//! level whose cube its influence sphere overlaps, the level whose cells are at least the
//! sphere's diameter (so at most 2×2×2 nodes). A lookup walks from the root to the leaf
//! that contains the point, without a stack, testing the records of each node on the way.
//!
//! Points are quantised once to 2^DEPTH cells per axis; the child taken at each level is a
//! bit of those integer coordinates, and insertion uses the same quantisation of the
//! sphere's bounds, so a sphere's nodes always lie on the path of every point inside it.

use glam::{UVec3, Vec3};
use rayon::prelude::*;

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

/// Children of a node during the build (`u32::MAX`: none); its records are kept apart as
/// (node, record) pairs, so a node costs no allocation.
type BuildChildren = [u32; 8];

/// Where one sphere is referenced: its level and the range of cells at that level.
#[derive(Clone, Copy)]
struct Placement {
    level: u32,
    lo: UVec3,
    hi: UVec3,
}

impl MultiRefOctree {
    #[inline]
    fn quantise(&self, p: Vec3) -> UVec3 {
        quantise(self.origin, self.side, p)
    }

    pub fn build(spheres: &[Sphere]) -> MultiRefOctree {
        let (origin, side) = bounding_cube(spheres);
        // Each sphere's level and cells depend on it alone: computed in parallel.
        let placements: Vec<Placement> = spheres
            .par_iter()
            .with_min_len(1024)
            .map(|s| {
                // Deepest level whose cell side (side / 2^L) is at least the diameter.
                let ratio = side / (2.0 * s.radius).max(side * 1e-30);
                let level = (ratio.log2().floor().max(0.0) as u32).min(DEPTH);
                Placement {
                    level,
                    lo: quantise(origin, side, s.centre - s.radius) >> (DEPTH - level),
                    hi: quantise(origin, side, s.centre + s.radius) >> (DEPTH - level),
                }
            })
            .collect();
        let max_level = placements.iter().map(|p| p.level).max().unwrap_or(0);

        let mut children: Vec<BuildChildren> = Vec::with_capacity(2 * spheres.len() + 1);
        children.push([u32::MAX; 8]);
        // (build node, record) in record order: a stable sort by node later keeps each
        // node's references in record order.
        let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(2 * spheres.len());
        for (i, pl) in placements.iter().enumerate() {
            // The cells of one sphere (2×2×2 at most) share the path down to where their
            // coordinates first differ: walk that part once.
            let differ = (pl.lo.x ^ pl.hi.x) | (pl.lo.y ^ pl.hi.y) | (pl.lo.z ^ pl.hi.z);
            let shared = pl.level - (u32::BITS - differ.leading_zeros()).min(pl.level);
            let top = descend(&mut children, 0, pl.lo, pl.level, 0, shared);
            for z in pl.lo.z..=pl.hi.z {
                for y in pl.lo.y..=pl.hi.y {
                    for x in pl.lo.x..=pl.hi.x {
                        let node = descend(
                            &mut children,
                            top,
                            UVec3::new(x, y, z),
                            pl.level,
                            shared,
                            pl.level,
                        );
                        pairs.push((node, i as u32));
                    }
                }
            }
        }

        // Flatten breadth first so each node's children are contiguous.
        let mut flat = Vec::with_capacity(children.len());
        let mut order = Vec::with_capacity(children.len());
        let mut flat_of = vec![0u32; children.len()];
        order.push(0u32);
        let mut head = 0;
        while head < order.len() {
            let b = &children[order[head] as usize];
            let mut mask = 0u32;
            let base = order.len() as u32;
            for (oct, &c) in b.iter().enumerate() {
                if c != u32::MAX {
                    mask |= 1 << oct;
                    flat_of[c as usize] = order.len() as u32;
                    order.push(c);
                }
            }
            flat.push(OctreeNode {
                child_base: if mask == 0 { 0 } else { base },
                child_mask: mask,
                ref_start: 0,
                ref_count: 0,
            });
            head += 1;
        }
        // References by a counting sort on the flat node.
        for &(node, _) in &pairs {
            flat[flat_of[node as usize] as usize].ref_count += 1;
        }
        let mut next = 0u32;
        for n in flat.iter_mut() {
            n.ref_start = next;
            next += n.ref_count;
        }
        let mut fill: Vec<u32> = flat.iter().map(|n| n.ref_start).collect();
        let mut refs = vec![0u32; pairs.len()];
        for &(node, i) in &pairs {
            let f = &mut fill[flat_of[node as usize] as usize];
            refs[*f as usize] = i;
            *f += 1;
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

/// From `node` at level `from`, follow (creating as needed) the path of the cell `c` of
/// level `level` down to level `to`; returns the node reached.
#[inline]
fn descend(
    children: &mut Vec<BuildChildren>,
    mut node: u32,
    c: UVec3,
    level: u32,
    from: u32,
    to: u32,
) -> u32 {
    for l in from + 1..=to {
        let sh = level - l;
        let oct = (((c.x >> sh) & 1) | (((c.y >> sh) & 1) << 1) | (((c.z >> sh) & 1) << 2)) as usize;
        let next = children[node as usize][oct];
        node = if next == u32::MAX {
            let new = children.len() as u32;
            children[node as usize][oct] = new;
            children.push([u32::MAX; 8]);
            new
        } else {
            next
        };
    }
    node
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The build as it was before references became (node, record) pairs: one `Vec` of
    /// references per node and a walk from the root per cell. The GPU tables are built from
    /// `nodes` and `refs`, so the current build must reproduce it exactly.
    fn build_reference(spheres: &[Sphere]) -> MultiRefOctree {
        struct BuildNode {
            children: [u32; 8],
            refs: Vec<u32>,
        }
        let (origin, side) = bounding_cube(spheres);
        let mut nodes = vec![BuildNode {
            children: [u32::MAX; 8],
            refs: Vec::new(),
        }];
        let mut max_level = 0;
        for (i, s) in spheres.iter().enumerate() {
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

    fn assert_same_as_reference(spheres: &[Sphere]) {
        let (a, b) = (MultiRefOctree::build(spheres), build_reference(spheres));
        assert_eq!(a.origin, b.origin);
        assert_eq!(a.side.to_bits(), b.side.to_bits());
        assert_eq!(a.max_level, b.max_level);
        assert_eq!(a.nodes.len(), b.nodes.len());
        assert!(a.nodes == b.nodes, "nodes differ");
        assert!(a.refs == b.refs, "refs differ");
    }

    fn random_spheres(n: usize, seed: u32) -> Vec<Sphere> {
        let mut s = seed.max(1);
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s as f32 / u32::MAX as f32
        };
        (0..n)
            .map(|i| {
                let centre = match i % 3 {
                    0 => Vec3::new(rnd(), rnd(), 0.0),
                    1 => Vec3::new(rnd(), rnd(), rnd()) * 3.0 - 1.0,
                    _ => Vec3::splat(0.5) + Vec3::new(rnd(), rnd(), rnd()) * 0.01,
                };
                // Radii over six decades, a few huge (level 0) and a few zero.
                let radius = match i % 101 {
                    0 => 5.0,
                    1 => 0.0,
                    _ => 1e-6 * 1e6f32.powf(rnd()),
                };
                Sphere { centre, radius }
            })
            .collect()
    }

    #[test]
    fn the_build_reproduces_the_reference_nodes_and_references() {
        for (n, seed) in [(5000, 3), (20000, 11), (300, 5)] {
            let spheres = random_spheres(n, seed);
            let tree = MultiRefOctree::build(&spheres);
            assert!(tree.max_level >= 15 && tree.refs.len() > n, "{}", tree.describe());
            assert_same_as_reference(&spheres);
        }
        assert_same_as_reference(&[]);
        let one = Sphere {
            centre: Vec3::new(1.0, 2.0, 3.0),
            radius: 0.5,
        };
        assert_same_as_reference(&[one]);
        assert_same_as_reference(&[one; 40]);
    }
}
