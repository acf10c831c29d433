//! The top level: a binary BVH over instance bounds (swept over the shutter interval),
//! median split on the longest centroid axis, one instance per leaf. Nodes are GPU-ready:
//! a leaf has `count` 1 and `index` its instance, an inner node `count` 0 and `index` its
//! left child (the right child follows it).

use glam::Vec3;

use crate::Ray;

#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TopNode {
    pub lo: [f32; 3],
    pub index: u32,
    pub hi: [f32; 3],
    pub count: u32,
}

impl TopNode {
    pub fn is_leaf(&self) -> bool {
        self.count != 0
    }
}

/// Deepest top-level tree the traversal stacks hold (median splits: log2 of the count).
pub const TOP_MAX_DEPTH: usize = 40;

#[derive(Clone, Debug, Default)]
pub struct TopBvh {
    pub nodes: Vec<TopNode>,
    pub depth: u32,
}

impl TopBvh {
    /// One leaf per box, in any order of `boxes`.
    pub fn build(boxes: &[(Vec3, Vec3)]) -> TopBvh {
        let mut top = TopBvh::default();
        if boxes.is_empty() {
            return top;
        }
        let mut order: Vec<u32> = (0..boxes.len() as u32).collect();
        top.nodes.push(TopNode {
            lo: [0.0; 3],
            index: 0,
            hi: [0.0; 3],
            count: 0,
        });
        top.split(boxes, &mut order, 0, 0);
        top
    }

    fn split(&mut self, boxes: &[(Vec3, Vec3)], items: &mut [u32], node: usize, depth: u32) {
        self.depth = self.depth.max(depth);
        let (lo, hi) = items
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &i| {
                (lo.min(boxes[i as usize].0), hi.max(boxes[i as usize].1))
            });
        self.nodes[node].lo = lo.to_array();
        self.nodes[node].hi = hi.to_array();
        if items.len() == 1 {
            self.nodes[node].index = items[0];
            self.nodes[node].count = 1;
            return;
        }
        let centre = |i: u32| boxes[i as usize].0 + boxes[i as usize].1;
        let (clo, chi) = items
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &i| {
                (lo.min(centre(i)), hi.max(centre(i)))
            });
        let axis = (chi - clo).max_position();
        let mid = items.len() / 2;
        items.select_nth_unstable_by(mid, |&a, &b| {
            centre(a)[axis].total_cmp(&centre(b)[axis]).then(a.cmp(&b))
        });
        let left = self.nodes.len();
        let blank = self.nodes[node];
        self.nodes.push(blank);
        self.nodes.push(blank);
        self.nodes[node].index = left as u32;
        self.nodes[node].count = 0;
        let (a, b) = items.split_at_mut(mid);
        self.split(boxes, a, left, depth + 1);
        self.split(boxes, b, left + 1, depth + 1);
    }
}

/// A conservative slab test (Ize 2013): the far distance is pushed out by 2γ(3) so a
/// rounded box never loses a hit, and min/max ignore the NaN of 0 · ∞.
#[derive(Clone, Copy)]
pub(crate) struct TopSlab {
    origin: Vec3,
    inv_dir: Vec3,
    tmin: f32,
}

impl TopSlab {
    pub(crate) fn new(ray: &Ray) -> TopSlab {
        TopSlab {
            origin: ray.origin,
            inv_dir: Vec3::ONE / ray.dir,
            tmin: ray.tmin,
        }
    }

    /// Entry distance if the ray meets the node within [tmin, tmax].
    #[inline]
    pub(crate) fn hit(&self, n: &TopNode, tmax: f32) -> Option<f32> {
        let t0 = (Vec3::from_array(n.lo) - self.origin) * self.inv_dir;
        let t1 = (Vec3::from_array(n.hi) - self.origin) * self.inv_dir;
        let mut near = self.tmin;
        let mut far = tmax;
        for k in 0..3 {
            let (a, b) = (t0[k].min(t1[k]), t0[k].max(t1[k]));
            near = near.max(a);
            far = far.min(b * (1.0 + 6.0 * f32::EPSILON));
        }
        (near <= far).then_some(near)
    }
}
