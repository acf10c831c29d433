//! CPU traversal of the flat BVH2: near-child-first, fixed stack of `MAX_DEPTH` entries,
//! both children of a node tested together (one 64-byte line), conservative NaN-safe slab test.
//!
//! # Slab test (Ize, "Robust BVH Ray Traversal", JCGT 2(2), 2013)
//! `t0 = (min - o) * inv`, `t1 = (max - o) * inv` with `inv = 1 / (d + 0.0)`: adding `+0.0`
//! turns `-0.0` into `+0.0`, so a zero component always gives `inv = +inf` and the slab
//! parameters are `±inf` (origin strictly outside/inside the slab) or `NaN` (`0 * inf`: origin
//! exactly on a slab plane). Per axis `near = min(t1, t0)`, `far = max(t0, t1)` with the SSE
//! rule `min(a, b) = a < b ? a : b` (a NaN operand yields the second one), then
//! `tnear = max(near, tmin)` and `tfar = min(far * (1 + 2γ₃), tmax)` with the same rule, so
//! every NaN is dropped in favour of the ray's own range. The result: a ray lying exactly in a
//! slab plane counts as inside that slab (boxes are closed), and a zero direction component
//! with the origin outside the slab misses. `far` is scaled by `1 + 2γ₃` (rounded up to
//! `1 + 4·2⁻²³`) to absorb the rounding of the subtraction, the reciprocal and the product,
//! which makes the test conservative for `t >= 0`. The box is hit iff `tnear <= tfar`
//! (inclusive, so an equally near triangle is never culled: needed by the tie policy).

use std::mem::MaybeUninit;

use crate::ray::{Hit, Ray, TraversalCounters};
use crate::triangle::{intersect_tri_core, RayPrecomp};

use super::layout::{Bvh2Node, NodePair, TriVerts};
use super::MAX_DEPTH;

/// `1 + 2γ₃` rounded up: γₙ = nu/(1-nu), u = 2⁻²⁴; 2γ₃ ≈ 3.0000005 · 2⁻²³.
pub const SLAB_TFAR_SCALE: f32 = 1.0 + 4.0 * f32::EPSILON;

/// Box dilation `δ` (world units, all axes) that makes the box test conservative with respect
/// to what the float triangle test actually reports, not just to exact geometry.
///
/// The watertight test works on origin-relative, sheared coordinates, each carrying an
/// absolute rounding error of a few `u·M` (`u = 2⁻²⁴`, `M` = largest `|v - o|` component);
/// its computed `t` is the parameter of a point that lies on the triangle up to such an error
/// (transversally and along the ray). A box test that is only exact-conservative (the Ize
/// factor) can then cull a triangle that brute force reports, e.g. a hit resolved by the
/// tie-break on an edge that lies on the box boundary, or a near-coplanar neighbour whose `t`
/// came out a few `u·M` smaller. Dilating every box by `δ = 32u·(max|o| + max|scene|)`
/// (bounding `M`) removes that gap; it is far below any geometric feature size, so it costs
/// nothing measurable. It is applied by shifting the origin by `±δ` for the min/max planes.
#[inline(always)]
pub fn box_dilation(ray: &Ray, scene_abs_max: f32) -> glam::Vec3 {
    let m = ray.origin.abs().max_element() + scene_abs_max;
    glam::Vec3::splat(m * (16.0 * f32::EPSILON))
}

#[cfg(target_arch = "x86_64")]
mod simd {
    use super::*;
    use std::arch::x86_64::*;

    /// Per-ray slab constants.
    #[derive(Clone, Copy)]
    pub(crate) struct SlabRay {
        /// Origin shifted by +δ (for the min planes) and -δ (for the max planes).
        org_lo: __m128,
        org_hi: __m128,
        inv: __m128,
        tmin: __m128,
        scale: __m128,
    }

