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

use super::index::{bounding_cube, RecordIndex, Sphere};
use super::LookupKind;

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

impl MultiRefOctree {
    #[inline]
    fn quantise(&self, p: Vec3) -> UVec3 {
        quantise(self.origin, self.side, p)
    }

    /// Nodes are named by locational codes (a 1 bit, then the octant of each level from the
    /// root down), so the breadth-first order the GPU tables use, with children by octant,
    /// is simply the codes' numeric order. The build sorts (cell, record) references by
    /// code and derives the nodes from them level by level, instead of walking a pointer
    /// tree per reference (a cache miss per level) and keeping a `Vec` per node.
    pub fn build(spheres: &[Sphere]) -> MultiRefOctree {
        let (origin, side) = bounding_cube(spheres);
        // Each sphere's cells depend on it alone: found in parallel, in record order.
        let cells_of = |s: &Sphere| {
            // Deepest level whose cell side (side / 2^L) is at least the diameter.
            let ratio = side / (2.0 * s.radius).max(side * 1e-30);
            let level = (ratio.log2().floor().max(0.0) as u32).min(DEPTH);
            let lo = quantise(origin, side, s.centre - s.radius) >> (DEPTH - level);
            let hi = quantise(origin, side, s.centre + s.radius) >> (DEPTH - level);
            (level, lo, hi)
        };
        const CHUNK: usize = 2048;
        let chunks: Vec<(Vec<(u64, u32)>, u32)> = spheres
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(k, chunk)| {
                let mut out = Vec::with_capacity(4 * chunk.len());
                let mut max_level = 0;
                for (i, s) in chunk.iter().enumerate() {
                    let i = (k * CHUNK + i) as u32;
                    let (level, lo, hi) = cells_of(s);
                    max_level = max_level.max(level);
                    for z in lo.z..=hi.z {
                        for y in lo.y..=hi.y {
                            for x in lo.x..=hi.x {
                                out.push((code(level, UVec3::new(x, y, z)), i));
                            }
                        }
                    }
                }
                (out, max_level)
            })
            .collect();
        let max_level = chunks.iter().map(|c| c.1).max().unwrap_or(0);
        let mut pairs: Vec<(u64, u32)> = Vec::with_capacity(chunks.iter().map(|c| c.0.len()).sum());
        for (c, _) in &chunks {
            pairs.extend_from_slice(c);
        }
        // Stable, so each node's references stay in record order.
        radix_sort(&mut pairs, 3 * max_level + 1);

        // The codes of each level: the referenced ones and the parents of the level below.
        let mut levels: Vec<Vec<u64>> = vec![Vec::new(); max_level as usize + 1];
        let level_start = |l: u32| pairs.partition_point(|p| p.0 < 1u64 << (3 * l));
        for l in (0..=max_level).rev() {
            let referenced = pairs[level_start(l)..level_start(l + 1)]
                .iter()
                .map(|p| p.0);
            let parents = levels
                .get(l as usize + 1)
                .into_iter()
                .flatten()
                .map(|c| c >> 3);
            levels[l as usize] = merge_unique(referenced, parents);
        }
        levels[0] = vec![1]; // the root, even when empty

        let mut nodes = Vec::with_capacity(levels.iter().map(Vec::len).sum());
        let mut next_ref = 0usize;
        let mut level_base = 0usize;
        for l in 0..=max_level as usize {
            let below: &[u64] = levels.get(l + 1).map_or(&[], Vec::as_slice);
            let below_base = level_base + levels[l].len();
            let mut child = 0usize;
            for &c in &levels[l] {
                let first_child = child;
                let mut mask = 0u32;
                while child < below.len() && below[child] >> 3 == c {
                    mask |= 1 << (below[child] & 7);
                    child += 1;
                }
                let ref_start = next_ref;
                while next_ref < pairs.len() && pairs[next_ref].0 == c {
                    next_ref += 1;
                }
                nodes.push(OctreeNode {
                    child_base: if mask == 0 {
                        0
                    } else {
                        (below_base + first_child) as u32
                    },
                    child_mask: mask,
                    ref_start: ref_start as u32,
                    ref_count: (next_ref - ref_start) as u32,
                });
            }
            level_base = below_base;
        }
        MultiRefOctree {
            origin,
            side,
            nodes,
            refs: pairs.into_iter().map(|p| p.1).collect(),
            max_level,
        }
    }
}

