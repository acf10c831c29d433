//! A light BVH for importance-based light selection, after pbrt-v4's `BVHLightSampler`
//! (Conty & Kulla 2018): each node bounds its lights by a box, their power φ and an emission
//! cone (axis w, spread θo, falloff θe); a light sample descends from the root choosing a
//! child with probability proportional to its importance at the shading point, so near
//! lights that face the point are picked more often than far or turned-away ones.
//!
//! * Split: pbrt's surface-area-orientation heuristic (SAOH), 12 buckets per axis, one light
//!   per leaf. Where the SAOH has nothing to go by (every candidate costs 0: lights on a
//!   line or at one point) or would make the tree deeper than [`MAX_DEPTH`], the split is
//!   the median along the widest centroid axis.
//! * Importance is pbrt's `LightBounds::Importance(p, n)`: with the receiver's normal `n`
//!   it is multiplied by the bound cos(max(0, θi − θb)) on the cosine at the receiver (θi
//!   between `n` and the direction to the node's centre, θb the half-angle of its bounding
//!   sphere seen from `p`); `n = 0` (a camera ray's origin) leaves that term out. The MIS
//!   weight in shade recomputes the pmf at the previous vertex from the path's
//!   `prev_normal` (octahedral, frame.rs `pack_normal`), so selection uses that quantised
//!   normal too (`selection_normal`). Three deviations: the distance is clamped below by the
//!   bounding sphere's radius squared (pbrt clamps by half the diagonal's length, not
//!   squared), the zero test keeps [`ZERO_MARGIN`] of slack, and both cosine factors are
//!   floored at [`ZERO_MARGIN`], so that rounding (or the quantised normal) never declares
//!   a light that can reach the point unreachable (that would bias the estimate).
//! * Each light's root-to-leaf child choices are kept as a bit trail (bit i: level i took
//!   the second child), so [`LightBvh::pmf`] recomputes the selection probability of a
//!   light hit by BSDF sampling without a search; the depth limit keeps it in a `u32`.
//!
//! Records: light k is record k (its leaf), interior nodes follow from record n; the GPU
//! table (kernels/src/gpu/upload.rs) stores them in this order, with the directional lights
//! (which the tree does not hold) between the leaves and the interior nodes, and
//! lights.wgsl walks them with the same arithmetic.

use glam::Vec3;

/// Deepest leaf (interior nodes above it): the bit trail is a `u32`.
pub const MAX_DEPTH: u32 = 32;

/// Slack of the zero-importance test, in cos θ': a node is reported unreachable only when
/// its bound is clearly beyond the falloff angle.
pub const ZERO_MARGIN: f32 = 1e-5;

/// Importances are clamped to this, so that the sum of two stays finite (a shading point
/// at a point light).
pub const IMPORTANCE_MAX: f32 = 1e30;

/// The largest f32 below 1: a rescaled sample stays in [0, 1).
pub const ONE_MINUS_EPSILON: f32 = f32::from_bits(0x3f7f_ffff);

const SAOH_BUCKETS: usize = 12;

/// pbrt-v4's `LightBounds` (one-sided emitters only: our triangles emit from the front).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightBounds {
    pub lo: Vec3,
    pub hi: Vec3,
    /// Emitted power (luminance).
    pub phi: f32,
    /// Cone of emission normals: axis and cos of its half-angle θo.
    pub w: Vec3,
    pub cos_theta_o: f32,
    /// θo itself, kept beside its cosine so that the build's unions need no acos.
    pub theta_o: f32,
    /// Cos of the angle beyond the normals at which emission falls to zero (θe).
    pub cos_theta_e: f32,
}

impl LightBounds {
    /// A one-sided triangle emitting towards `normal` (unit, the counter-clockwise face).
    pub fn triangle(verts: [Vec3; 3], normal: Vec3, phi: f32) -> LightBounds {
        LightBounds {
            lo: verts[0].min(verts[1]).min(verts[2]),
            hi: verts[0].max(verts[1]).max(verts[2]),
            phi,
            w: normal,
            cos_theta_o: 1.0,
            theta_o: 0.0,
            cos_theta_e: 0.0, // cos(π/2): cosine falloff
        }
    }

    /// An isotropic point light: every direction (θo = π), θe = π/2 as pbrt has it.
    pub fn point(position: Vec3, phi: f32) -> LightBounds {
        LightBounds {
            lo: position,
            hi: position,
            phi,
            w: Vec3::Z,
            cos_theta_o: -1.0,
            theta_o: std::f32::consts::PI,
            cos_theta_e: 0.0,
        }
    }

    /// A spot light at `position` shining along `direction` (unit): pbrt-v4's
    /// `SpotLight::Bounds`, θo the inner angle and θe the rest of the outer one.
    pub fn spot(position: Vec3, direction: Vec3, inner: f32, outer: f32, phi: f32) -> LightBounds {
        LightBounds {
            lo: position,
            hi: position,
            phi,
            w: direction,
            cos_theta_o: inner.cos(),
            theta_o: inner,
            cos_theta_e: (outer - inner).cos(),
        }
    }

