//! CPU-only 4-wide view of the BVH2, used by the CPU traversal (`Accel::intersect`/`occluded`).
//!
//! The GPU layout ([`super::layout`]) stays binary. For the CPU, the binary tree is collapsed
//! into a BVH4 whose nodes hold the four child boxes in SoA form (one SSE register per bound
//! plane), so one node test checks four boxes at once and the dependent chain of node fetches
//! is about half as long as in the binary tree. It uses the same (conservative) boxes as the
//! binary nodes and applies the same NaN-safe, dilated, Ize-scaled slab test (see
//! [`super::traverse`]) lane-wise.
//!
//! Leaves reference copies of their triangles in SoA blocks of four (`Tri4`), tested four
//! at a time by an SSE transcription of the watertight test that performs exactly the scalar
//! [`crate::triangle`] operations in the same order (lanes with an exactly-zero edge function
//! go through the scalar tie-break, lanes with a noise-level `det` through the scalar
//! `noisy_hit_t`; the degeneracy guard, which depends on the triangle alone, is applied once
//! when the blocks are built). So the result is bit-identical to the binary traversal
//! and to brute force, which the tests check.
//!
//! Collapse: each BVH4 node starts from a binary inner node's two children and repeatedly
//! opens the inner child of largest surface area until it has four children or only leaves.

use std::mem::MaybeUninit;

use bytemuck::{Pod, Zeroable};

use crate::ray::{Hit, Ray, TraversalCounters};
use crate::triangle::RayPrecomp;

use super::layout::{Bvh2Node, TriVerts};
use super::traverse::box_dilation;
use super::MAX_DEPTH;

/// `count` of an empty lane.
const EMPTY: u32 = u32::MAX;

/// Four child boxes in SoA form plus their references. 128 bytes (two cache lines).
/// Lane `i`: `count[i] == 0` → inner child, node index `child[i]`; `0 < count[i] < EMPTY` →
/// leaf with `count[i]` triangles from `tris[child[i]]`; `EMPTY` → unused lane.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct Node4 {
    /// lo_x, hi_x, lo_y, hi_y, lo_z, hi_z; four lanes each.
    bounds: [[f32; 4]; 6],
    child: [u32; 4],
    count: [u32; 4],
}

const _: () = assert!(std::mem::size_of::<Node4>() == 128);

/// Four triangles in SoA form: `v[vertex][axis]` holds that coordinate for the four lanes.
/// Unused lanes are all-zero triangles (every edge function exactly 0, so `det == 0`: never
/// hit) with prim `u32::MAX`; so are the lanes of triangles degenerate in 3D
/// ([`crate::triangle::degenerate_in_3d`], which the scalar test rejects for every ray),
/// with their prim. 160 bytes.
#[repr(C, align(16))]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct Tri4 {
    v: [[[f32; 4]; 3]; 3],
    prim: [u32; 4],
}

const _: () = assert!(std::mem::size_of::<Tri4>() == 160);

impl Tri4 {
    /// Lane `l` as the `[x, y, z, _]` arrays the scalar test takes (the cold lanes of the
    /// 4-wide test, and every lane without SSE).
    #[inline(always)]
    fn lane(&self, l: usize) -> [[f32; 4]; 3] {
        let g = |vi: usize| [self.v[vi][0][l], self.v[vi][1][l], self.v[vi][2][l], 0.0];
        [g(0), g(1), g(2)]
    }
}

/// Result of testing one [`Tri4`]: accepted lanes with their `(t, u, v)`.
pub(crate) struct BlockHits {
    pub mask: u32,
    pub t: [f32; 4],
    pub u: [f32; 4],
    pub v: [f32; 4],
}

impl BlockHits {
    pub const NONE: BlockHits = BlockHits {
        mask: 0,
        t: [0.0; 4],
        u: [0.0; 4],
        v: [0.0; 4],
    };
}

/// The CPU view: 4-wide nodes and SoA triangle blocks. Leaf lanes reference blocks:
/// `child` = first block, `count` = number of triangles (blocks = ceil(count / 4)).
#[derive(Default)]
pub(crate) struct Wide {
    pub nodes: Vec<Node4>,
    pub blocks: Vec<Tri4>,
}

impl Wide {
    pub fn bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Node4>()
            + self.blocks.len() * std::mem::size_of::<Tri4>()
    }
}