/// The locational code of cell `c` of `level`: a 1 bit, then per level from the root the
/// octant (x | y << 1 | z << 2) taken.
#[inline]
fn code(level: u32, c: UVec3) -> u64 {
    // Each coordinate's bits spread to every third bit.
    fn spread(v: u32) -> u64 {
        let mut x = v as u64 & 0x1f_ffff;
        x = (x | x << 32) & 0x001f_0000_0000_ffff;
        x = (x | x << 16) & 0x001f_0000_ff00_00ff;
        x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
        x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
        x = (x | x << 2) & 0x1249_2492_4924_9249;
        x
    }
    1u64 << (3 * level) | spread(c.x) | spread(c.y) << 1 | spread(c.z) << 2
}

/// Stable LSD radix sort by the low `bits` bits of the key.
fn radix_sort(pairs: &mut Vec<(u64, u32)>, bits: u32) {
    const DIGIT: u32 = 8;
    let mut tmp = vec![(0u64, 0u32); pairs.len()];
    let mut shift = 0;
    while shift < bits {
        let digit = |k: u64| ((k >> shift) & ((1 << DIGIT) - 1)) as usize;
        let mut start = vec![0usize; 1 << DIGIT];
        for p in pairs.iter() {
            start[digit(p.0)] += 1;
        }
        // A digit all keys share moves nothing.
        if !start.contains(&pairs.len()) {
            let mut sum = 0;
            for s in start.iter_mut() {
                (*s, sum) = (sum, sum + *s);
            }
            for &p in pairs.iter() {
                let d = &mut start[digit(p.0)];
                tmp[*d] = p;
                *d += 1;
            }
            std::mem::swap(pairs, &mut tmp);
        }
        shift += DIGIT;
    }
}

/// The sorted union, without repeats, of two ascending sequences.
fn merge_unique(a: impl Iterator<Item = u64>, b: impl Iterator<Item = u64>) -> Vec<u64> {
    let (mut a, mut b) = (a.peekable(), b.peekable());
    let mut out: Vec<u64> = Vec::new();
    loop {
        let next = match (a.peek(), b.peek()) {
            (Some(&x), Some(&y)) if x <= y => a.next(),
            (Some(_), Some(_)) => b.next(),
            (Some(_), None) => a.next(),
            (None, Some(_)) => b.next(),
            (None, None) => return out,
        };
        let v = next.unwrap();
        if out.last() != Some(&v) {
            out.push(v);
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

    fn as_any(&self) -> &dyn std::any::Any {
        self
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

/// The build as it was before references became (node, record) pairs: one `Vec` of
/// references per node and a walk from the root per cell. The GPU tables are built from
/// `nodes` and `refs`, so the current build must reproduce it exactly.
/// Kept (hidden) as the reference the tests and `benches/cache_lookup.rs` compare against.
#[doc(hidden)]
pub fn build_reference(spheres: &[Sphere]) -> MultiRefOctree {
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
                        let oct = (((x >> sh) & 1)
                            | (((y >> sh) & 1) << 1)
                            | (((z >> sh) & 1) << 2)) as usize;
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

#[cfg(test)]
mod tests {
    use super::*;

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
        let mut rnd = crate::cache::xorshift_unit(seed);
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
            assert!(
                tree.max_level >= 15 && tree.refs.len() > n,
                "{}",
                tree.describe()
            );
            assert_same_as_reference(&spheres);
        }
        assert_same_as_reference(&[]);
        let one = Sphere {
            centre: Vec3::new(1.0, 2.0, 3.0),
            radius: 0.5,
        };
        assert_same_as_reference(&[one]);
        assert_same_as_reference(&[one; 40]);
        // Negative and NaN radii (no cells, or level 0) are placed as before too.
        let mut odd = random_spheres(500, 9);
        odd[10].radius = -0.01;
        odd[20].radius = f32::NAN;
        odd[30].radius = f32::INFINITY;
        assert_same_as_reference(&odd);
    }
}
