//! CPU traversal of the kd-tree: ordered front-to-back descent with a stack (Havran's
//! recursive algorithm, pbrt's stack form), closest and any hit.
//!
//! # Cell intervals, conservatively
//! The root interval is the slab test of the BVH ([`crate::bvh2::traverse`]): NaN-safe
//! min/max, box dilated by `δ = box_dilation(ray)`, far ends scaled by `1 + 4ε`. At an inner
//! node splitting axis `k` at `s`, the below child is the half-space `x_k <= s + δ` and the
//! above child `x_k >= s - δ`; their parameter bounds are `tb = (s + δ - o_k)/d_k` and
//! `ta = (s - δ - o_k)/d_k` (computed as `(s - (o_k - δ))·inv` and `(s - (o_k + δ))·inv`,
//! exactly the BVH's shifted origins). The child the ray enters first (below for `d_k > 0`,
//! above otherwise, `-0` counting as `+0`) gets `[tnear, min(its bound·(1+4ε), tfar)]`, the
//! other `[max(its bound, tnear), tfar]`; a child is visited iff its interval is non-empty.
//! A zero `d_k` gives `±inf` (origin clearly on one side: only that child) or `NaN` (origin
//! exactly on a dilated plane: the NaN drops out of the min/max, both children). Dilated
//! cells overlap by `2δ`, which is what makes the traversal agree with brute force: a
//! reported hit point lies within rounding (far below `δ`) of a point of its triangle, and
//! that point lies in a closed leaf cell referencing the triangle.
//!
//! # Early termination, correctly
//! Triangles are tested over the whole ray range `[tmin, t_best]`, not clipped to the leaf's
//! interval: a triangle that straddles cells may report a hit beyond the current cell. That
//! hit is kept as the best so far but does NOT end the traversal: a later cell may hold a
//! nearer (or equally near, smaller-index) hit. Instead every deferred cell is skipped when
//! its entry distance exceeds `t_best`, which is exact pruning (no triangle in it can be
//! nearer), and the traversal ends when the stack is empty.

use std::cmp::Ordering;

use glam::Vec3;

use crate::bvh2::traverse::{box_dilation, SLAB_TFAR_SCALE};
use crate::bvh2::TriVerts;
use crate::ray::{Hit, Ray, TraversalCounters};
use crate::triangle::{intersect_tri_core, RayPrecomp};

use super::clip::Aabb;
use super::layout::KdNode;
use super::KD_MAX_DEPTH;

/// The arrays a traversal needs.
pub(crate) struct View<'a> {
    pub nodes: &'a [KdNode],
    pub leaf_tris: &'a [TriVerts],
    /// Input triangle count (0: nothing can be hit).
    pub triangles: usize,
    pub bounds: Aabb,
    pub scene_abs_max: f32,
}

/// SSE semantics: `a < b ? a : b` (a NaN operand yields the second one).
#[inline(always)]
fn mn(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// SSE semantics: `a > b ? a : b` (a NaN operand yields the second one).
#[inline(always)]
fn mx(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

pub(crate) fn traverse<const ANY: bool, const COUNT: bool>(
    v: &View,
    ray: &Ray,
    c: &mut TraversalCounters,
) -> Hit {
    let mut best = Hit::miss();
    let pre = RayPrecomp::new(ray);
    if !pre.is_valid() || v.triangles == 0 {
        return best;
    }
    let d = (ray.dir + Vec3::ZERO).to_array();
    let inv = [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]];
    let delta = box_dilation(ray, v.scene_abs_max).x;
    let o = ray.origin.to_array();
    // Origins shifted for the min planes (`lo`) and the max planes (`hi`), as in the BVH.
    let lo = [o[0] + delta, o[1] + delta, o[2] + delta];
    let hi = [o[0] - delta, o[1] - delta, o[2] - delta];

    let mut tmax = ray.tmax;
    let (mut tn, mut tf) = (ray.tmin, tmax);
    for k in 0..3 {
        let t0 = (v.bounds.min[k] - lo[k]) * inv[k];
        let t1 = (v.bounds.max[k] - hi[k]) * inv[k];
        tn = tn.max(mx(mn(t1, t0), ray.tmin));
        tf = tf.min(mn(mx(t0, t1) * SLAB_TFAR_SCALE, tmax));
    }
    // Missed, or a NaN bound: nothing to walk.
    if tn.partial_cmp(&tf).is_none_or(Ordering::is_gt) {
        return best;
    }

    let mut stack = [(0u32, 0f32, 0f32); KD_MAX_DEPTH as usize + 1];
    let mut sp = 0usize;
    let mut node = 0u32;
    loop {
        if COUNT {
            c.node_visits += 1;
        }
        let n = v.nodes[node as usize];
        if !n.is_leaf() {
            let k = n.axis();
            let s = n.split();
            let tb = (s - hi[k]) * inv[k];
            let ta = (s - lo[k]) * inv[k];
            let (first, second, first_bound, second_bound) = if inv[k] > 0.0 {
                (node + 1, n.above(), tb, ta)
            } else {
                (n.above(), node + 1, ta, tb)
            };
            let first_far = mn(first_bound * SLAB_TFAR_SCALE, tf);
            let second_near = mx(second_bound, tn);
            let first_ok = tn <= first_far;
            let second_ok = second_near <= tf && second_near <= tmax;
            if first_ok {
                if second_ok {
                    stack[sp] = (second, second_near, tf);
                    sp += 1;
                }
                node = first;
                tf = first_far;
                continue;
            }
            if second_ok {
                node = second;
                tn = second_near;
                continue;
            }
        } else {
            let first = n.first() as usize;
            let tris = &v.leaf_tris[first..first + n.count() as usize];
            if COUNT {
                c.triangle_tests += tris.len() as u64;
            }
            for t in tris {
                if let Some((th, u, w)) =
                    intersect_tri_core(&pre, &t.v0, &t.v1, &t.v2, ray.tmin, tmax)
                {
                    let prim = t.prim();
                    if ANY {
                        return Hit {
                            t: th,
                            prim,
                            u,
                            v: w,
                        };
                    }
                    if Hit::is_better(th, prim, best.t, best.prim) {
                        best = Hit {
                            t: th,
                            prim,
                            u,
                            v: w,
                        };
                        tmax = th;
                    }
                }
            }
        }
        // Next deferred cell that can still hold a hit no farther than the best.
        loop {
            if sp == 0 {
                return best;
            }
            sp -= 1;
            let (nd, a, b) = stack[sp];
            if a <= tmax {
                (node, tn, tf) = (nd, a, b);
                break;
            }
        }
    }
}