    pub fn centroid(&self) -> Vec3 {
        (self.lo + self.hi) * 0.5
    }

    /// pbrt's `Union(LightBounds, LightBounds)`.
    pub fn union(&self, o: &LightBounds) -> LightBounds {
        let (w, cos_theta_o, theta_o) = cone_union_theta(
            (self.w, self.cos_theta_o, self.theta_o),
            (o.w, o.cos_theta_o, o.theta_o),
        );
        LightBounds {
            lo: self.lo.min(o.lo),
            hi: self.hi.max(o.hi),
            phi: self.phi + o.phi,
            w,
            cos_theta_o,
            theta_o,
            cos_theta_e: self.cos_theta_e.min(o.cos_theta_e),
        }
    }

    /// pbrt's `EvaluateCost`: φ × the orientation measure M_Ω × the surface area, times the
    /// node's aspect penalty Kr for splitting along `axis`.
    fn saoh_cost(&self, node_extent: Vec3, axis: usize) -> f64 {
        use std::f64::consts::PI;
        let cos_o = self.cos_theta_o as f64;
        let theta_o = self.theta_o as f64;
        let theta_e = (self.cos_theta_e as f64).clamp(-1.0, 1.0).acos();
        let theta_w = (theta_o + theta_e).min(PI);
        let sin_o = (1.0 - cos_o * cos_o).max(0.0).sqrt();
        let m_omega = 2.0 * PI * (1.0 - cos_o)
            + PI / 2.0
                * (2.0 * theta_w * sin_o - (theta_o - 2.0 * theta_w).cos() - 2.0 * theta_o * sin_o
                    + cos_o);
        let kr = node_extent.max_element() as f64 / node_extent[axis] as f64;
        let d = (self.hi - self.lo).as_dvec3();
        let area = 2.0 * (d.x * d.y + d.y * d.z + d.z * d.x);
        self.phi as f64 * m_omega * kr * area
    }
}

/// pbrt's `Union(DirectionCone, DirectionCone)`: the smallest cone around both, cones as
/// (axis, cos θ).
#[cfg(test)]
fn cone_union(a: (Vec3, f32), b: (Vec3, f32)) -> (Vec3, f32) {
    let (w, cos, _) = cone_union_theta((a.0, a.1, cone_angle(a.1)), (b.0, b.1, cone_angle(b.1)));
    (w, cos)
}

/// [`cone_union`] on cones given as (axis, cos θ, θ), returning the same.
fn cone_union_theta(a: (Vec3, f32, f32), b: (Vec3, f32, f32)) -> (Vec3, f32, f32) {
    let pi = std::f32::consts::PI;
    let (theta_a, theta_b) = (a.2, b.2);
    let theta_d = angle_between(a.0, b.0);
    if (theta_d + theta_b).min(pi) <= theta_a {
        return a;
    }
    if (theta_d + theta_a).min(pi) <= theta_b {
        return b;
    }
    let theta_o = (theta_a + theta_d + theta_b) / 2.0;
    if theta_o >= pi {
        return (a.0, -1.0, pi);
    }
    let axis = a.0.cross(b.0);
    if axis.length_squared() == 0.0 {
        return (a.0, -1.0, pi);
    }
    // Rotate a's axis towards b's by θo − θa (Rodrigues, the axis ⟂ a.w).
    let k = axis.normalize();
    let theta_r = theta_o - theta_a;
    let w = (a.0 * theta_r.cos() + k.cross(a.0) * theta_r.sin()).normalize();
    (w, theta_o.cos(), theta_o)
}

/// acos of a cone's cosine, clamped.
#[cfg(test)]
fn cone_angle(cos: f32) -> f32 {
    if cos >= 1.0 {
        0.0
    } else {
        cos.clamp(-1.0, 1.0).acos()
    }
}

/// pbrt's numerically careful angle between unit vectors.
fn angle_between(a: Vec3, b: Vec3) -> f32 {
    if a.dot(b) < 0.0 {
        std::f32::consts::PI - 2.0 * safe_asin((a + b).length() / 2.0)
    } else {
        2.0 * safe_asin((b - a).length() / 2.0)
    }
}

fn safe_asin(x: f32) -> f32 {
    x.clamp(-1.0, 1.0).asin()
}

#[inline]
fn safe_sqrt(x: f32) -> f32 {
    x.max(0.0).sqrt()
}

/// x·y + y·y + z·z in the order WGSL's dot3 uses (frame.wgsl).
#[inline]
fn dot3(a: Vec3, b: Vec3) -> f32 {
    a.x * b.x + a.y * b.y + a.z * b.z
}

