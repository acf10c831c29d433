//! BVH2 construction: obvhs (PLOC + reinsertion + leaf collapse, optional spatial pre-splits)
//! builds the tree, then we flatten it into our layout ([`super::layout`]) with recomputed,
//! conservative boxes and a bounded depth.

use std::time::Instant;

use glam::{Vec3, Vec3A};
use obvhs::{
    aabb::Aabb,
    bvh2::{
        leaf_collapser::collapse, node::Bvh2Node as ObNode, reinsertion::ReinsertionOptimizer,
        Bvh2 as ObBvh2,
    },
    ploc::PlocBuilder,
    splits::split_aabbs_preset,
    triangle::Triangle,
    BvhBuildParams,
};

use super::layout::{Bvh2Node, NodePair, TriVerts};
use super::MAX_DEPTH;

/// Subtrees rooted at this depth that are too tall to fit `MAX_DEPTH` are rebuilt as
/// balanced (object-median) trees. `REBUILD_DEPTH + 30 < MAX_DEPTH` covers any input size.
const REBUILD_DEPTH: u32 = 24;
/// Leaf size of the balanced fallback builder.
const FALLBACK_LEAF: usize = 4;

pub(crate) struct Flat {
    pub pairs: Vec<NodePair>,
    pub tris: Vec<TriVerts>,
    pub prim_ids: Vec<u32>,
    pub nodes: usize,
    pub leaves: usize,
    pub max_depth: u32,
    pub sah_cost: f32,
    /// Wall milliseconds of each phase, in order.
    pub phases: Vec<(&'static str, f64)>,
    pub rebuilt_subtrees: usize,
}

/// obvhs' SAH leaf collapse (`obvhs::bvh2::leaf_collapser::collapse`): a node whose two
/// children are leaves (after their own collapse) becomes one leaf when the pair holds at most
/// `max_prims` primitives and `A(node)·(n − traversal_cost) ≤ A(left)·n_l + A(right)·n_r`.
#[derive(Clone, Copy)]
struct LeafCollapse {
    max_prims: u32,
    traversal_cost: f32,
}

/// Run obvhs' builder (the body of `obvhs::bvh2::builder::build_bvh2_from_tris`, minus its
/// debug-only validation). `aabbs` are the triangles' boxes. Where nothing runs after the
/// leaf collapse (no post-collapse reinsertion), the collapse is returned for the flattening
/// to apply in its own walk, which gives the same tree without obvhs' compaction pass over
/// every node.
fn obvhs_build(
    tris: &[Triangle],
    aabbs: &[Aabb],
    config: BvhBuildParams,
    phases: &mut Vec<(&'static str, f64)>,
) -> (ObBvh2, Option<LeafCollapse>) {
    let mut clock = Instant::now();
    let mut lap = |name: &'static str, phases: &mut Vec<(&'static str, f64)>| {
        phases.push((name, clock.elapsed().as_secs_f64() * 1e3));
        clock = Instant::now();
    };
    let mut bvh2 = if config.pre_split {
        let mut largest_half_area = 0.0f32;
        let mut avg_area = 0.0f32;
        let mut aabbs = aabbs
            .iter()
            .map(|aabb| {
                let half_area = aabb.half_area();
                largest_half_area = half_area.max(largest_half_area);
                avg_area += half_area;
                *aabb
            })
            .collect::<Vec<_>>();
        let mut indices = (0..tris.len() as u32).collect::<Vec<_>>();
        avg_area /= tris.len() as f32;
        split_aabbs_preset(&mut aabbs, &mut indices, tris, avg_area, largest_half_area);
        PlocBuilder::with_capacity(aabbs.len()).build(
            config.ploc_search_distance,
            &aabbs,
            indices,
            config.sort_precision,
            config.search_depth_threshold,
        )
    } else {
        PlocBuilder::with_capacity(tris.len()).build(
            config.ploc_search_distance,
            aabbs,
            (0..tris.len() as u32).collect::<Vec<_>>(),
            config.sort_precision,
            config.search_depth_threshold,
        )
    };
    bvh2.uses_spatial_splits = config.pre_split;
    lap("ploc", phases);
    let mut reinsertion = ReinsertionOptimizer::default();
    reinsertion.run(&mut bvh2, config.reinsertion_batch_ratio, None);
    lap("reinsert", phases);
    let max_prims = config.max_prims_per_leaf.clamp(1, 255);
    let post_ratio =
        config.reinsertion_batch_ratio * config.post_collapse_reinsertion_batch_ratio_multiplier;
    if post_ratio <= 0.0 {
        // obvhs' collapse leaves these trees alone.
        let skip = max_prims <= 1
            || bvh2.nodes.len() as u32 <= max_prims * 2 + 1
            || bvh2.primitive_indices.len() as u32 <= max_prims
            || bvh2.nodes.is_empty()
            || bvh2.nodes[0].is_leaf();
        let fused = (!skip).then_some(LeafCollapse {
            max_prims,
            traversal_cost: config.collapse_traversal_cost,
        });
        return (bvh2, fused);
    }
    collapse(&mut bvh2, max_prims, config.collapse_traversal_cost);
    lap("collapse", phases);
    reinsertion.run(&mut bvh2, post_ratio, None);
    lap("reinsert2", phases);
    (bvh2, None)
}

/// The obvhs tree's reachable nodes laid out in the flattening's own order (a node's child
/// pair is placed when the node is visited, the left subtree first): every later pass then
/// reads memory front to back instead of chasing the reinsertion-scrambled obvhs indices, and
/// children always follow their parent.
struct DfsTree<'a> {
    nodes: Vec<ObNode>,
    prims: &'a [u32],
    uses_splits: bool,
}