fn push_blocks(blocks: &mut Vec<Tri4>, tris: &[TriVerts]) -> u32 {
    let first = blocks.len() as u32;
    for chunk in tris.chunks(4) {
        let mut b = Tri4::zeroed();
        b.prim = [u32::MAX; 4];
        for (l, t) in chunk.iter().enumerate() {
            b.prim[l] = t.prim();
            // The scalar test rejects a triangle degenerate in 3D whatever the ray; its lane
            // stays all-zero, which the 4-wide test never accepts, so that test needs no
            // per-ray degeneracy guard.
            if crate::triangle::degenerate_in_3d(&t.v0, &t.v1, &t.v2) {
                continue;
            }
            for (vi, v) in [&t.v0, &t.v1, &t.v2].into_iter().enumerate() {
                for (k, &x) in v[..3].iter().enumerate() {
                    b.v[vi][k][l] = x;
                }
            }
        }
        blocks.push(b);
    }
    first
}

fn area(n: &Bvh2Node) -> f32 {
    let d = [
        n.max[0] - n.min[0],
        n.max[1] - n.min[1],
        n.max[2] - n.min[2],
    ];
    d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
}

/// Below this many binary nodes the collapse runs on one thread.
const PARALLEL_NODES: usize = 1 << 16;
/// The parallel collapse opens the top breadth-first until this many subtrees are pending,
/// then collapses those on their own threads (a fixed count, so the layout does not depend
/// on the thread count).
const PARALLEL_SUBTREES: usize = 256;

/// Makes the 4-wide node of binary inner node `bin`: its leaves' triangles go to `blocks`,
/// each inner child gets an empty slot in `out` and is passed to `inner` with it.
fn open_node(
    nodes: &[Bvh2Node],
    tris: &[TriVerts],
    bin: u32,
    out: &mut Vec<Node4>,
    blocks: &mut Vec<Tri4>,
    mut inner: impl FnMut(u32, usize),
) -> Node4 {
    let n = &nodes[bin as usize];
    let mut kids = [n.left_or_first, n.left_or_first + 1, 0, 0];
    let mut len = 2usize;
    while len < 4 {
        // The inner child of largest area, the last of equals.
        let mut best: Option<usize> = None;
        for (i, &k) in kids[..len].iter().enumerate() {
            let kn = &nodes[k as usize];
            if kn.count != 0 {
                continue;
            }
            if best.is_none_or(|b| area(kn).total_cmp(&area(&nodes[kids[b] as usize])).is_ge()) {
                best = Some(i);
            }
        }
        let Some(i) = best else { break };
        let c = nodes[kids[i] as usize].left_or_first;
        // Replace kid i by its two children, in place.
        kids.copy_within(i + 1..len, i + 2);
        kids[i] = c;
        kids[i + 1] = c + 1;
        len += 1;
    }
    let kids = &kids[..len];
    let mut node = Node4::zeroed();
    for lane in 0..4 {
        if lane < kids.len() {
            let k = &nodes[kids[lane] as usize];
            node.bounds[0][lane] = k.min[0];
            node.bounds[1][lane] = k.max[0];
            node.bounds[2][lane] = k.min[1];
            node.bounds[3][lane] = k.max[1];
            node.bounds[4][lane] = k.min[2];
            node.bounds[5][lane] = k.max[2];
            if k.count == 0 {
                let idx = out.len();
                out.push(Node4::zeroed());
                node.child[lane] = idx as u32;
                node.count[lane] = 0;
                inner(kids[lane], idx);
            } else {
                let (f, c) = (k.left_or_first as usize, k.count as usize);
                node.child[lane] = push_blocks(blocks, &tris[f..f + c]);
                node.count[lane] = k.count;
            }
        } else {
            // Unused lane: any box (it is masked out), no reference.
            node.child[lane] = 0;
            node.count[lane] = EMPTY;
        }
    }
    node
}

/// Collapses the subtree of binary inner node `root` depth-first; its 4-wide root is node 0.
fn collapse_subtree(nodes: &[Bvh2Node], tris: &[TriVerts], root: u32) -> Wide {
    let mut blocks: Vec<Tri4> = Vec::new();
    let mut out: Vec<Node4> = vec![Node4::zeroed()];
    // (binary inner node, output slot)
    let mut stack: Vec<(u32, usize)> = vec![(root, 0)];
    while let Some((bin, slot)) = stack.pop() {
        let node = open_node(nodes, tris, bin, &mut out, &mut blocks, |k, idx| {
            stack.push((k, idx))
        });
        out[slot] = node;
    }
    Wide { nodes: out, blocks }
}