/// cos(θa − θb), 1 when θa < θb (pbrt's cosSubClamped).
#[inline]
fn cos_sub_clamped(sin_a: f32, cos_a: f32, sin_b: f32, cos_b: f32) -> f32 {
    if cos_a > cos_b {
        1.0
    } else {
        cos_a * cos_b + sin_a * sin_b
    }
}

/// sin(θa − θb), 0 when θa < θb (pbrt's sinSubClamped).
#[inline]
fn sin_sub_clamped(sin_a: f32, cos_a: f32, sin_b: f32, cos_b: f32) -> f32 {
    if cos_a > cos_b {
        0.0
    } else {
        sin_a * cos_b - cos_a * sin_b
    }
}

/// What importance reads of a node or a light's leaf (the GPU record holds the same).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightNode {
    /// Bounding sphere of the box (inflated by a few ULPs so that it surely holds it).
    pub center: Vec3,
    pub radius: f32,
    pub w: Vec3,
    pub phi: f32,
    pub cos_theta_o: f32,
    pub cos_theta_e: f32,
    /// Interior nodes: the records of the two children. Leaves: unused (0).
    pub children: [u32; 2],
}

impl LightNode {
    pub fn new(b: &LightBounds, children: [u32; 2]) -> LightNode {
        let radius = 0.5 * (b.hi - b.lo).length();
        LightNode {
            center: b.centroid(),
            radius: radius + radius * 4e-6,
            w: b.w,
            phi: b.phi,
            cos_theta_o: b.cos_theta_o,
            cos_theta_e: b.cos_theta_e,
            children,
        }
    }

    /// pbrt-v4's `LightBounds::Importance(p, n)`: φ cos θ' / d², θ' the smallest angle
    /// between the emission cone and the direction to `p` over the node's bounding sphere,
    /// times (for a non-zero `n`, unit) cos(max(0, θi − θb)), θi the angle between `n` and
    /// the direction from the centre to `p` (|cos|: either side of the surface), θb the
    /// sphere's half-angle seen from `p`; 0 where no light below can reach `p`. Finite and
    /// ≥ 0 for every `p` and `n` (a NaN `p` gives 0, a NaN `n` the cosine floor).
    #[inline]
    pub fn importance(&self, p: Vec3, n: Vec3) -> f32 {
        let d = p - self.center;
        let d2 = dot3(d, d);
        if d2.is_nan() {
            return 0.0; // p is NaN
        }
        let r2 = self.radius * self.radius;
        let len = d2.sqrt();
        let cos_w = if d2 > 0.0 {
            (dot3(self.w, d) / len).clamp(-1.0, 1.0)
        } else {
            1.0
        };
        let sin_w = safe_sqrt(1.0 - cos_w * cos_w);
        // Directions from p into the bounding sphere: all of them from inside it.
        let (cos_b, sin_b) = if d2 <= r2 {
            (-1.0, 0.0)
        } else {
            let sin2 = r2 / d2;
            (safe_sqrt(1.0 - sin2), sin2.sqrt())
        };
        let sin_o = safe_sqrt(1.0 - self.cos_theta_o * self.cos_theta_o);
        let cos_x = cos_sub_clamped(sin_w, cos_w, sin_o, self.cos_theta_o);
        let sin_x = sin_sub_clamped(sin_w, cos_w, sin_o, self.cos_theta_o);
        let cos_p = cos_sub_clamped(sin_x, cos_x, sin_b, cos_b);
        if cos_p <= self.cos_theta_e - ZERO_MARGIN {
            return 0.0;
        }
        let mut importance = self.phi * cos_p.max(ZERO_MARGIN) / d2.max(r2);
        if n != Vec3::ZERO {
            // From inside the sphere (cos_b = −1, and at d = 0) the bound is 1.
            let cos_i = if d2 > 0.0 {
                let c = (dot3(n, d) / len).abs();
                if c > 1.0 {
                    1.0
                } else {
                    c
                }
            } else {
                1.0
            };
            let sin_i = safe_sqrt(1.0 - cos_i * cos_i);
            let cos_pi = cos_sub_clamped(sin_i, cos_i, sin_b, cos_b);
            importance *= if cos_pi > ZERO_MARGIN {
                cos_pi
            } else {
                ZERO_MARGIN
            };
        }
        if importance > 0.0 {
            importance.min(IMPORTANCE_MAX)
        } else {
            0.0
        }
    }
}

/// The tree: records 0..n are the lights' leaves, n.. the interior nodes.
#[derive(Clone, Debug)]
pub struct LightBvh {
    pub nodes: Vec<LightNode>,
    pub root: u32,
    /// Per light: the child choices from the root to its leaf, bit i for level i
    /// (1: the second child).
    pub trails: Vec<u32>,
    num_lights: u32,
}