fn dfs_tree(ob: &ObBvh2) -> DfsTree<'_> {
    let mut nodes: Vec<ObNode> = Vec::with_capacity(ob.nodes.len());
    nodes.push(ob.nodes[0]);
    let mut stack: Vec<(u32, usize)> = Vec::with_capacity(256);
    stack.push((0, 0));
    while let Some((n, i)) = stack.pop() {
        let node = &ob.nodes[n as usize];
        if node.is_leaf() {
            continue;
        }
        let c = node.first_index;
        let j = nodes.len();
        nodes.push(ob.nodes[c as usize]);
        nodes.push(ob.nodes[c as usize + 1]);
        nodes[i].first_index = j as u32;
        stack.push((c + 1, j + 1));
        stack.push((c, j));
    }
    DfsTree {
        nodes,
        prims: &ob.primitive_indices,
        uses_splits: ob.uses_spatial_splits,
    }
}

/// Per node of a [`DfsTree`], after the leaf collapse (if any): the subtree height (edges to
/// the deepest leaf) and the primitive count of a leaf (0: an inner node).
struct Shape {
    height: Vec<u32>,
    leaf_prims: Vec<u32>,
}

fn shape(tree: &DfsTree<'_>, collapse: Option<LeafCollapse>) -> Shape {
    let nodes = &tree.nodes;
    let n = nodes.len();
    let mut height = vec![0u32; n];
    let mut leaf_prims = vec![0u32; n];
    // Children follow their parent: one backward sweep sees them first.
    for i in (0..n).rev() {
        let node = &nodes[i];
        if node.is_leaf() {
            leaf_prims[i] = node.prim_count;
            continue;
        }
        let c = node.first_index as usize;
        let (l, r) = (leaf_prims[c], leaf_prims[c + 1]);
        let total = l + r;
        let collapses = collapse.is_some_and(|lc| {
            if l == 0 || r == 0 || total > lc.max_prims {
                return false;
            }
            let (left, right) = (&nodes[c], &nodes[c + 1]);
            let collapse_cost = node.aabb().half_area() * (total as f32 - lc.traversal_cost);
            let base_cost =
                left.aabb().half_area() * l as f32 + right.aabb().half_area() * r as f32;
            // Two single-primitive leaves (total 2) of the same (split) primitive; leaves
            // keep obvhs' first index in the DFS tree.
            let same_prim = left.first_index == right.first_index && total == 2;
            collapse_cost <= base_cost || same_prim
        });
        if collapses {
            leaf_prims[i] = total;
        } else {
            height[i] = 1 + height[c].max(height[c + 1]);
        }
    }
    Shape { height, leaf_prims }
}