/// Collapse the binary nodes (root inner) into 4-wide nodes (node 0 is the root) and copy
/// the leaves' triangles into SoA blocks. Large trees: the top is opened breadth-first and
/// the subtrees below it are collapsed in parallel, then appended in order.
pub(crate) fn collapse(nodes: &[Bvh2Node], tris: &[TriVerts]) -> Wide {
    collapse_with(nodes, tris, PARALLEL_NODES, PARALLEL_SUBTREES)
}

/// [`collapse`] with its thresholds: serial below `parallel_nodes` binary nodes, else
/// `subtrees` subtrees collapsed in parallel.
fn collapse_with(
    nodes: &[Bvh2Node],
    tris: &[TriVerts],
    parallel_nodes: usize,
    subtrees: usize,
) -> Wide {
    use rayon::prelude::*;
    if nodes.is_empty() || nodes[0].count != 0 {
        return Wide {
            nodes: Vec::new(),
            blocks: Vec::new(),
        };
    }
    if nodes.len() < parallel_nodes {
        return collapse_subtree(nodes, tris, 0);
    }
    let mut blocks: Vec<Tri4> = Vec::new();
    let mut out: Vec<Node4> = vec![Node4::zeroed()];
    let mut pending: std::collections::VecDeque<(u32, usize)> = [(0u32, 0usize)].into();
    while pending.len() < subtrees {
        let Some((bin, slot)) = pending.pop_front() else {
            break;
        };
        let node = open_node(nodes, tris, bin, &mut out, &mut blocks, |k, idx| {
            pending.push_back((k, idx))
        });
        out[slot] = node;
    }
    let pending: Vec<(u32, usize)> = pending.into();
    let subs: Vec<Wide> = pending
        .par_iter()
        .map(|&(bin, _)| collapse_subtree(nodes, tris, bin))
        .collect();
    // Subtree s: its root goes to its slot, its other nodes after the top's and the earlier
    // subtrees', its blocks after theirs.
    let mut node_base = Vec::with_capacity(subs.len());
    let mut block_base = Vec::with_capacity(subs.len());
    let (mut nb, mut bb) = (out.len(), blocks.len());
    for w in &subs {
        node_base.push(nb);
        block_base.push(bb);
        nb += w.nodes.len() - 1;
        bb += w.blocks.len();
    }
    let top_nodes = out.len();
    out.resize(nb, Node4::zeroed());
    blocks.resize(bb, Tri4::zeroed());
    let reloc = |n: &Node4, node_base: usize, block_base: usize| -> Node4 {
        let mut m = *n;
        for lane in 0..4 {
            match m.count[lane] {
                EMPTY => {}
                0 => m.child[lane] = (m.child[lane] as usize - 1 + node_base) as u32,
                _ => m.child[lane] += block_base as u32,
            }
        }
        m
    };
    let (top_out, mut rest) = out.split_at_mut(top_nodes);
    let mut blocks_rest = &mut blocks[block_base.first().copied().unwrap_or(bb)..];
    let mut parts = Vec::with_capacity(subs.len());
    for w in &subs {
        let (n, r) = rest.split_at_mut(w.nodes.len() - 1);
        rest = r;
        let (b, br) = blocks_rest.split_at_mut(w.blocks.len());
        blocks_rest = br;
        parts.push((n, b));
    }
    let roots: Vec<Node4> = subs
        .par_iter()
        .zip(parts.into_par_iter())
        .enumerate()
        .map(|(s, (w, (n, b)))| {
            for (o, src) in n.iter_mut().zip(&w.nodes[1..]) {
                *o = reloc(src, node_base[s], block_base[s]);
            }
            b.copy_from_slice(&w.blocks);
            reloc(&w.nodes[0], node_base[s], block_base[s])
        })
        .collect();
    for (root, &(_, slot)) in roots.iter().zip(&pending) {
        top_out[slot] = *root;
    }
    Wide { nodes: out, blocks }
}

#[derive(Clone, Copy)]
struct Entry {
    child: u32,
    count: u32,
    tnear: f32,
}

/// What the traversal needs.
pub(crate) struct View4<'a> {
    pub nodes: &'a [Node4],
    pub blocks: &'a [Tri4],
    pub scene_abs_max: f32,
}

#[cfg(target_arch = "x86_64")]
mod simd {
    use super::*;
    use std::arch::x86_64::*;

    pub(crate) struct Slab4 {
        o_lo: [__m128; 3],
        o_hi: [__m128; 3],
        inv: [__m128; 3],
        tmin: __m128,
        scale: __m128,
    }