impl LightBvh {
    /// One leaf per light, in the order of `bounds`.
    ///
    /// Subtrees of more than [`PARALLEL_ITEMS`] lights are built in parallel (rayon), and
    /// the binning of such a node runs its three axes in parallel. The tree does not depend
    /// on the thread count: a node over m lights has m − 1 interior nodes below and at it,
    /// so each subtree's interior records are a range fixed before it is built (post-order:
    /// the first child's, the second's, then the node), and every split is computed from
    /// the same items in the same order whichever thread runs it.
    pub fn build(bounds: &[LightBounds]) -> LightBvh {
        let n = bounds.len();
        assert!(
            (n as u64) <= 1u64 << MAX_DEPTH,
            "light BVH: {n} lights are more than 2^{MAX_DEPTH}"
        );
        let mut nodes: Vec<LightNode> = bounds.iter().map(|b| LightNode::new(b, [0, 0])).collect();
        let mut root = 0;
        if n > 1 {
            let mut items: Vec<u32> = (0..n as u32).collect();
            let mut interior = vec![LightNode::new(&bounds[0], [0, 0]); n - 1];
            root = build_subtree(bounds, &mut items, 0, &mut interior, n as u32).0;
            nodes.extend(interior);
        }
        let mut bvh = LightBvh {
            nodes,
            root,
            trails: vec![0; n],
            num_lights: n as u32,
        };
        bvh.fill_trails();
        bvh
    }

    /// Each light's root-to-leaf choices, from the finished tree.
    fn fill_trails(&mut self) {
        if self.num_lights <= 1 {
            return;
        }
        let mut stack = vec![(self.root, 0u32, 0u32)];
        while let Some((record, depth, trail)) = stack.pop() {
            if self.is_leaf(record) {
                self.trails[record as usize] = trail;
                continue;
            }
            let [a, b] = self.nodes[record as usize].children;
            stack.push((a, depth + 1, trail));
            stack.push((b, depth + 1, trail | 1 << depth));
        }
    }

    pub fn num_lights(&self) -> u32 {
        self.num_lights
    }

    pub fn is_leaf(&self, record: u32) -> bool {
        record < self.num_lights
    }

    /// An interior node's two children and their importance at `p` (normal `n`): the one
    /// step that [`select`](Self::select) and [`pmf`](Self::pmf) both take at every level.
    fn children_importance(&self, node: u32, p: Vec3, n: Vec3) -> ([u32; 2], [f32; 2]) {
        let children = self.nodes[node as usize].children;
        (
            children,
            children.map(|c| self.nodes[c as usize].importance(p, n)),
        )
    }

    /// Pick a light at `p` with receiver normal `n` (unit, or zero for none) and `u` in
    /// [0, 1): (light index, its probability). None where no light can reach `p` (pbrt
    /// returns no sample there too).
    pub fn select(&self, p: Vec3, n: Vec3, u: f32) -> Option<(u32, f32)> {
        if self.num_lights == 0 {
            return None;
        }
        let mut node = self.root;
        if self.is_leaf(node) {
            return (self.nodes[node as usize].importance(p, n) > 0.0).then_some((node, 1.0));
        }
        let mut u = u;
        let mut pmf = 1.0f32;
        while !self.is_leaf(node) {
            let ([c0, c1], [i0, i1]) = self.children_importance(node, p, n);
            let total = i0 + i1;
            if total == 0.0 {
                return None;
            }
            let p0 = i0 / total;
            if i1 == 0.0 || (i0 > 0.0 && u < p0) {
                u = (u / p0).min(ONE_MINUS_EPSILON);
                pmf *= p0;
                node = c0;
            } else {
                u = ((u - p0) / (1.0 - p0)).clamp(0.0, ONE_MINUS_EPSILON);
                pmf *= i1 / total;
                node = c1;
            }
        }
        Some((node, pmf))
    }

    /// The probability with which [`select`](Self::select) picks `light` at `p` with
    /// normal `n`, walked from the root along the light's bit trail.
    pub fn pmf(&self, p: Vec3, n: Vec3, light: u32) -> f32 {
        if light >= self.num_lights {
            return 0.0;
        }
        let mut trail = self.trails[light as usize];
        let mut node = self.root;
        let mut pmf = 1.0f32;
        while !self.is_leaf(node) {
            let ([c0, c1], [i0, i1]) = self.children_importance(node, p, n);
            let total = i0 + i1;
            if total == 0.0 {
                return 0.0;
            }
            let second = trail & 1 == 1;
            pmf *= if second { i1 } else { i0 } / total;
            node = if second { c1 } else { c0 };
            trail >>= 1;
        }
        pmf
    }