    impl SlabRay {
        #[inline(always)]
        pub(crate) fn new(ray: &Ray, scene_abs_max: f32) -> Self {
            let delta = box_dilation(ray, scene_abs_max);
            let (lo, hi) = (ray.origin + delta, ray.origin - delta);
            // SAFETY: SSE2 is part of the x86_64 baseline.
            unsafe {
                // 1 / (d + 0): -0 -> +0, so zero components give +inf; lane 3: 1/1 then zeroed.
                let d = _mm_add_ps(
                    _mm_setr_ps(ray.dir.x, ray.dir.y, ray.dir.z, 1.0),
                    _mm_setzero_ps(),
                );
                let inv = _mm_div_ps(_mm_set1_ps(1.0), d);
                let inv = _mm_and_ps(inv, _mm_castsi128_ps(_mm_setr_epi32(-1, -1, -1, 0)));
                SlabRay {
                    org_lo: _mm_setr_ps(lo.x, lo.y, lo.z, 0.0),
                    org_hi: _mm_setr_ps(hi.x, hi.y, hi.z, 0.0),
                    inv,
                    tmin: _mm_set1_ps(ray.tmin),
                    scale: _mm_set1_ps(SLAB_TFAR_SCALE),
                }
            }
        }

        /// `(near, far)` vectors for one box (lanes 0..2 meaningful), NaN-free.
        #[inline(always)]
        unsafe fn slab(&self, p: *const f32, tmax: __m128) -> (__m128, __m128) {
            unsafe {
                let lo = _mm_loadu_ps(p);
                let hi = _mm_loadu_ps(p.add(4));
                let t0 = _mm_mul_ps(_mm_sub_ps(lo, self.org_lo), self.inv);
                let t1 = _mm_mul_ps(_mm_sub_ps(hi, self.org_hi), self.inv);
                let near = _mm_min_ps(t1, t0); // NaN -> t0
                let far = _mm_max_ps(t0, t1); // NaN -> t1
                let near = _mm_max_ps(near, self.tmin); // NaN -> tmin
                let far = _mm_min_ps(_mm_mul_ps(far, self.scale), tmax); // NaN -> tmax
                (near, far)
            }
        }

        /// Test one node. Returns `Some(tnear)` on a hit.
        #[inline(always)]
        pub(crate) fn hit1(&self, n: &Bvh2Node, tmax: f32) -> bool {
            unsafe {
                let (near, far) = self.slab(n as *const Bvh2Node as *const f32, _mm_set1_ps(tmax));
                // Replicate lane 0..2 reductions.
                let n1 = _mm_max_ps(near, _mm_shuffle_ps(near, near, 0b00_00_10_01));
                let n2 = _mm_max_ps(n1, _mm_shuffle_ps(near, near, 0b00_00_00_10));
                let f1 = _mm_min_ps(far, _mm_shuffle_ps(far, far, 0b00_00_10_01));
                let f2 = _mm_min_ps(f1, _mm_shuffle_ps(far, far, 0b00_00_00_10));
                _mm_comile_ss(n2, f2) != 0
            }
        }

