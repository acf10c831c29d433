//! BVH2 construction: obvhs (PLOC + reinsertion + leaf collapse, optional spatial pre-splits)
//! builds the tree, then we flatten it into our layout ([`super::layout`]) with recomputed,
//! conservative boxes and a bounded depth.

use std::time::Instant;

use glam::{Vec3, Vec3A};
use obvhs::{
    aabb::Aabb,
    bvh2::{leaf_collapser::collapse, reinsertion::ReinsertionOptimizer, Bvh2 as ObBvh2},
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
    pub obvhs_ms: f64,
    pub rebuilt_subtrees: usize,
}

/// Run obvhs' builder (the body of `obvhs::bvh2::builder::build_bvh2_from_tris`, minus its
/// debug-only validation).
fn obvhs_build(tris: &[Triangle], config: BvhBuildParams) -> ObBvh2 {
    let mut bvh2 = if config.pre_split {
        let mut largest_half_area = 0.0f32;
        let mut avg_area = 0.0f32;
        let mut aabbs = tris
            .iter()
            .map(|tri| {
                let aabb = tri.aabb();
                let half_area = aabb.half_area();
                largest_half_area = half_area.max(largest_half_area);
                avg_area += half_area;
                aabb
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
            tris,
            (0..tris.len() as u32).collect::<Vec<_>>(),
            config.sort_precision,
            config.search_depth_threshold,
        )
    };
    bvh2.uses_spatial_splits = config.pre_split;
    let mut reinsertion = ReinsertionOptimizer::default();
    reinsertion.run(&mut bvh2, config.reinsertion_batch_ratio, None);
    collapse(
        &mut bvh2,
        config.max_prims_per_leaf.clamp(1, 255),
        config.collapse_traversal_cost,
    );
    reinsertion.run(
        &mut bvh2,
        config.reinsertion_batch_ratio * config.post_collapse_reinsertion_batch_ratio_multiplier,
        None,
    );
    bvh2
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

/// Subtree heights (edges to the deepest leaf) of every obvhs node reachable from the root.
fn heights(ob: &ObBvh2) -> Vec<u32> {
    let mut h = vec![0u32; ob.nodes.len()];
    // Iterative post-order: push (node, expanded).
    let mut stack: Vec<(u32, bool)> = vec![(0, false)];
    while let Some((n, expanded)) = stack.pop() {
        let node = &ob.nodes[n as usize];
        if node.is_leaf() {
            h[n as usize] = 0;
        } else if expanded {
            let c = node.first_index as usize;
            h[n as usize] = 1 + h[c].max(h[c + 1]);
        } else {
            stack.push((n, true));
            stack.push((node.first_index, false));
            stack.push((node.first_index + 1, false));
        }
    }
    h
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
fn flatten<'a>(ob: &ObBvh2, ob_tris: &'a [Triangle]) -> (Flattener<'a>, usize) {
    let mut f = Flattener {
        ob_tris,
        nodes: Vec::with_capacity(ob.nodes.len() + 2),
        tris: Vec::with_capacity(ob.primitive_indices.len()),
        prim_ids: Vec::with_capacity(ob.primitive_indices.len()),
        uses_splits: ob.uses_spatial_splits,
        leaves: 0,
        max_depth: 0,
    };
    f.alloc_pair(); // root + padding
    let h = heights(ob);
    let mut rebuilt = 0usize;
    let mut stack = vec![Task::Ob {
        ob: 0,
        out: 0,
        depth: 0,
    }];
    while let Some(task) = stack.pop() {
        match task {
            Task::Ob { ob: n, out, depth } => {
                let node = &ob.nodes[n as usize];
                if node.is_leaf() {
                    let first = node.first_index as usize;
                    let mut prims =
                        ob.primitive_indices[first..first + node.prim_count as usize].to_vec();
                    let b = f.leaf_bounds(&prims, node.aabb());
                    f.emit_leaf(out, &mut prims, b, depth);
                } else if depth == REBUILD_DEPTH && h[n as usize] > MAX_DEPTH - REBUILD_DEPTH {
                    // Too tall: gather the subtree's primitives and rebuild it balanced.
                    let mut prims = Vec::new();
                    let mut s = vec![n];
                    while let Some(m) = s.pop() {
                        let mn = &ob.nodes[m as usize];
                        if mn.is_leaf() {
                            let first = mn.first_index as usize;
                            prims.extend_from_slice(
                                &ob.primitive_indices[first..first + mn.prim_count as usize],
                            );
                        } else {
                            s.push(mn.first_index);
                            s.push(mn.first_index + 1);
                        }
                    }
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
            obvhs_ms: 0.0,
            rebuilt_subtrees: 0,
        };
    }
    use rayon::prelude::*;
    let ob_tris: Vec<Triangle> = triangles
        .par_iter()
        .map(|t| Triangle {
            v0: positions[t[0] as usize].into(),
            v1: positions[t[1] as usize].into(),
            v2: positions[t[2] as usize].into(),
        })
        .collect();
    let t0 = Instant::now();
    let ob = obvhs_build(&ob_tris, config);
    let obvhs_ms = t0.elapsed().as_secs_f64() * 1e3;

    let (f, rebuilt) = flatten(&ob, &ob_tris);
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
    Flat {
        pairs,
        tris,
        prim_ids,
        nodes: node_count,
        leaves,
        max_depth,
        sah_cost: sah,
        obvhs_ms,
        rebuilt_subtrees: rebuilt,
    }
}