    /// Every light's selection probability at `p` (normal `n`) by enumerating the tree in
    /// f64 (the reference that [`select`](Self::select) and [`pmf`](Self::pmf) are tested
    /// against),
    /// and the probability that `select` returns None: a node both of whose children have
    /// importance 0 ends the descent, as in pbrt (no light below it can reach `p`, so the
    /// pmfs then sum to less than 1 without bias).
    pub fn enumerate(&self, p: Vec3, n: Vec3) -> (Vec<f64>, f64) {
        let count = self.num_lights as usize;
        let mut prob = vec![0.0f64; count];
        let mut none = 0.0f64;
        if count == 0 {
            return (prob, 1.0);
        }
        if self.is_leaf(self.root) {
            if self.nodes[self.root as usize].importance(p, n) > 0.0 {
                prob[self.root as usize] = 1.0;
            } else {
                none = 1.0;
            }
            return (prob, none);
        }
        let mut stack = vec![(self.root, 1.0f64)];
        while let Some((node, reach)) = stack.pop() {
            if self.is_leaf(node) {
                prob[node as usize] += reach;
                continue;
            }
            let [c0, c1] = self.nodes[node as usize].children;
            let i0 = self.nodes[c0 as usize].importance(p, n) as f64;
            let i1 = self.nodes[c1 as usize].importance(p, n) as f64;
            if i0 + i1 > 0.0 {
                stack.push((c0, reach * i0 / (i0 + i1)));
                stack.push((c1, reach * i1 / (i0 + i1)));
            } else {
                none += reach;
            }
        }
        (prob, none)
    }

    /// Deepest leaf, in interior nodes above it.
    pub fn depth(&self) -> u32 {
        self.trails
            .iter()
            .enumerate()
            .map(|(k, _)| self.leaf_depth(k as u32))
            .max()
            .unwrap_or(0)
    }

    fn leaf_depth(&self, light: u32) -> u32 {
        let mut trail = self.trails[light as usize];
        let mut node = self.root;
        let mut depth = 0;
        while !self.is_leaf(node) {
            let [c0, c1] = self.nodes[node as usize].children;
            node = if trail & 1 == 1 { c1 } else { c0 };
            trail >>= 1;
            depth += 1;
        }
        assert_eq!(
            node, light,
            "light BVH: trail of light {light} ends elsewhere"
        );
        depth
    }
}

/// ⌈log2 n⌉ for n ≥ 1: the depth of a balanced tree over n leaves.
/// Subtrees over more lights than this are built in parallel.
const PARALLEL_ITEMS: usize = 4096;

/// Builds the subtree over `items` (≥ 2) at `depth` into `out`, its m − 1 interior nodes in
/// post-order, `out[0]` being record `base`; returns its root's record and bounds.
fn build_subtree(
    bounds: &[LightBounds],
    items: &mut [u32],
    depth: u32,
    out: &mut [LightNode],
    base: u32,
) -> (u32, LightBounds) {
    debug_assert_eq!(out.len() + 1, items.len());
    let mid = split(bounds, items, depth);
    let (first, second) = items.split_at_mut(mid);
    let (out_first, rest) = out.split_at_mut(mid - 1);
    let (out_second, out_node) = rest.split_at_mut(second.len() - 1);
    let child = |items: &mut [u32], out: &mut [LightNode], base: u32| match items {
        [k] => (*k, bounds[*k as usize]),
        _ => build_subtree(bounds, items, depth + 1, out, base),
    };
    let base_second = base + out_first.len() as u32;
    let ((a, ba), (b, bb)) = if first.len() + second.len() > PARALLEL_ITEMS {
        rayon::join(
            || child(first, out_first, base),
            || child(second, out_second, base_second),
        )
    } else {
        (
            child(first, out_first, base),
            child(second, out_second, base_second),
        )
    };
    let union = ba.union(&bb);
    out_node[0] = LightNode::new(&union, [a, b]);
    (base + out.len() as u32 - 1, union)
}

fn ceil_log2(n: usize) -> u32 {
    usize::BITS - (n.max(1) - 1).leading_zeros()
}

/// Reorders `items` (≥ 2) and returns where the second child's lights start.
fn split(bounds: &[LightBounds], items: &mut [u32], depth: u32) -> usize {
    let n = items.len();
    let fits = |side: usize| depth + 1 + ceil_log2(side) <= MAX_DEPTH;
    if let Some(mid) = saoh_split(bounds, items) {
        if fits(mid) && fits(n - mid) {
            return mid;
        }
    }
    median_split(bounds, items)
}

/// Median along the widest centroid axis: balanced, so the depth limit always holds.
fn median_split(bounds: &[LightBounds], items: &mut [u32]) -> usize {
    let (lo, hi) = centroid_bounds(bounds, items);
    let axis = (hi - lo).max_position();
    let mid = items.len() / 2;
    items.select_nth_unstable_by(mid, |&a, &b| {
        let ca = bounds[a as usize].centroid()[axis];
        let cb = bounds[b as usize].centroid()[axis];
        ca.total_cmp(&cb)
    });
    mid
}