/// Appends the primitive indices under node `n` of `tree`, left subtree first.
fn gather_prims(tree: &DfsTree<'_>, n: u32, out: &mut Vec<u32>) {
    let mut s = vec![n];
    while let Some(m) = s.pop() {
        let mn = &tree.nodes[m as usize];
        if mn.is_leaf() {
            let first = mn.first_index as usize;
            out.extend_from_slice(&tree.prims[first..first + mn.prim_count as usize]);
        } else {
            s.push(mn.first_index + 1);
            s.push(mn.first_index);
        }
    }
}

#[derive(Clone, Copy)]
struct Bounds {
    min: Vec3,
    max: Vec3,
}

impl Bounds {
    const EMPTY: Bounds = Bounds {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };
    fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    fn union(&self, o: &Bounds) -> Bounds {
        Bounds {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }
    fn area(&self) -> f32 {
        let d = (self.max - self.min).max(Vec3::ZERO);
        2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
    }
}

/// Surface area of a node box (0 for an empty one).
fn node_area(n: &Bvh2Node) -> f32 {
    Bounds {
        min: n.min.into(),
        max: n.max.into(),
    }
    .area()
}

fn tri_bounds(t: &Triangle) -> Bounds {
    let mut b = Bounds::EMPTY;
    for v in [t.v0, t.v1, t.v2] {
        b.grow(Vec3::from(v));
    }
    b
}

enum Task {
    /// Flatten obvhs node `ob` into output node `out`.
    Ob { ob: u32, out: usize, depth: u32 },
    /// Build a balanced subtree over these original prim indices into output node `out`.
    Balanced {
        prims: Vec<u32>,
        out: usize,
        depth: u32,
    },
}

struct Flattener<'a> {
    ob_tris: &'a [Triangle],
    nodes: Vec<Bvh2Node>,
    tris: Vec<TriVerts>,
    prim_ids: Vec<u32>,
    uses_splits: bool,
    leaves: usize,
    max_depth: u32,
}

impl Flattener<'_> {
    fn alloc_pair(&mut self) -> usize {
        let j = self.nodes.len();
        debug_assert!(j.is_multiple_of(2));
        self.nodes.push(Bvh2Node::default());
        self.nodes.push(Bvh2Node::default());
        j
    }

    /// Emit a leaf over `prims` (original indices, deduplicated here) with box `b`.
    fn emit_leaf(&mut self, out: usize, prims: &mut Vec<u32>, b: Bounds, depth: u32) {
        prims.sort_unstable();
        prims.dedup();
        let first = self.tris.len() as u32;
        for &p in prims.iter() {
            let t = &self.ob_tris[p as usize];
            self.tris.push(TriVerts::new(
                Vec3::from(t.v0).into(),
                Vec3::from(t.v1).into(),
                Vec3::from(t.v2).into(),
                p,
            ));
            self.prim_ids.push(p);
        }
        self.nodes[out] = Bvh2Node {
            min: b.min.into(),
            left_or_first: first,
            max: b.max.into(),
            count: prims.len() as u32,
        };
        self.leaves += 1;
        self.max_depth = self.max_depth.max(depth);
    }

    fn bounds_of(&self, prims: &[u32]) -> Bounds {
        let mut b = Bounds::EMPTY;
        for &p in prims {
            b = b.union(&tri_bounds(&self.ob_tris[p as usize]));
        }
        b
    }

    /// Leaf box: the union of the full triangle boxes, clipped (when spatial splits were used)
    /// by obvhs' split box dilated by a few ULPs, since the split boxes are computed from
    /// rounded clip points and could otherwise shave a sliver off the triangle.
    fn leaf_bounds(&self, prims: &[u32], clip: &Aabb) -> Bounds {
        let full = self.bounds_of(prims);
        if !self.uses_splits {
            return full;
        }
        let cmin = Vec3::from(clip.min);
        let cmax = Vec3::from(clip.max);
        let mag = cmin
            .abs()
            .max(cmax.abs())
            .max(full.min.abs().max(full.max.abs()));
        let pad = mag * (16.0 * f32::EPSILON) + Vec3::splat(f32::MIN_POSITIVE);
        Bounds {
            min: full.min.max(cmin - pad),
            max: full.max.min(cmax + pad),
        }
    }
}

