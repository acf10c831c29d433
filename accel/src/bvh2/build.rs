//! BVH2 construction: obvhs (PLOC + reinsertion + leaf collapse, optional spatial pre-splits)
//! builds the tree, then we flatten it into our layout ([`super::layout`]) with recomputed,
//! conservative boxes and a bounded depth. [`build_flat`] hands obvhs all triangles at once;
//! [`build_flat_chunked`] hands it Morton chunks and the top over them, so that every phase
//! but the top's build runs on all threads (obvhs' PLOC merge pass and reinsertion are partly
//! serial within one tree).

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
    cubic: bool,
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
    } else if cubic {
        ploc_cubic(aabbs, &config)
    } else {
        PlocBuilder::with_capacity(aabbs.len()).build(
            config.ploc_search_distance,
            aabbs,
            (0..aabbs.len() as u32).collect::<Vec<_>>(),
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

/// obvhs' PLOC over `aabbs` (no splits) with its Morton codes taken in the cube around their
/// bounds. obvhs' own `build` scales each axis to its extent, so on a flat set (a chunk of a
/// field of objects on a ground) the short axis weighs as much as the long ones and the
/// Morton order, which PLOC's neighbour search follows, strings far-apart triangles together.
fn ploc_cubic(aabbs: &[Aabb], config: &BvhBuildParams) -> ObBvh2 {
    use obvhs::ploc::PlocSearchDistance as D;
    let n = aabbs.len();
    let mut bvh = ObBvh2::zeroed(n);
    bvh.reset_for_reuse(n, Some((0..n as u32).collect()));
    let mut b = PlocBuilder::with_capacity(n);
    let mut total = Aabb::empty();
    b.current_nodes.clear();
    b.current_nodes
        .extend(aabbs.iter().enumerate().map(|(i, a)| {
            total = total.union(a);
            ObNode::new(*a, 1, i as u32)
        }));
    let half = (total.max - total.min).max_element() * 0.5;
    let half = if half > 0.0 && half.is_finite() {
        half
    } else {
        1.0
    };
    let c = total.center();
    let cube = Aabb {
        min: c - Vec3A::splat(half),
        max: c + Vec3A::splat(half),
    };
    let (sp, sdt) = (config.sort_precision, config.search_depth_threshold);
    match config.ploc_search_distance {
        D::Minimum => b.build_ploc_from_leaves::<1, false>(&mut bvh, cube, sp, sdt),
        D::VeryLow => b.build_ploc_from_leaves::<2, false>(&mut bvh, cube, sp, sdt),
        D::Low => b.build_ploc_from_leaves::<6, false>(&mut bvh, cube, sp, sdt),
        D::Medium => b.build_ploc_from_leaves::<14, false>(&mut bvh, cube, sp, sdt),
        D::High => b.build_ploc_from_leaves::<24, false>(&mut bvh, cube, sp, sdt),
        D::VeryHigh => b.build_ploc_from_leaves::<32, false>(&mut bvh, cube, sp, sdt),
    }
    bvh
}

/// The obvhs tree's nodes under the given roots (the roots first, in order) laid out in the
/// flattening's own order (a node's child
/// pair is placed when the node is visited, the left subtree first): every later pass then
/// reads memory front to back instead of chasing the reinsertion-scrambled obvhs indices, and
/// children always follow their parent.
struct DfsTree<'a> {
    nodes: Vec<ObNode>,
    prims: &'a [u32],
    uses_splits: bool,
}

fn dfs_tree<'a>(ob: &'a ObBvh2, roots: &[u32]) -> DfsTree<'a> {
    let mut nodes: Vec<ObNode> = Vec::with_capacity(ob.nodes.len());
    nodes.extend(roots.iter().map(|&r| ob.nodes[r as usize]));
    let mut stack: Vec<(u32, usize)> = Vec::with_capacity(256);
    stack.extend(roots.iter().enumerate().rev().map(|(i, &r)| (r, i)));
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