fn centroid_bounds(bounds: &[LightBounds], items: &[u32]) -> (Vec3, Vec3) {
    items
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &k| {
            let c = bounds[k as usize].centroid();
            (lo.min(c), hi.max(c))
        })
}

/// pbrt's SAOH over 12 buckets per axis; None when no split has a positive cost or both
/// sides non-empty. On success `items` is partitioned and the split point returned.
///
/// The bounds on either side of each of the 11 splits come from one sweep from each end
/// (pbrt unions the buckets afresh for every split), and a split whose last bucket is empty
/// is the previous split again, so it is not costed twice. Over more than
/// [`PARALLEL_ITEMS`] lights the three axes are binned in parallel; the first axis with the
/// lowest cost wins either way.
fn saoh_split(bounds: &[LightBounds], items: &mut [u32]) -> Option<usize> {
    let (clo, chi) = centroid_bounds(bounds, items);
    let (blo, bhi) = items
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &k| {
            (lo.min(bounds[k as usize].lo), hi.max(bounds[k as usize].hi))
        });
    let extent = bhi - blo;
    let bucket_of = |k: u32, axis: usize| -> usize {
        let c = bounds[k as usize].centroid()[axis];
        let t = (c - clo[axis]) / (chi[axis] - clo[axis]);
        ((t * SAOH_BUCKETS as f32) as usize).min(SAOH_BUCKETS - 1)
    };
    // The cheapest split along `axis`: (cost, last bucket of side 1).
    let best_on = |axis: usize| -> Option<(f64, usize)> {
        if chi[axis] <= clo[axis] {
            return None;
        }
        let mut buckets: [Option<LightBounds>; SAOH_BUCKETS] = [None; SAOH_BUCKETS];
        for &k in items.iter() {
            let b = &mut buckets[bucket_of(k, axis)];
            let kb = bounds[k as usize];
            *b = Some(b.map_or(kb, |x| x.union(&kb)));
        }
        let join = |acc: Option<LightBounds>, b: &Option<LightBounds>| match (acc, b) {
            (Some(a), Some(b)) => Some(a.union(b)),
            (a, b) => a.or(*b),
        };
        // below[i]: buckets 0..=i; above[i]: buckets i..
        let mut below = [None; SAOH_BUCKETS];
        let mut above = [None; SAOH_BUCKETS + 1];
        let mut acc = None;
        for i in 0..SAOH_BUCKETS {
            acc = join(acc, &buckets[i]);
            below[i] = acc;
        }
        acc = None;
        for i in (0..SAOH_BUCKETS).rev() {
            acc = join(acc, &buckets[i]);
            above[i] = acc;
        }
        let mut best: Option<(f64, usize)> = None;
        for last in 0..SAOH_BUCKETS - 1 {
            if buckets[last].is_none() {
                continue;
            }
            let (Some(a), Some(b)) = (below[last], above[last + 1]) else {
                continue;
            };
            let cost = a.saoh_cost(extent, axis) + b.saoh_cost(extent, axis);
            if cost > 0.0 && cost.is_finite() && best.is_none_or(|(c, _)| cost < c) {
                best = Some((cost, last));
            }
        }
        best
    };
    let per_axis: [Option<(f64, usize)>; 3] = if items.len() > PARALLEL_ITEMS {
        let (x, (y, z)) = rayon::join(|| best_on(0), || rayon::join(|| best_on(1), || best_on(2)));
        [x, y, z]
    } else {
        [best_on(0), best_on(1), best_on(2)]
    };
    let mut best: Option<(f64, usize, usize)> = None; // (cost, axis, last bucket of side 1)
    for (axis, found) in per_axis.into_iter().enumerate() {
        if let Some((cost, last)) = found {
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, last));
            }
        }
    }
    let (_, axis, last) = best?;
    let mut mid = 0;
    for i in 0..items.len() {
        if bucket_of(items[i], axis) <= last {
            items.swap(i, mid);
            mid += 1;
        }
    }
    (mid > 0 && mid < items.len()).then_some(mid)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri(c: Vec3, n: Vec3, size: f32, phi: f32) -> LightBounds {
        let t = n.any_orthonormal_vector();
        let b = n.cross(t);
        LightBounds::triangle([c, c + t * size, c + b * size], n, phi)
    }

    #[test]
    fn importance_is_zero_behind_a_one_sided_emitter_only() {
        let node = LightNode::new(&tri(Vec3::ZERO, Vec3::Y, 1.0, 1.0), [0, 0]);
        assert!(node.importance(Vec3::new(0.3, 2.0, 0.2), Vec3::ZERO) > 0.0);
        assert_eq!(node.importance(Vec3::new(0.3, -2.0, 0.2), Vec3::ZERO), 0.0);
        // In the plane, beside it: the bounding sphere still sees the front.
        assert!(node.importance(Vec3::new(5.0, 0.0, 0.0), Vec3::ZERO) > 0.0);
        // On the light itself and at its centre: finite.
        for p in [Vec3::ZERO, node.center] {
            let i = node.importance(p, Vec3::ZERO);
            assert!(i.is_finite() && i > 0.0, "{i}");
        }
        assert_eq!(node.importance(Vec3::NAN, Vec3::ZERO), 0.0);
    }

    #[test]
    fn a_point_light_is_important_everywhere_and_finite_on_itself() {
        let node = LightNode::new(&LightBounds::point(Vec3::ONE, 10.0), [0, 0]);
        for p in [Vec3::ZERO, -Vec3::ONE * 100.0, Vec3::ONE] {
            let i = node.importance(p, Vec3::ZERO);
            assert!(i > 0.0 && i <= IMPORTANCE_MAX, "{p}: {i}");
        }
    }

    #[test]
    fn cone_union_contains_both_cones() {
        let a = (Vec3::Y, 1.0);
        let b = (Vec3::X, 1.0);
        let (w, cos_o) = cone_union(a, b);
        assert!((cos_o - std::f32::consts::FRAC_PI_4.cos()).abs() < 1e-6);
        assert!(w.dot(Vec3::new(1.0, 1.0, 0.0).normalize()) > 1.0 - 1e-6);
        // Opposite axes: the whole sphere.
        assert_eq!(cone_union((Vec3::Y, 1.0), (-Vec3::Y, 1.0)).1, -1.0);
        // Equal axes: unchanged.
        assert_eq!(cone_union(a, a), a);
    }

    #[test]
    fn the_tree_does_not_depend_on_the_thread_count() {
        // More lights than PARALLEL_ITEMS, so that subtrees and the axes' binning run on
        // several threads; the same tree must come out of one thread and of four.
        let mut s = 7u32;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 8) as f32 / (1 << 24) as f32
        };
        let bounds: Vec<LightBounds> = (0..5 * PARALLEL_ITEMS)
            .map(|_| {
                let c = Vec3::new(rnd(), rnd() * 0.1, rnd()) * 40.0;
                let n = (Vec3::new(rnd(), rnd(), rnd()) - 0.5).normalize();
                tri(c, n, 0.05 + rnd() * 0.1, 0.1 + rnd())
            })
            .collect();
        let on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| LightBvh::build(&bounds))
        };
        let (one, four) = (on(1), on(4));
        assert_eq!(one.root, four.root);
        assert_eq!(one.trails, four.trails);
        assert_eq!(one.nodes, four.nodes);
        // Post-order: an interior node's children come before it.
        let n = bounds.len() as u32;
        for (i, node) in one.nodes.iter().enumerate().skip(n as usize) {
            assert!(node.children.iter().all(|&c| (c as usize) < i), "node {i}");
        }
        assert_eq!(one.root as usize, one.nodes.len() - 1);
        // Every trail leads to its light (leaf_depth checks it).
        for light in (0..n).step_by(97) {
            assert!(one.leaf_depth(light) <= MAX_DEPTH);
        }
    }

    #[test]
    fn trails_lead_to_their_leaves_and_pmfs_sum_to_one() {
        let mut bounds = Vec::new();
        let mut s = 1u32;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 8) as f32 / (1 << 24) as f32
        };
        for _ in 0..300 {
            let c = Vec3::new(rnd(), rnd(), rnd()) * 10.0;
            let n = (Vec3::new(rnd(), rnd(), rnd()) - 0.5).normalize();
            bounds.push(tri(c, n, 0.2 + rnd(), 0.5 + rnd()));
        }
        bounds.push(LightBounds::point(Vec3::splat(5.0), 3.0));
        let bvh = LightBvh::build(&bounds);
        assert_eq!(bvh.nodes.len(), 2 * bounds.len() - 1);
        assert!(bvh.depth() <= MAX_DEPTH);
        for k in 0..40 {
            let p = Vec3::new(rnd(), rnd(), rnd()) * 12.0 - 1.0;
            // Half the points without a normal, half with a random one.
            let n = if k % 2 == 0 {
                Vec3::ZERO
            } else {
                crate::frame::selection_normal(Vec3::new(rnd(), rnd(), rnd()) - 0.5)
            };
            let (exact, none) = bvh.enumerate(p, n);
            let sum: f64 = (0..bounds.len() as u32)
                .map(|l| bvh.pmf(p, n, l) as f64)
                .sum();
            assert!(
                (sum + none - 1.0).abs() < 1e-4,
                "point {k}: pmfs sum to {sum}, no sample {none}"
            );
            for (l, e) in exact.iter().enumerate() {
                let pmf = bvh.pmf(p, n, l as u32) as f64;
                assert!((pmf - e).abs() <= 1e-5 * e, "light {l}: {pmf} vs {e}");
            }
        }
    }

    #[test]
    fn coincident_lights_stay_within_the_depth_limit() {
        let bounds = vec![LightBounds::point(Vec3::ONE, 1.0); 5000];
        let bvh = LightBvh::build(&bounds);
        assert!(bvh.depth() <= ceil_log2(5000));
        let p = Vec3::ZERO;
        let (k, pmf) = bvh.select(p, Vec3::Y, 0.7).unwrap();
        assert!((pmf - bvh.pmf(p, Vec3::Y, k)).abs() <= 1e-6 * pmf);
        assert!((pmf * 5000.0 - 1.0).abs() < 0.05, "{pmf}");
    }

    #[test]
    fn empty_and_single_light_trees() {
        let empty = LightBvh::build(&[]);
        let z = Vec3::ZERO;
        assert!(empty.select(Vec3::ZERO, z, 0.5).is_none());
        assert_eq!(empty.pmf(Vec3::ZERO, z, 0), 0.0);
        let one = LightBvh::build(&[tri(Vec3::ZERO, Vec3::Y, 1.0, 1.0)]);
        assert_eq!(one.select(Vec3::Y, z, 0.5), Some((0, 1.0)));
        assert_eq!(one.select(Vec3::Y, Vec3::X, 0.5), Some((0, 1.0)));
        assert_eq!(one.select(-Vec3::Y, z, 0.5), None);
        assert_eq!(one.pmf(Vec3::Y, z, 0), 1.0);
    }

    #[test]
    fn the_normal_scales_importance_by_the_bound_on_the_receiver_cosine() {
        // A small light above p: with n along the direction to it the factor is 1, with n
        // perpendicular to that direction it is cos(90° − θb) = sin θb (small, > 0); the
        // sign of n does not matter (|cos θi|).
        let node = LightNode::new(&tri(Vec3::ZERO, -Vec3::Y, 0.1, 1.0), [0, 0]);
        let p = Vec3::new(0.0, -10.0, 0.0);
        let none = node.importance(p, Vec3::ZERO);
        assert!(none > 0.0);
        let d = p - node.center;
        let along = d.normalize();
        let facing = node.importance(p, along);
        assert!((facing / none - 1.0).abs() < 1e-6, "{facing} vs {none}");
        assert_eq!(node.importance(p, -along), facing);
        let sin_b = node.radius / d.length();
        let perpendicular = along.any_orthonormal_vector();
        let grazing = node.importance(p, perpendicular);
        assert!(
            (grazing / none - sin_b).abs() < 1e-3 * sin_b,
            "{grazing} / {none} vs sin θb {sin_b}"
        );
        // Half-way: cos(45° − θb).
        let n = Vec3::new(1.0, 1.0, 0.0).normalize();
        let cos_i = (d.normalize().dot(n)).abs();
        let want = (cos_i.acos() - sin_b.asin()).max(0.0).cos();
        let got = node.importance(p, n) / none;
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
        // Inside the bounding sphere: no cosine term.
        let inside = node.center + Vec3::new(0.01, 0.0, 0.0);
        assert_eq!(
            node.importance(inside, Vec3::X),
            node.importance(inside, Vec3::ZERO)
        );
        // A point light in the plane of n keeps the floor, never 0; NaN normals too.
        let point = LightNode::new(&LightBounds::point(Vec3::X, 1.0), [0, 0]);
        let i = point.importance(Vec3::ZERO, Vec3::Y);
        assert!(i > 0.0 && i <= ZERO_MARGIN * 1.0001, "{i}");
        let i = point.importance(Vec3::ZERO, Vec3::NAN);
        assert!(i > 0.0 && i.is_finite(), "{i}");
    }

    #[test]
    fn packed_normals_round_trip_within_their_steps() {
        use crate::frame::{pack_normal, unpack_normal, NO_NORMAL};
        assert_eq!(pack_normal(Vec3::ZERO), NO_NORMAL);
        assert_eq!(pack_normal(Vec3::NAN), NO_NORMAL);
        assert_eq!(pack_normal(Vec3::splat(f32::INFINITY)), NO_NORMAL);
        assert_eq!(unpack_normal(NO_NORMAL), Vec3::ZERO);
        let mut s = 7u32;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 8) as f32 / (1 << 24) as f32 - 0.5
        };
        let mut axes = vec![Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z];
        axes.push(Vec3::new(-0.0, -0.0, -1.0));
        for k in 0..20000 {
            let n = if k < axes.len() {
                axes[k]
            } else {
                Vec3::new(rnd(), rnd(), rnd()).normalize()
            };
            let code = pack_normal(n);
            assert_ne!(code, NO_NORMAL);
            let m = unpack_normal(code);
            assert!((m.length() - 1.0).abs() < 1e-6, "{n}: {m}");
            assert!(m.dot(n) > 0.0 && m.cross(n).length() < 1e-4, "{n} -> {m}");
            // Idempotent: a normal that is already quantised keeps its code.
            assert_eq!(pack_normal(m), code, "{n} -> {m}");
        }
    }
}
