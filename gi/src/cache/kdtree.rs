//! A kd-tree over the records (after Wang et al. 2009): split at the median record
//! position on the widest axis; every node keeps the bounds of its records' influence
//! spheres, and a lookup descends into each child whose bounds contain the point.

use glam::Vec3;

use super::index::{RecordIndex, Sphere};
use super::LookupKind;

const LEAF_SIZE: usize = 4;
/// Depth bound of the stack a lookup needs (a median split halves the records).
pub const MAX_DEPTH: usize = 48;

/// A node as the GPU reads it: sphere bounds; `a`/`b` are the children of an inner node,
/// or (first record, count | LEAF) of a leaf.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct KdNode {
    pub lo: [f32; 3],
    pub a: u32,
    pub hi: [f32; 3],
    pub b: u32,
}

pub const LEAF: u32 = 1 << 31;

pub struct RecordKdTree {
    pub nodes: Vec<KdNode>,
    /// Record indices in leaf order.
    pub items: Vec<u32>,
}

impl RecordKdTree {
    pub fn build(spheres: &[Sphere]) -> RecordKdTree {
        let mut items: Vec<u32> = (0..spheres.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * spheres.len() / LEAF_SIZE + 1);
        if !spheres.is_empty() {
            build_node(spheres, &mut items, 0, &mut nodes, 0);
        }
        RecordKdTree { nodes, items }
    }
}

fn build_node(
    spheres: &[Sphere],
    items: &mut [u32],
    offset: usize,
    nodes: &mut Vec<KdNode>,
    depth: usize,
) -> u32 {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    let mut clo = Vec3::splat(f32::INFINITY);
    let mut chi = Vec3::splat(f32::NEG_INFINITY);
    for &i in items.iter() {
        let s = spheres[i as usize];
        lo = lo.min(s.centre - s.radius);
        hi = hi.max(s.centre + s.radius);
        clo = clo.min(s.centre);
        chi = chi.max(s.centre);
    }
    let me = nodes.len();
    nodes.push(KdNode {
        lo: lo.to_array(),
        hi: hi.to_array(),
        ..Default::default()
    });
    if items.len() <= LEAF_SIZE || depth + 1 >= MAX_DEPTH {
        nodes[me].a = offset as u32;
        nodes[me].b = items.len() as u32 | LEAF;
        return me as u32;
    }
    let ext = chi - clo;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = items.len() / 2;
    items.select_nth_unstable_by(mid, |&a, &b| {
        spheres[a as usize].centre[axis].total_cmp(&spheres[b as usize].centre[axis])
    });
    let (left, right) = items.split_at_mut(mid);
    let a = build_node(spheres, left, offset, nodes, depth + 1);
    let b = build_node(spheres, right, offset + mid, nodes, depth + 1);
    nodes[me].a = a;
    nodes[me].b = b;
    me as u32
}

#[inline]
fn contains(n: &KdNode, p: Vec3) -> bool {
    p.x >= n.lo[0]
        && p.y >= n.lo[1]
        && p.z >= n.lo[2]
        && p.x <= n.hi[0]
        && p.y <= n.hi[1]
        && p.z <= n.hi[2]
}

impl RecordIndex for RecordKdTree {
    fn kind(&self) -> LookupKind {
        LookupKind::KdTree
    }

    fn for_each_candidate(&self, p: Vec3, visit: &mut dyn FnMut(u32)) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = [0u32; MAX_DEPTH + 1];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let n = &self.nodes[stack[sp] as usize];
            if !contains(n, p) {
                continue;
            }
            if n.b & LEAF != 0 {
                let start = n.a as usize;
                for &i in &self.items[start..start + (n.b & !LEAF) as usize] {
                    visit(i);
                }
            } else {
                stack[sp] = n.a;
                stack[sp + 1] = n.b;
                sp += 2;
            }
        }
    }

    fn bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<KdNode>() + self.items.len() * 4
    }

    fn as_any(&self) -> &dyn std::any::Any {
        self
    }

    fn describe(&self) -> String {
        format!(
            "kd-tree over records: {} nodes, leaves of up to {LEAF_SIZE}",
            self.nodes.len()
        )
    }
}