/// Flatten an obvhs BVH2 into our layout.
fn flatten<'a>(
    ob: &ObBvh2,
    ob_tris: &'a [Triangle],
    collapse: Option<LeafCollapse>,
) -> (Flattener<'a>, usize) {
    let tree = dfs_tree(ob);
    let mut f = Flattener {
        ob_tris,
        nodes: Vec::with_capacity(tree.nodes.len() + 2),
        tris: Vec::with_capacity(tree.prims.len()),
        prim_ids: Vec::with_capacity(tree.prims.len()),
        uses_splits: tree.uses_splits,
        leaves: 0,
        max_depth: 0,
    };
    f.alloc_pair(); // root + padding
    let Shape { height, leaf_prims } = shape(&tree, collapse);
    let mut rebuilt = 0usize;
    let mut scratch: Vec<u32> = Vec::with_capacity(256);
    let mut stack = vec![Task::Ob {
        ob: 0,
        out: 0,
        depth: 0,
    }];
    while let Some(task) = stack.pop() {
        match task {
            Task::Ob { ob: n, out, depth } => {
                let node = &tree.nodes[n as usize];
                if leaf_prims[n as usize] > 0 {
                    scratch.clear();
                    gather_prims(&tree, n, &mut scratch);
                    let b = f.leaf_bounds(&scratch, node.aabb());
                    f.emit_leaf(out, &mut scratch, b, depth);
                } else if depth == REBUILD_DEPTH && height[n as usize] > MAX_DEPTH - REBUILD_DEPTH {
                    // Too tall: gather the subtree's primitives and rebuild it balanced.
                    let mut prims = Vec::new();
                    gather_prims(&tree, n, &mut prims);
                    prims.sort_unstable();
                    prims.dedup();
                    rebuilt += 1;
                    stack.push(Task::Balanced { prims, out, depth });
                } else {
                    let j = f.alloc_pair();
                    f.nodes[out].left_or_first = j as u32;
                    f.nodes[out].count = 0;
                    // Right first so the left subtree is laid out first (depth-first order).
                    stack.push(Task::Ob {
                        ob: node.first_index + 1,
                        out: j + 1,
                        depth: depth + 1,
                    });
                    stack.push(Task::Ob {
                        ob: node.first_index,
                        out: j,
                        depth: depth + 1,
                    });
                }
            }
            Task::Balanced {
                mut prims,
                out,
                depth,
            } => {
                if prims.len() <= FALLBACK_LEAF {
                    let b = f.bounds_of(&prims);
                    f.emit_leaf(out, &mut prims, b, depth);
                    continue;
                }
                // Object median along the largest centroid extent.
                let centroid = |p: u32| -> Vec3A {
                    let t = &ob_tris[p as usize];
                    (t.v0 + t.v1 + t.v2) * (1.0 / 3.0)
                };
                let mut cb = Bounds::EMPTY;
                for &p in &prims {
                    cb.grow(Vec3::from(centroid(p)));
                }
                let ext = cb.max - cb.min;
                let axis = if ext.x >= ext.y && ext.x >= ext.z {
                    0
                } else if ext.y >= ext.z {
                    1
                } else {
                    2
                };
                let mid = prims.len() / 2;
                prims.select_nth_unstable_by(mid, |&a, &b| {
                    centroid(a)[axis]
                        .total_cmp(&centroid(b)[axis])
                        .then(a.cmp(&b))
                });
                let right = prims.split_off(mid);
                let j = f.alloc_pair();
                f.nodes[out].left_or_first = j as u32;
                f.nodes[out].count = 0;
                stack.push(Task::Balanced {
                    prims: right,
                    out: j + 1,
                    depth: depth + 1,
                });
                stack.push(Task::Balanced {
                    prims,
                    out: j,
                    depth: depth + 1,
                });
            }
        }
    }
    (f, rebuilt)
}