        /// Test both nodes of a sibling pair: (bit 0: first hit, bit 1: second hit, tnear0, tnear1).
        #[inline(always)]
        pub(crate) fn hit2(&self, pair: &NodePair, tmax: f32) -> (u32, f32, f32) {
            unsafe {
                let p = pair as *const NodePair as *const f32;
                let tm = _mm_set1_ps(tmax);
                let (na, fa) = self.slab(p, tm);
                let (nb, fb) = self.slab(p.add(8), tm);
                // Lane 0 = box a, lane 1 = box b, reduced over x, y, z.
                let nlo = _mm_unpacklo_ps(na, nb); // ax bx ay by
                let nhi = _mm_unpackhi_ps(na, nb); // az bz aw bw
                let n = _mm_max_ps(_mm_max_ps(nlo, nhi), _mm_movehl_ps(nlo, nlo));
                let flo = _mm_unpacklo_ps(fa, fb);
                let fhi = _mm_unpackhi_ps(fa, fb);
                let f = _mm_min_ps(_mm_min_ps(flo, fhi), _mm_movehl_ps(flo, flo));
                let mask = (_mm_movemask_ps(_mm_cmple_ps(n, f)) & 3) as u32;
                let t0 = _mm_cvtss_f32(n);
                let t1 = _mm_cvtss_f32(_mm_shuffle_ps(n, n, 0b01));
                (mask, t0, t1)
            }
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod simd {
    use super::*;

    /// SSE semantics: `a < b ? a : b`, `a > b ? a : b` (NaN yields the second operand).
    #[inline(always)]
    fn mn(a: f32, b: f32) -> f32 {
        if a < b {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn mx(a: f32, b: f32) -> f32 {
        if a > b {
            a
        } else {
            b
        }
    }

    #[derive(Clone, Copy)]
    pub(crate) struct SlabRay {
        org_lo: [f32; 3],
        org_hi: [f32; 3],
        inv: [f32; 3],
        tmin: f32,
    }

    impl SlabRay {
        #[inline(always)]
        pub(crate) fn new(ray: &Ray, scene_abs_max: f32) -> Self {
            let d = ray.dir + glam::Vec3::ZERO;
            let inv = glam::Vec3::ONE / d;
            let delta = box_dilation(ray, scene_abs_max);
            SlabRay {
                org_lo: (ray.origin + delta).to_array(),
                org_hi: (ray.origin - delta).to_array(),
                inv: inv.to_array(),
                tmin: ray.tmin,
            }
        }

        #[inline(always)]
        fn range(&self, n: &Bvh2Node, tmax: f32) -> (f32, f32) {
            let mut tn = f32::NEG_INFINITY;
            let mut tf = f32::INFINITY;
            for k in 0..3 {
                let t0 = (n.min[k] - self.org_lo[k]) * self.inv[k];
                let t1 = (n.max[k] - self.org_hi[k]) * self.inv[k];
                let near = mx(mn(t1, t0), self.tmin);
                let far = mn(mx(t0, t1) * SLAB_TFAR_SCALE, tmax);
                tn = tn.max(near);
                tf = tf.min(far);
            }
            (tn, tf)
        }

        #[inline(always)]
        pub(crate) fn hit1(&self, n: &Bvh2Node, tmax: f32) -> bool {
            let (tn, tf) = self.range(n, tmax);
            tn <= tf
        }

        #[inline(always)]
        pub(crate) fn hit2(&self, pair: &NodePair, tmax: f32) -> (u32, f32, f32) {
            let (na, fa) = self.range(&pair.0[0], tmax);
            let (nb, fb) = self.range(&pair.0[1], tmax);
            (((na <= fa) as u32) | (((nb <= fb) as u32) << 1), na, nb)
        }
    }
}

pub(crate) use simd::SlabRay;

/// The arrays a traversal needs.
pub(crate) struct View<'a> {
    pub pairs: &'a [NodePair],
    pub tris: &'a [TriVerts],
    /// Largest |coordinate| of the scene (for [`box_dilation`]).
    pub scene_abs_max: f32,
}

impl View<'_> {
    #[inline(always)]
    fn node(&self, i: u32) -> &Bvh2Node {
        debug_assert!((i as usize) < self.pairs.len() * 2);
        // SAFETY: indices come from our own flattener; every child/triangle index is in range.
        unsafe {
            self.pairs
                .get_unchecked((i >> 1) as usize)
                .0
                .get_unchecked((i & 1) as usize)
        }
    }
    #[inline(always)]
    fn pair(&self, i: u32) -> &NodePair {
        debug_assert!((i as usize) < self.pairs.len() * 2 && i.is_multiple_of(2));
        unsafe { self.pairs.get_unchecked((i >> 1) as usize) }
    }
    /// Prefetch what visiting `n` will read first: its children pair, or its first triangles.
    #[inline(always)]
    fn prefetch_children(&self, n: &Bvh2Node, hit: bool) {
        #[cfg(target_arch = "x86_64")]
        if hit {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            // SAFETY: prefetch never faults; the addresses are in bounds anyway.
            unsafe {
                let p = if n.count == 0 {
                    self.pairs.as_ptr().add((n.left_or_first >> 1) as usize) as *const i8
                } else {
                    self.tris.as_ptr().add(n.left_or_first as usize) as *const i8
                };
                _mm_prefetch::<_MM_HINT_T0>(p);
                if n.count > 1 {
                    _mm_prefetch::<_MM_HINT_T0>(p.add(64));
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = (n, hit);
    }

    #[inline(always)]
    fn leaf_tris(&self, n: &Bvh2Node) -> &[TriVerts] {
        let first = n.left_or_first as usize;
        let count = n.count as usize;
        debug_assert!(first + count <= self.tris.len());
        unsafe { self.tris.get_unchecked(first..first + count) }
    }
}

#[derive(Clone, Copy)]
struct Entry {
    node: u32,
    tnear: f32,
}

/// Closest hit (ANY = false) or any hit (ANY = true; the returned Hit is then only a flag:
/// `prim != MISS_PRIM` means occluded). COUNT enables the counters.
///
/// The loop tests sibling pairs: the current pair is tested, hit leaves are intersected at
/// once (nearer first), the nearer hit inner child becomes the next pair and a farther hit
/// child (leaf or inner) is pushed with its entry distance. A popped entry is skipped when its
/// entry distance exceeds the current closest hit (inclusive, so equal-t ties are still seen).
#[inline(always)]
pub(crate) fn traverse<const ANY: bool, const COUNT: bool>(
    view: &View<'_>,
    ray: &Ray,
    counters: &mut TraversalCounters,
) -> Hit {
    let pre = RayPrecomp::new(ray);
    let mut best = Hit::miss();
    if !pre.is_valid() {
        return best;
    }
    let sr = SlabRay::new(ray, view.scene_abs_max);
    let tmin = ray.tmin;
    let mut tmax = ray.tmax;

    // Intersect a leaf; returns true when an any-hit query is done.
    macro_rules! leaf {
        ($n:expr) => {{
            let tris = view.leaf_tris($n);
            if COUNT {
                counters.triangle_tests += tris.len() as u64;
            }
            let mut done = false;
            for tri in tris {
                if let Some((t, u, v)) =
                    intersect_tri_core(&pre, &tri.v0, &tri.v1, &tri.v2, tmin, tmax)
                {
                    let prim = tri.prim();
                    if ANY {
                        best = Hit { t, prim, u, v };
                        done = true;
                        break;
                    }
                    if Hit::is_better(t, prim, best.t, best.prim) {
                        best = Hit { t, prim, u, v };
                        tmax = t;
                    }
                }
            }
            done
        }};
    }

    if COUNT {
        counters.node_visits += 1;
    }
    let root = view.node(0);
    if !sr.hit1(root, tmax) {
        return best;
    }
    if root.count != 0 {
        leaf!(root);
        return best;
    }

    let mut stack: [MaybeUninit<Entry>; MAX_DEPTH as usize] =
        [const { MaybeUninit::uninit() }; MAX_DEPTH as usize];
    let mut sp = 0usize;
    // SAFETY (push/pop): depth <= MAX_DEPTH and at most one push per level; entries below
    // `sp` were written.
    macro_rules! push {
        ($node:expr, $t:expr) => {{
            debug_assert!(sp < MAX_DEPTH as usize);
            unsafe {
                stack.get_unchecked_mut(sp).write(Entry {
                    node: $node,
                    tnear: $t,
                })
            };
            sp += 1;
        }};
    }

    let mut cur = root.left_or_first; // index of the pair to test
    'outer: loop {
        let pair = view.pair(cur);
        if COUNT {
            counters.node_visits += 2;
        }
        let (mask, ta, tb) = sr.hit2(pair, tmax);
        let (a, b) = (&pair.0[0], &pair.0[1]);
        view.prefetch_children(a, mask & 1 != 0);
        view.prefetch_children(b, mask & 2 != 0);
        if mask == 3 {
            let (near, far, nid, fid, tfar) = if ta <= tb {
                (a, b, cur, cur + 1, tb)
            } else {
                (b, a, cur + 1, cur, ta)
            };
            let _ = nid;
            if near.count == 0 {
                push!(fid, tfar);
                cur = near.left_or_first;
                continue;
            }
            if leaf!(near) {
                return best;
            }
            if tfar <= tmax {
                if far.count == 0 {
                    cur = far.left_or_first;
                    continue;
                }
                if leaf!(far) {
                    return best;
                }
            }
        } else if mask != 0 {
            let c = if mask == 1 { a } else { b };
            if c.count == 0 {
                cur = c.left_or_first;
                continue;
            }
            if leaf!(c) {
                return best;
            }
        }
        // Pop the next entry that can still hold a hit at t <= tmax.
        loop {
            if sp == 0 {
                return best;
            }
            sp -= 1;
            let e = unsafe { stack.get_unchecked(sp).assume_init() };
            if e.tnear <= tmax {
                let n = view.node(e.node);
                if n.count == 0 {
                    cur = n.left_or_first;
                    continue 'outer;
                }
                if leaf!(n) {
                    return best;
                }
            }
        }
    }
}