/// Appends the primitive indices under node `n` of `tree`, left subtree first (`s`: a
/// scratch stack).
fn gather_prims(tree: &DfsTree<'_>, n: u32, out: &mut Vec<u32>, s: &mut Vec<u32>) {
    s.clear();
    s.push(n);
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
    /// Flatten obvhs node `ob` into output node `out`; a subtree at depth `rebuild_at` too
    /// tall for [`MAX_DEPTH`] is rebuilt balanced.
    Ob {
        ob: u32,
        out: usize,
        depth: u32,
        rebuild_at: u32,
    },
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

/// Flatten the subtrees of an obvhs BVH2 under `roots` (obvhs node, depth of its root in the
/// final tree) into our layout: output node `i` is root `i` (the first `roots.len()` nodes,
/// rounded up to even, hold the roots), the other nodes follow in sibling pairs.
fn flatten<'a>(
    ob: &ObBvh2,
    ob_tris: &'a [Triangle],
    collapse: Option<LeafCollapse>,
    roots: &[(u32, u32)],
) -> (Flattener<'a>, usize) {
    let root_ids: Vec<u32> = roots.iter().map(|r| r.0).collect();
    let tree = dfs_tree(ob, &root_ids);
    let mut f = Flattener {
        ob_tris,
        nodes: Vec::with_capacity(tree.nodes.len() + 2),
        tris: Vec::with_capacity(tree.prims.len()),
        prim_ids: Vec::with_capacity(tree.prims.len()),
        uses_splits: tree.uses_splits,
        leaves: 0,
        max_depth: 0,
    };
    for _ in 0..roots.len().div_ceil(2) {
        f.alloc_pair(); // the roots (+ padding)
    }
    let Shape { height, leaf_prims } = shape(&tree, collapse);
    let mut rebuilt = 0usize;
    let mut scratch: Vec<u32> = Vec::with_capacity(256);
    let mut gather_stack: Vec<u32> = Vec::with_capacity(64);
    let mut stack: Vec<Task> = (0..roots.len())
        .rev()
        .map(|i| Task::Ob {
            ob: i as u32,
            out: i,
            depth: roots[i].1,
            rebuild_at: REBUILD_DEPTH.max(roots[i].1),
        })
        .collect();
    while let Some(task) = stack.pop() {
        match task {
            Task::Ob {
                ob: n,
                out,
                depth,
                rebuild_at,
            } => {
                let node = &tree.nodes[n as usize];
                if leaf_prims[n as usize] > 0 {
                    scratch.clear();
                    gather_prims(&tree, n, &mut scratch, &mut gather_stack);
                    let b = f.leaf_bounds(&scratch, node.aabb());
                    f.emit_leaf(out, &mut scratch, b, depth);
                } else if depth == rebuild_at && height[n as usize] > MAX_DEPTH - depth {
                    // Too tall: gather the subtree's primitives and rebuild it balanced.
                    let mut prims = Vec::new();
                    gather_prims(&tree, n, &mut prims, &mut gather_stack);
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
                        rebuild_at,
                    });
                    stack.push(Task::Ob {
                        ob: node.first_index,
                        out: j,
                        depth: depth + 1,
                        rebuild_at,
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
    refit_nodes(nodes, true);
}

/// [`refit`], skipping node 1 where it is padding.
fn refit_nodes(nodes: &mut [Bvh2Node], padding_at_1: bool) {
    for i in (0..nodes.len()).rev() {
        if (padding_at_1 && i == 1) || nodes[i].is_leaf() {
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
    let inv = inverse_root_area(nodes);
    let mut cost = 0.0f64;
    for (i, n) in nodes.iter().enumerate() {
        if i != 1 {
            cost += sah_term(n, inv);
        }
    }
    cost as f32
}

/// 1 / the root's area; 0 for a root of zero (or overflowing) area, whose ratios are all 1.
fn inverse_root_area(nodes: &[Bvh2Node]) -> f64 {
    let root_area = node_area(&nodes[0]);
    if root_area > 0.0 {
        1.0 / root_area as f64
    } else {
        0.0
    }
}

/// One node's part of the SAH cost: its area relative to the root's (`inv`), times its
/// triangle count for a leaf.
fn sah_term(n: &Bvh2Node, inv: f64) -> f64 {
    let rel = if inv > 0.0 {
        node_area(n) as f64 * inv
    } else {
        1.0
    };
    if n.is_leaf() {
        rel * n.count as f64
    } else {
        rel
    }
}

/// The triangles as obvhs takes them, and their boxes (in parallel).
fn obvhs_triangles(positions: &[Vec3], triangles: &[[u32; 3]]) -> (Vec<Triangle>, Vec<Aabb>) {
    use rayon::prelude::*;
    triangles
        .par_iter()
        .map(|t| {
            let tri = Triangle {
                v0: positions[t[0] as usize].into(),
                v1: positions[t[1] as usize].into(),
                v2: positions[t[2] as usize].into(),
            };
            (tri, tri.aabb())
        })
        .unzip()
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
    let mut phases = Vec::new();
    let mut clock = Instant::now();
    let (ob_tris, aabbs) = obvhs_triangles(positions, triangles);
    phases.push(("triangles", clock.elapsed().as_secs_f64() * 1e3));
    let (ob, fused_collapse) = obvhs_build(&ob_tris, &aabbs, config, false, &mut phases);
    drop(aabbs);
    clock = Instant::now();
    let (f, rebuilt) = flatten(&ob, &ob_tris, fused_collapse, &[(0, 0)]);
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

/// 63-bit Morton code of `p` in the box `lo + [0, 1]·1/inv_ext` (21 bits per axis).
fn morton63(p: Vec3A, lo: Vec3A, inv_ext: Vec3A) -> u64 {
    fn spread(x: u64) -> u64 {
        let mut x = x & 0x1f_ffff;
        x = (x | x << 32) & 0x001f_0000_0000_ffff;
        x = (x | x << 16) & 0x001f_0000_ff00_00ff;
        x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
        x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
        x = (x | x << 2) & 0x1249_2492_4924_9249;
        x
    }
    let q = ((p - lo) * inv_ext).clamp(Vec3A::ZERO, Vec3A::ONE) * 2_097_151.0;
    spread(q.x as u64) << 2 | spread(q.y as u64) << 1 | spread(q.z as u64)
}

/// Cuts `keys` (sorted, distinct) into ranges of at most `max` keys, in order: a range is
/// split at the highest bit in which its first and last keys differ.
fn chunk_ranges(keys: &[u64], max: usize) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut stack: Vec<std::ops::Range<usize>> = Vec::with_capacity(64);
    stack.push(0..keys.len());
    while let Some(r) = stack.pop() {
        if r.len() <= max {
            out.push(r);
            continue;
        }
        let bit = 63 - (keys[r.start] ^ keys[r.end - 1]).leading_zeros();
        let split = r.start + keys[r.clone()].partition_point(|k| (k >> bit) & 1 == 0);
        // Left last, so it is cut first and the ranges come out in order.
        stack.push(split..r.end);
        stack.push(r.start..split);
    }
    out
}

/// Depth in a chunk's obvhs tree of the subtrees ("pieces") that the top is built over: the
/// chunk's root is dropped, so a large triangle merged last in its chunk (a ground quad) is a
/// piece of its own, placed among all the chunks' halves rather than stretching its chunk's
/// root. (Depth 1 against 0, 3, 6 and 10 on `stress:big`'s shape at 2 M triangles: SAH 30.1
/// against 30.5, 30.9, 31.0 and 32.1; on the noisy sphere at 4 M about equal.)
const PIECE_DEPTH: u32 = 1;

/// The largest reinsertion batch of the chunked build's top (obvhs' first batch; the
/// later ones shrink).
const TOP_REINSERTION: usize = 2048;

/// The top of a chunked tree: its inner nodes (root at 0, padding at 1, children after their
/// parent; the pieces' slots left empty) and where each piece's root goes, with its depth.
struct Top {
    nodes: Vec<Bvh2Node>,
    slots: Vec<(usize, u32)>,
}

fn top_from_obvhs(ob: &ObBvh2, pieces: usize) -> Top {
    let mut nodes = vec![Bvh2Node::default(); 2];
    let mut slots = vec![(0usize, 0u32); pieces];
    let mut stack = vec![(0u32, 0usize, 0u32)];
    while let Some((n, out, depth)) = stack.pop() {
        let node = &ob.nodes[n as usize];
        if node.is_leaf() {
            // One piece per leaf: the top tree is never collapsed.
            slots[ob.primitive_indices[node.first_index as usize] as usize] = (out, depth);
            continue;
        }
        let j = nodes.len();
        nodes.extend([Bvh2Node::default(); 2]);
        nodes[out].left_or_first = j as u32;
        stack.push((node.first_index + 1, j + 1, depth + 1));
        stack.push((node.first_index, j, depth + 1));
    }
    Top { nodes, slots }
}

/// A balanced top over the pieces in order, for the rare obvhs top too deep for the pieces
/// to fit [`MAX_DEPTH`] below it.
fn top_balanced(pieces: usize) -> Top {
    let mut nodes = vec![Bvh2Node::default(); 2];
    let mut slots = vec![(0usize, 0u32); pieces];
    let mut stack = vec![(0..pieces, 0usize, 0u32)];
    while let Some((r, out, depth)) = stack.pop() {
        if r.len() == 1 {
            slots[r.start] = (out, depth);
            continue;
        }
        let mid = r.start + r.len() / 2;
        let j = nodes.len();
        nodes.extend([Bvh2Node::default(); 2]);
        nodes[out].left_or_first = j as u32;
        stack.push((mid..r.end, j + 1, depth + 1));
        stack.push((r.start..mid, j, depth + 1));
    }
    Top { nodes, slots }
}

/// A chunk's obvhs tree (primitive indices already the original triangle indices) and its
/// pieces: the nodes at [`PIECE_DEPTH`] and the leaves above it, left to right.
struct ChunkTree {
    ob: ObBvh2,
    collapse: Option<LeafCollapse>,
    pieces: Vec<u32>,
}

fn pieces_of(ob: &ObBvh2) -> Vec<u32> {
    let mut pieces = Vec::new();
    let mut stack = vec![(0u32, 0u32)];
    while let Some((n, depth)) = stack.pop() {
        let node = &ob.nodes[n as usize];
        if node.is_leaf() || depth == PIECE_DEPTH {
            pieces.push(n);
        } else {
            stack.push((node.first_index + 1, depth + 1));
            stack.push((node.first_index, depth + 1));
        }
    }
    pieces
}

/// SAH cost of a finished node array (see [`sah_cost`]), summed in fixed blocks so that the
/// figure does not depend on the thread count.
fn sah_cost_par(nodes: &[Bvh2Node]) -> f32 {
    use rayon::prelude::*;
    let inv = inverse_root_area(nodes);
    let block: Vec<f64> = nodes
        .par_chunks(1 << 16)
        .enumerate()
        .map(|(b, ns)| {
            ns.iter()
                .enumerate()
                .filter(|&(i, _)| b != 0 || i != 1)
                .fold(0.0f64, |cost, (_, n)| cost + sah_term(n, inv))
        })
        .collect();
    block.iter().sum::<f64>() as f32
}

/// Bits that hold any index below `n`.
fn index_bits(n: usize) -> u32 {
    (u64::BITS - (n as u64).leading_zeros()).max(1)
}

/// One sorted u64 per box: the Morton code of its centre (in the cube around the centres,
/// see [`ploc_cubic`]), its leading bits above the box's index ([`index_bits`]). The chunks
/// need only this coarse order: obvhs sorts each chunk again by its own codes.
fn morton_keys(aabbs: &[Aabb]) -> Vec<u64> {
    use rayon::prelude::*;
    let centres = aabbs
        .par_chunks(1 << 14)
        .map(|c| {
            let mut b = Aabb::empty();
            for a in c {
                b.extend(a.center());
            }
            b
        })
        .reduce(Aabb::empty, |a, b| a.union(&b));
    let ext = (centres.max - centres.min).max_element();
    let inv_ext = Vec3A::splat(if ext > 0.0 { 1.0 / ext } else { 0.0 });
    let idx_bits = index_bits(aabbs.len());
    let mut keys: Vec<u64> = aabbs
        .par_iter()
        .enumerate()
        .map(|(i, a)| {
            let code = morton63(a.center(), centres.min, inv_ext) >> (idx_bits - 1);
            code << idx_bits | i as u64
        })
        .collect();
    keys.par_sort_unstable();
    keys
}

/// Chunked build: Morton-sort the triangles and cut them into Morton-cell chunks of at most
/// `max_chunk` (one chunk, obvhs' own tree, for at most `2·max_chunk`); build each chunk with
/// obvhs (PLOC, reinsertion) in parallel; build the top with obvhs over all the chunks' pieces
/// (their subtrees at [`PIECE_DEPTH`]), reinsertion batches of up to [`TOP_REINSERTION`] of
/// its nodes; flatten each chunk's pieces (leaf collapse, depth bound, refit) in parallel and
/// copy them into place. Only the top's build, over one box per piece (two per chunk), is not
/// spread over the threads. Obvhs' Morton codes are taken in cubes ([`ploc_cubic`]). Not for
/// spatial splits (`config.pre_split` is ignored).
pub(crate) fn build_flat_chunked(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    config: BvhBuildParams,
    max_chunk: usize,
) -> Flat {
    use rayon::prelude::*;
    if triangles.is_empty() {
        return build_flat(positions, triangles, config);
    }
    let max_chunk = max_chunk.max(1);
    let config = BvhBuildParams {
        pre_split: false,
        ..config
    };
    let mut phases = Vec::new();
    let mut clock = Instant::now();
    let mut lap = |name: &'static str, phases: &mut Vec<(&'static str, f64)>| {
        phases.push((name, clock.elapsed().as_secs_f64() * 1e3));
        clock = Instant::now();
    };
    let (ob_tris, aabbs) = obvhs_triangles(positions, triangles);
    lap("triangles", &mut phases);
    let chunks: Vec<ChunkTree> = if triangles.len() <= 2 * max_chunk {
        // One chunk: obvhs over the triangles in their own order, one piece (its root).
        let (ob, collapse) = obvhs_build(&[], &aabbs, config, false, &mut Vec::new());
        vec![ChunkTree {
            ob,
            collapse,
            pieces: vec![0],
        }]
    } else {
        let keys = morton_keys(&aabbs);
        let idx_mask = (1u64 << index_bits(aabbs.len())) - 1;
        let ranges = chunk_ranges(&keys, max_chunk);
        lap("sort", &mut phases);
        ranges
            .par_iter()
            .map(|r| {
                let keys = &keys[r.clone()];
                let chunk_aabbs: Vec<Aabb> = keys
                    .iter()
                    .map(|k| aabbs[(k & idx_mask) as usize])
                    .collect();
                let (mut ob, collapse) =
                    obvhs_build(&[], &chunk_aabbs, config, true, &mut Vec::new());
                for p in ob.primitive_indices.iter_mut() {
                    *p = (keys[*p as usize] & idx_mask) as u32;
                }
                let pieces = pieces_of(&ob);
                ChunkTree {
                    ob,
                    collapse,
                    pieces,
                }
            })
            .collect()
    };
    drop(aabbs);
    lap("chunks", &mut phases);
    let piece_boxes: Vec<Aabb> = chunks
        .iter()
        .flat_map(|c| c.pieces.iter().map(|&n| *c.ob.nodes[n as usize].aabb()))
        .collect();
    let top = if piece_boxes.len() == 1 {
        Top {
            nodes: vec![Bvh2Node::default(); 2],
            slots: vec![(0, 0)],
        }
    } else {
        // Reinsertion batches of up to TOP_REINSERTION nodes: all of a small top's (it
        // decides most of the SAH cost), a bounded share of a big one's (each candidate's
        // search may visit the whole top).
        let top_nodes = 2 * piece_boxes.len() - 1;
        let (top_ob, _) = obvhs_build(
            &[],
            &piece_boxes,
            BvhBuildParams {
                max_prims_per_leaf: 1,
                reinsertion_batch_ratio: (TOP_REINSERTION as f32 / top_nodes as f32).min(1.0),
                post_collapse_reinsertion_batch_ratio_multiplier: 0.0,
                ..config
            },
            true,
            &mut Vec::new(),
        );
        let top = top_from_obvhs(&top_ob, piece_boxes.len());
        // Deeper than this, a piece (at most `max_chunk` triangles, a balanced rebuild of
        // fewer than log2(max_chunk) levels) might not fit MAX_DEPTH: then a balanced top.
        let top_max_depth = MAX_DEPTH - (usize::BITS - (max_chunk - 1).leading_zeros()).max(1);
        if top.slots.iter().any(|s| s.1 > top_max_depth) {
            top_balanced(piece_boxes.len())
        } else {
            top
        }
    };
    lap("top", &mut phases);
    let mut first_piece = Vec::with_capacity(chunks.len());
    let mut np = 0usize;
    for c in &chunks {
        first_piece.push(np);
        np += c.pieces.len();
    }
    let flats: Vec<(Flattener<'_>, usize)> = chunks
        .into_par_iter()
        .enumerate()
        .map(|(ci, c)| {
            let roots: Vec<(u32, u32)> = c
                .pieces
                .iter()
                .enumerate()
                .map(|(i, &n)| (n, top.slots[first_piece[ci] + i].1))
                .collect();
            let (mut f, rebuilt) = flatten(&c.ob, &ob_tris, c.collapse, &roots);
            drop(c);
            // Node 1 is a piece's root here where the chunk has two pieces or more.
            refit_nodes(&mut f.nodes, roots.len() < 2);
            (f, rebuilt)
        })
        .collect();
    lap("flatten", &mut phases);
    // Chunk c's pairs (all its nodes but its pieces' roots) follow the top's nodes and the
    // chunks before it; its triangles follow theirs; its pieces' roots go to their slots.
    let top_len = top.nodes.len();
    let root_block = |pieces: usize| pieces.div_ceil(2) * 2;
    let pieces_in: Vec<usize> = (0..flats.len())
        .map(|c| first_piece.get(c + 1).copied().unwrap_or(np) - first_piece[c])
        .collect();
    let mut node_base = Vec::with_capacity(flats.len());
    let mut tri_base = Vec::with_capacity(flats.len());
    let (mut nb, mut tb) = (top_len, 0usize);
    for (c, (f, _)) in flats.iter().enumerate() {
        node_base.push(nb);
        tri_base.push(tb);
        nb += f.nodes.len() - root_block(pieces_in[c]);
        tb += f.tris.len();
    }
    let (node_total, tri_total) = (nb, tb);
    debug_assert!(node_total.is_multiple_of(2));
    let mut pairs: Vec<NodePair> = bytemuck::zeroed_vec(node_total / 2);
    let mut tris: Vec<TriVerts> = bytemuck::zeroed_vec(tri_total);
    let mut prim_ids: Vec<u32> = bytemuck::zeroed_vec(tri_total);
    let nodes: &mut [Bvh2Node] = bytemuck::cast_slice_mut(&mut pairs);
    let (top_out, mut rest) = nodes.split_at_mut(top_len);
    top_out.copy_from_slice(&top.nodes);
    let mut tris_rest: &mut [TriVerts] = &mut tris;
    let mut ids_rest: &mut [u32] = &mut prim_ids;
    let mut parts = Vec::with_capacity(flats.len());
    for (c, (f, _)) in flats.iter().enumerate() {
        let (n, r) = rest.split_at_mut(f.nodes.len() - root_block(pieces_in[c]));
        rest = r;
        let (t, tr) = tris_rest.split_at_mut(f.tris.len());
        tris_rest = tr;
        let (i, ir) = ids_rest.split_at_mut(f.tris.len());
        ids_rest = ir;
        parts.push((n, t, i));
    }
    let reloc = |n: &Bvh2Node, root_block: usize, node_base: usize, tri_base: usize| {
        let mut m = *n;
        if m.is_leaf() {
            m.left_or_first += tri_base as u32;
        } else {
            m.left_or_first = (m.left_or_first as usize - root_block + node_base) as u32;
        }
        m
    };
    let roots: Vec<Vec<Bvh2Node>> = flats
        .par_iter()
        .zip(parts.into_par_iter())
        .enumerate()
        .map(|(c, ((f, _), (n, t, i)))| {
            let rb = root_block(pieces_in[c]);
            for (o, s) in n.iter_mut().zip(&f.nodes[rb..]) {
                *o = reloc(s, rb, node_base[c], tri_base[c]);
            }
            t.copy_from_slice(&f.tris);
            i.copy_from_slice(&f.prim_ids);
            f.nodes[..pieces_in[c]]
                .iter()
                .map(|r| reloc(r, rb, node_base[c], tri_base[c]))
                .collect()
        })
        .collect();
    let mut is_slot = vec![false; top_len];
    for (root, &(slot, _)) in roots.iter().flatten().zip(&top.slots) {
        nodes[slot] = *root;
        is_slot[slot] = true;
    }
    // The top's inner nodes from the pieces' roots up (children follow their parent).
    for i in (0..top_len).rev() {
        if i == 1 || is_slot[i] {
            continue;
        }
        let c = nodes[i].left_or_first as usize;
        let (a, b) = (nodes[c], nodes[c + 1]);
        for k in 0..3 {
            nodes[i].min[k] = a.min[k].min(b.min[k]);
            nodes[i].max[k] = a.max[k].max(b.max[k]);
        }
    }
    let sah = sah_cost_par(nodes);
    let leaves = flats.iter().map(|(f, _)| f.leaves).sum();
    let max_depth = flats.iter().map(|(f, _)| f.max_depth).max().unwrap_or(0);
    let rebuilt = flats.iter().map(|(_, r)| r).sum();
    drop(flats);
    lap("assemble", &mut phases);
    Flat {
        pairs,
        tris,
        prim_ids,
        nodes: node_total - 1,
        leaves,
        max_depth,
        sah_cost: sah,
        phases,
        rebuilt_subtrees: rebuilt,
    }
}