    /// Per-ray constants of the 4-wide triangle prefilter.
    pub(crate) struct Shear4 {
        kx: usize,
        ky: usize,
        kz: usize,
        ox: __m128,
        oy: __m128,
        oz: __m128,
        sx: __m128,
        sy: __m128,
        sz: __m128,
        /// The scalar constants, for the cold lanes (`noisy_hit_t`).
        pre: RayPrecomp,
    }

    impl Shear4 {
        #[inline(always)]
        pub(crate) fn new(p: &RayPrecomp) -> Self {
            unsafe {
                Shear4 {
                    kx: p.kx & 3,
                    ky: p.ky & 3,
                    kz: p.kz & 3,
                    ox: _mm_set1_ps(p.ox),
                    oy: _mm_set1_ps(p.oy),
                    oz: _mm_set1_ps(p.oz),
                    sx: _mm_set1_ps(p.sx),
                    sy: _mm_set1_ps(p.sy),
                    sz: _mm_set1_ps(p.sz),
                    pre: *p,
                }
            }
        }

        /// The whole watertight test on four triangles, with exactly the scalar test's
        /// operations in the same order (SSE `min`/`max`/`div` match the scalar `fmin`/`fmax`
        /// and `/` bit for bit, and no FMA is ever formed), so the result is identical to
        /// [`intersect_tri_core`] lane by lane. Lanes with an exactly-zero edge function are
        /// resolved by the scalar tie-break.
        #[inline(always)]
        pub(crate) fn test(&self, b: &Tri4, tmin: f32, tmax: f32) -> BlockHits {
            unsafe {
                let v = b.v.as_ptr();
                let ld = |vi: usize, k: usize| _mm_load_ps((*v.add(vi))[k].as_ptr());
                let (kx, ky, kz) = (self.kx.min(2), self.ky.min(2), self.kz.min(2));
                let az = _mm_sub_ps(ld(0, kz), self.oz);
                let bz = _mm_sub_ps(ld(1, kz), self.oz);
                let cz = _mm_sub_ps(ld(2, kz), self.oz);
                let ax = _mm_sub_ps(_mm_sub_ps(ld(0, kx), self.ox), _mm_mul_ps(self.sx, az));
                let ay = _mm_sub_ps(_mm_sub_ps(ld(0, ky), self.oy), _mm_mul_ps(self.sy, az));
                let bx = _mm_sub_ps(_mm_sub_ps(ld(1, kx), self.ox), _mm_mul_ps(self.sx, bz));
                let by = _mm_sub_ps(_mm_sub_ps(ld(1, ky), self.oy), _mm_mul_ps(self.sy, bz));
                let cx = _mm_sub_ps(_mm_sub_ps(ld(2, kx), self.ox), _mm_mul_ps(self.sx, cz));
                let cy = _mm_sub_ps(_mm_sub_ps(ld(2, ky), self.oy), _mm_mul_ps(self.sy, cz));
                let (p_cb, p_cb2) = (_mm_mul_ps(cx, by), _mm_mul_ps(cy, bx));
                let (p_ac, p_ac2) = (_mm_mul_ps(ax, cy), _mm_mul_ps(ay, cx));
                let (p_ba, p_ba2) = (_mm_mul_ps(bx, ay), _mm_mul_ps(by, ax));
                let u = _mm_sub_ps(p_cb, p_cb2);
                let v_ = _mm_sub_ps(p_ac, p_ac2);
                let w_ = _mm_sub_ps(p_ba, p_ba2);
                let zero = _mm_setzero_ps();
                let mn = _mm_min_ps(_mm_min_ps(u, v_), w_);
                let mx = _mm_max_ps(_mm_max_ps(u, v_), w_);
                let mixed = _mm_and_ps(_mm_cmplt_ps(mn, zero), _mm_cmpgt_ps(mx, zero));
                let det = _mm_add_ps(_mm_add_ps(u, v_), w_);
                let ok = _mm_andnot_ps(mixed, _mm_cmpneq_ps(det, zero));
                if _mm_movemask_ps(ok) == 0 {
                    return BlockHits::NONE;
                }
                // t = (u*(sz*az) + v*(sz*bz) + w*(sz*cz)) / det, range [tmin, min(tmax, MAX)].
                let ts = _mm_add_ps(
                    _mm_add_ps(
                        _mm_mul_ps(u, _mm_mul_ps(self.sz, az)),
                        _mm_mul_ps(v_, _mm_mul_ps(self.sz, bz)),
                    ),
                    _mm_mul_ps(w_, _mm_mul_ps(self.sz, cz)),
                );
                let t = _mm_div_ps(ts, det);
                // Noise-level projections (crate::triangle, "Edge-on crossings").
                let abs = |x: __m128| _mm_andnot_ps(_mm_set1_ps(-0.0), x);
                let zmax = _mm_max_ps(_mm_max_ps(abs(az), abs(bz)), abs(cz));
                let sum = _mm_add_ps(
                    _mm_add_ps(_mm_add_ps(abs(ax), abs(ay)), _mm_add_ps(abs(bx), abs(by))),
                    _mm_add_ps(abs(cx), abs(cy)),
                );
                let prods = _mm_add_ps(
                    _mm_add_ps(
                        _mm_add_ps(abs(p_cb), abs(p_cb2)),
                        _mm_add_ps(abs(p_ac), abs(p_ac2)),
                    ),
                    _mm_add_ps(abs(p_ba), abs(p_ba2)),
                );
                let thr = _mm_mul_ps(
                    _mm_set1_ps(crate::triangle::NOISE_U),
                    _mm_add_ps(
                        _mm_mul_ps(_mm_mul_ps(_mm_set1_ps(8.0), _mm_add_ps(zmax, sum)), sum),
                        _mm_mul_ps(_mm_set1_ps(4.0), prods),
                    ),
                );
                let noisy = _mm_and_ps(ok, _mm_cmple_ps(abs(det), thr));
                // t in [tmin, min(tmax, MAX)] (noisy lanes: after clamping, below).
                let inr = _mm_and_ps(
                    _mm_and_ps(
                        _mm_cmpge_ps(t, _mm_set1_ps(tmin)),
                        _mm_cmple_ps(t, _mm_set1_ps(tmax)),
                    ),
                    _mm_cmple_ps(t, _mm_set1_ps(f32::MAX)),
                );
                let noisy_m = _mm_movemask_ps(noisy) as u32;
                let mut okm = _mm_movemask_ps(_mm_and_ps(ok, inr)) as u32 & !noisy_m;
                if okm | noisy_m == 0 {
                    return BlockHits::NONE;
                }
                let st = |x: __m128| {
                    let mut a = [0.0f32; 4];
                    _mm_storeu_ps(a.as_mut_ptr(), x);
                    a
                };
                let mut tt = st(t);
                let mut m = noisy_m;
                while m != 0 {
                    let l = m.trailing_zeros() as usize;
                    m &= m - 1;
                    let [va, vb, vc] = b.lane(l);
                    if let Some(tc) = crate::triangle::noisy_hit_t(&self.pre, &va, &vb, &vc, tt[l])
                    {
                        if tc >= tmin && tc <= tmax && tc <= f32::MAX {
                            tt[l] = tc;
                            okm |= 1 << l;
                        }
                    }
                }
                if okm == 0 {
                    return BlockHits::NONE;
                }
                let zr = _mm_or_ps(
                    _mm_or_ps(_mm_cmpeq_ps(u, zero), _mm_cmpeq_ps(v_, zero)),
                    _mm_cmpeq_ps(w_, zero),
                );
                let zm = okm & _mm_movemask_ps(zr) as u32;
                let mut accept = okm & !zm;
                if zm != 0 {
                    let (uu, vv, ww, dd) = (st(u), st(v_), st(w_), st(det));
                    let (sax, say, sbx, sby, scx, scy) =
                        (st(ax), st(ay), st(bx), st(by), st(cx), st(cy));
                    let mut m = zm;
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        let s6 = [sax[l], say[l], sbx[l], sby[l], scx[l], scy[l]];
                        if crate::triangle::zero_edge_accept(dd[l], uu[l], vv[l], ww[l], s6) {
                            accept |= 1 << l;
                        }
                    }
                }
                BlockHits {
                    mask: accept,
                    t: tt,
                    u: st(_mm_div_ps(v_, det)),
                    v: st(_mm_div_ps(w_, det)),
                }
            }
        }
    }

    impl Slab4 {
        #[inline(always)]
        pub(crate) fn new(ray: &Ray, scene_abs_max: f32) -> Self {
            let delta = box_dilation(ray, scene_abs_max);
            let (lo, hi) = (ray.origin + delta, ray.origin - delta);
            // SAFETY: SSE2 is part of the x86_64 baseline.
            unsafe {
                let d = _mm_add_ps(
                    _mm_setr_ps(ray.dir.x, ray.dir.y, ray.dir.z, 1.0),
                    _mm_setzero_ps(),
                );
                let inv = _mm_div_ps(_mm_set1_ps(1.0), d);
                let mut iv = [0.0f32; 4];
                _mm_storeu_ps(iv.as_mut_ptr(), inv);
                Slab4 {
                    o_lo: [_mm_set1_ps(lo.x), _mm_set1_ps(lo.y), _mm_set1_ps(lo.z)],
                    o_hi: [_mm_set1_ps(hi.x), _mm_set1_ps(hi.y), _mm_set1_ps(hi.z)],
                    inv: [_mm_set1_ps(iv[0]), _mm_set1_ps(iv[1]), _mm_set1_ps(iv[2])],
                    tmin: _mm_set1_ps(ray.tmin),
                    scale: _mm_set1_ps(super::super::traverse::SLAB_TFAR_SCALE),
                }
            }
        }

        /// Lane mask of hit boxes and their entry distances.
        #[inline(always)]
        pub(crate) fn test(&self, n: &Node4, tmax: f32) -> (u32, [f32; 4]) {
            unsafe {
                let b = n.bounds.as_ptr() as *const f32;
                let mut tn = self.tmin;
                let mut tf = _mm_set1_ps(tmax);
                for k in 0..3 {
                    let lo = _mm_load_ps(b.add(8 * k));
                    let hi = _mm_load_ps(b.add(8 * k + 4));
                    let t0 = _mm_mul_ps(_mm_sub_ps(lo, self.o_lo[k]), self.inv[k]);
                    let t1 = _mm_mul_ps(_mm_sub_ps(hi, self.o_hi[k]), self.inv[k]);
                    let near = _mm_min_ps(t1, t0); // NaN -> t0
                    let far = _mm_max_ps(t0, t1); // NaN -> t1
                    tn = _mm_max_ps(near, tn); // NaN -> previous
                    tf = _mm_min_ps(_mm_mul_ps(far, self.scale), tf); // NaN -> previous
                }
                let hit = _mm_movemask_ps(_mm_cmple_ps(tn, tf)) as u32;
                // EMPTY = u32::MAX is the only count with the sign bit set.
                let empty = _mm_movemask_ps(_mm_load_ps(n.count.as_ptr() as *const f32)) as u32;
                let mut t = [0.0f32; 4];
                _mm_storeu_ps(t.as_mut_ptr(), tn);
                (hit & !empty, t)
            }
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod simd {
    use super::*;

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

    pub(crate) struct Shear4;

    impl Shear4 {
        pub(crate) fn new(_p: &RayPrecomp) -> Self {
            Shear4
        }
        /// No prefilter: every real lane goes to the scalar test.
        pub(crate) fn candidates(&self, b: &Tri4) -> u32 {
            (0..4)
                .filter(|&l| b.prim[l] != u32::MAX)
                .fold(0, |m, l| m | (1 << l))
        }
    }

    pub(crate) struct Slab4 {
        o_lo: [f32; 3],
        o_hi: [f32; 3],
        inv: [f32; 3],
        tmin: f32,
    }

    impl Slab4 {
        pub(crate) fn new(ray: &Ray, scene_abs_max: f32) -> Self {
            let delta = box_dilation(ray, scene_abs_max);
            let inv = glam::Vec3::ONE / (ray.dir + glam::Vec3::ZERO);
            Slab4 {
                o_lo: (ray.origin + delta).to_array(),
                o_hi: (ray.origin - delta).to_array(),
                inv: inv.to_array(),
                tmin: ray.tmin,
            }
        }

        pub(crate) fn test(&self, n: &Node4, tmax: f32) -> (u32, [f32; 4]) {
            let mut mask = 0;
            let mut out = [0.0; 4];
            for lane in 0..4 {
                let mut tn = self.tmin;
                let mut tf = tmax;
                for k in 0..3 {
                    let t0 = (n.bounds[2 * k][lane] - self.o_lo[k]) * self.inv[k];
                    let t1 = (n.bounds[2 * k + 1][lane] - self.o_hi[k]) * self.inv[k];
                    tn = mx(mn(t1, t0), tn);
                    tf = mn(mx(t0, t1) * super::super::traverse::SLAB_TFAR_SCALE, tf);
                }
                out[lane] = tn;
                if tn <= tf && n.count[lane] != EMPTY {
                    mask |= 1 << lane;
                }
            }
            (mask, out)
        }
    }
}

use simd::{Shear4, Slab4};

/// Closest hit (ANY = false) or any hit (ANY = true). Requires a non-empty `view.nodes`.
///
/// One loop over "current entries": an inner entry is tested (4 boxes at once) and continues
/// with its nearest hit child, pushing the others farthest first; a leaf entry is intersected;
/// then the next entry whose entry distance does not exceed the closest hit is popped.
#[inline(always)]
pub(crate) fn traverse4<const ANY: bool, const COUNT: bool>(
    view: &View4<'_>,
    ray: &Ray,
    counters: &mut TraversalCounters,
) -> Hit {
    let pre = RayPrecomp::new(ray);
    let mut best = Hit::miss();
    if !pre.is_valid() {
        return best;
    }
    let slab = Slab4::new(ray, view.scene_abs_max);
    let shear = Shear4::new(&pre);
    let tmin = ray.tmin;
    let mut tmax = ray.tmax;

    const STACK: usize = 3 * MAX_DEPTH as usize + 1;
    let mut stack: [MaybeUninit<Entry>; STACK] = [const { MaybeUninit::uninit() }; STACK];
    let mut sp = 0usize;
    macro_rules! push {
        ($e:expr) => {{
            debug_assert!(sp < STACK);
            // SAFETY: at most 3 pushes per level, depth <= MAX_DEPTH.
            unsafe { stack.get_unchecked_mut(sp).write($e) };
            sp += 1;
        }};
    }

    let mut cur = Entry {
        child: 0,
        count: 0,
        tnear: tmin,
    };
    loop {
        if cur.count == 0 {
            debug_assert!((cur.child as usize) < view.nodes.len());
            // SAFETY: child indices come from `collapse`.
            let node = unsafe { view.nodes.get_unchecked(cur.child as usize) };
            let (mask, tn) = slab.test(node, tmax);
            if COUNT {
                counters.node_visits += node.count.iter().filter(|&&c| c != EMPTY).count() as u64;
            }
            if mask != 0 {
                let entry = |i: usize| Entry {
                    child: node.child[i],
                    count: node.count[i],
                    tnear: tn[i],
                };
                let i0 = mask.trailing_zeros() as usize;
                let rest = mask & (mask - 1);
                if rest == 0 {
                    cur = entry(i0);
                    continue;
                }
                if ANY {
                    // Any hit: order does not matter; push the others as they come.
                    let mut m = rest;
                    while m != 0 {
                        let i = m.trailing_zeros() as usize;
                        m &= m - 1;
                        push!(entry(i));
                    }
                    cur = entry(i0);
                    continue;
                }
                if rest & (rest - 1) == 0 {
                    let i1 = rest.trailing_zeros() as usize;
                    let (n, f) = if tn[i1] < tn[i0] { (i1, i0) } else { (i0, i1) };
                    push!(entry(f));
                    cur = entry(n);
                    continue;
                }
                // Three or four: insertion sort by entry distance, push all but the nearest,
                // farthest first.
                let mut order = [0usize; 4];
                let mut n = 0;
                let mut m = mask;
                while m != 0 {
                    let i = m.trailing_zeros() as usize;
                    m &= m - 1;
                    let mut j = n;
                    while j > 0 && tn[order[j - 1]] > tn[i] {
                        order[j] = order[j - 1];
                        j -= 1;
                    }
                    order[j] = i;
                    n += 1;
                }
                for j in (1..n).rev() {
                    push!(entry(order[j]));
                }
                cur = entry(order[0]);
                continue;
            }
        } else {
            let (first, count) = (cur.child as usize, cur.count as usize);
            let nblocks = count.div_ceil(4);
            debug_assert!(first + nblocks <= view.blocks.len());
            // SAFETY: leaf ranges come from `collapse`.
            let blocks = unsafe { view.blocks.get_unchecked(first..first + nblocks) };
            if COUNT {
                counters.triangle_tests += count as u64;
            }
            for b in blocks {
                let r = shear.test(b, tmin, tmax);
                let mut m = r.mask;
                while m != 0 {
                    let l = m.trailing_zeros() as usize;
                    m &= m - 1;
                    let (t, prim) = (r.t[l], b.prim[l]);
                    if ANY {
                        return Hit {
                            t,
                            prim,
                            u: r.u[l],
                            v: r.v[l],
                        };
                    }
                    if Hit::is_better(t, prim, best.t, best.prim) {
                        best = Hit {
                            t,
                            prim,
                            u: r.u[l],
                            v: r.v[l],
                        };
                        tmax = t;
                    }
                }
            }
        }
        // Pop the next entry that can still hold a hit at t <= tmax.
        loop {
            if sp == 0 {
                return best;
            }
            sp -= 1;
            // SAFETY: entries below sp were written.
            let e = unsafe { stack.get_unchecked(sp).assume_init() };
            if e.tnear <= tmax {
                cur = e;
                break;
            }
        }
    }
}

/// Whether the AVX2 build of the 4-wide traversal is used: CPU support detected at run time
/// (checked once), unless the crate is built with the `baseline-traversal` feature (to time
/// the x86-64 baseline build against it).
#[cfg(all(target_arch = "x86_64", not(feature = "baseline-traversal")))]
pub fn uses_avx2() -> bool {
    use std::sync::atomic::{AtomicU8, Ordering};
    static STATE: AtomicU8 = AtomicU8::new(0);
    match STATE.load(Ordering::Relaxed) {
        1 => false,
        2 => true,
        _ => {
            let yes = std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("bmi1")
                && std::arch::is_x86_feature_detected!("bmi2")
                && std::arch::is_x86_feature_detected!("popcnt")
                && std::arch::is_x86_feature_detected!("lzcnt");
            STATE.store(if yes { 2 } else { 1 }, Ordering::Relaxed);
            yes
        }
    }
}

#[cfg(any(not(target_arch = "x86_64"), feature = "baseline-traversal"))]
pub fn uses_avx2() -> bool {
    false
}

/// [`traverse4`] compiled for AVX2 (VEX encoding, BMI) when [`uses_avx2`], else for the
/// x86-64 baseline. Same operations either way (Rust never contracts `a*b+c` into an FMA, and
/// no FMA feature is enabled), so the results are bit-identical.
#[inline(always)]
pub(crate) fn traverse4_dispatch<const ANY: bool, const COUNT: bool>(
    view: &View4<'_>,
    ray: &Ray,
    counters: &mut TraversalCounters,
) -> Hit {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2,bmi1,bmi2,popcnt,lzcnt")]
        unsafe fn avx2<const ANY: bool, const COUNT: bool>(
            view: &View4<'_>,
            ray: &Ray,
            counters: &mut TraversalCounters,
        ) -> Hit {
            traverse4::<ANY, COUNT>(view, ray, counters)
        }
        if uses_avx2() {
            // SAFETY: the features were detected at run time.
            return unsafe { avx2::<ANY, COUNT>(view, ray, counters) };
        }
    }
    traverse4::<ANY, COUNT>(view, ray, counters)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Bvh2, Bvh2Quality, Vec3};

    /// The parallel collapse (its top opened breadth-first, the subtrees appended) lays the
    /// nodes out differently from the serial one but holds the same nodes: every ray gets
    /// the same hit from both.
    #[test]
    fn parallel_collapse_gives_the_serial_hits() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for i in 0..6000u32 {
            let c = Vec3::new(next(), next(), next()) * 10.0;
            for _ in 0..3 {
                positions.push(c + Vec3::new(next(), next(), next()) * 0.3);
            }
            triangles.push([3 * i, 3 * i + 1, 3 * i + 2]);
        }
        let bvh = Bvh2::build(Bvh2Quality::Fast, &positions, &triangles).unwrap();
        let (nodes, tris) = (bvh.nodes(), bvh.tris());
        let serial = collapse_with(nodes, tris, usize::MAX, 1);
        let parallel = collapse_with(nodes, tris, 0, 16);
        assert_eq!(serial.nodes.len(), parallel.nodes.len());
        assert_eq!(serial.blocks.len(), parallel.blocks.len());
        fn view(w: &Wide, scene_abs_max: f32) -> View4<'_> {
            View4 {
                nodes: &w.nodes,
                blocks: &w.blocks,
                scene_abs_max,
            }
        }
        let m = bvh.scene_abs_max();
        let (vs, vp) = (view(&serial, m), view(&parallel, m));
        let mut hits = 0;
        for _ in 0..4000 {
            let o = Vec3::new(next(), next(), next()) * 12.0 - 1.0;
            let d = Vec3::new(next(), next(), next()) * 2.0 - 1.0;
            let ray = Ray::new(o, d);
            let mut c = TraversalCounters::default();
            let a = traverse4_dispatch::<false, false>(&vs, &ray, &mut c);
            let b = traverse4_dispatch::<false, false>(&vp, &ray, &mut c);
            assert_eq!(a, b, "{ray:?}");
            let oa = traverse4_dispatch::<true, false>(&vs, &ray, &mut c).is_hit();
            let ob = traverse4_dispatch::<true, false>(&vp, &ray, &mut c).is_hit();
            assert_eq!(oa, ob, "{ray:?}");
            hits += a.is_hit() as usize;
        }
        assert!(hits > 100, "{hits} hits");
    }
}