/// Inner boxes = union of children. Children always have larger indices than their parent,
/// so one reverse sweep suffices. Index 1 is padding.
fn refit(nodes: &mut [Bvh2Node]) {
    for i in (0..nodes.len()).rev() {
        if i == 1 || nodes[i].is_leaf() {
            continue;
        }
        let c = nodes[i].left_or_first as usize;
        let (a, b) = (nodes[c], nodes[c + 1]);
        for k in 0..3 {
            nodes[i].min[k] = a.min[k].min(b.min[k]);
            nodes[i].max[k] = a.max[k].max(b.max[k]);
        }
    }
}

/// SAH cost with C_trav = 1, C_isect = 1, areas relative to the root box.
fn sah_cost(nodes: &[Bvh2Node]) -> f32 {
    let root_area = node_area(&nodes[0]);
    let inv = if root_area > 0.0 {
        1.0 / root_area as f64
    } else {
        0.0
    };
    let mut cost = 0.0f64;
    for (i, n) in nodes.iter().enumerate() {
        if i == 1 {
            continue;
        }
        let rel = if inv > 0.0 {
            node_area(n) as f64 * inv
        } else {
            1.0
        };
        cost += if n.is_leaf() {
            rel * n.count as f64
        } else {
            rel
        };
    }
    cost as f32
}

/// Build and flatten. Inputs must be validated (finite, in range) by the caller.
pub(crate) fn build_flat(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    config: BvhBuildParams,
) -> Flat {
    if triangles.is_empty() {
        // One never-hit degenerate triangle in a root leaf (see layout docs).
        let mut pairs = vec![NodePair::default()];
        pairs[0].0[0] = Bvh2Node {
            min: [0.0; 3],
            left_or_first: 0,
            max: [0.0; 3],
            count: 1,
        };
        return Flat {
            pairs,
            tris: vec![TriVerts::new([0.0; 3], [0.0; 3], [0.0; 3], u32::MAX)],
            prim_ids: vec![u32::MAX],
            nodes: 1,
            leaves: 1,
            max_depth: 0,
            sah_cost: 1.0,
            phases: Vec::new(),
            rebuilt_subtrees: 0,
        };
    }
    use rayon::prelude::*;
    let mut phases = Vec::new();
    let mut clock = Instant::now();
    let (ob_tris, aabbs): (Vec<Triangle>, Vec<Aabb>) = triangles
        .par_iter()
        .map(|t| {
            let tri = Triangle {
                v0: positions[t[0] as usize].into(),
                v1: positions[t[1] as usize].into(),
                v2: positions[t[2] as usize].into(),
            };
            (tri, tri.aabb())
        })
        .unzip();
    phases.push(("triangles", clock.elapsed().as_secs_f64() * 1e3));
    let (ob, fused_collapse) = obvhs_build(&ob_tris, &aabbs, config, &mut phases);
    drop(aabbs);
    clock = Instant::now();
    let (f, rebuilt) = flatten(&ob, &ob_tris, fused_collapse);
    let Flattener {
        mut nodes,
        tris,
        prim_ids,
        leaves,
        max_depth,
        ..
    } = f;
    refit(&mut nodes);
    let sah = sah_cost(&nodes);
    let node_count = nodes.len() - 1;
    debug_assert!(nodes.len() % 2 == 0);
    let pairs: Vec<NodePair> = nodes
        .chunks_exact(2)
        .map(|c| NodePair([c[0], c[1]]))
        .collect();
    phases.push(("flatten", clock.elapsed().as_secs_f64() * 1e3));
    Flat {
        pairs,
        tris,
        prim_ids,
        nodes: node_count,
        leaves,
        max_depth,
        sah_cost: sah,
        phases,
        rebuilt_subtrees: rebuilt,
    }
}
