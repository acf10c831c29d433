//! SAH kd-tree construction in O(N log N) (Wald & Havran, "On building fast kd-trees for ray
//! tracing, and on doing that in O(N log N)", RT 2006).
//!
//! * Each node holds three event lists (one per axis), sorted once at the root by
//!   `(position, type)` with `end < planar < start`. A triangle whose box is flat on an axis
//!   gives one *planar* event there, others a *start* and an *end* event.
//! * The sweep over an axis visits every candidate plane once with the running counts
//!   `N_L`, `N_P` (triangles lying in the plane), `N_R`, and evaluates
//!   `C = λ·(K_T + K_I·(P_L·N_L + P_R·N_R))` twice, with the planar triangles on the left and on
//!   the right (the *side* rule: the cheaper side keeps them); `λ = 1 - empty_bonus` when one
//!   side is empty (empty-space bonus), else 1. A node becomes a leaf when the best split
//!   costs at least `K_I·N`, or at the depth bound `8 + 1.3·log2 N`; a split duplicating
//!   more than half the node's triangles is not a candidate (see
//!   [`KdBuildParams::max_duplication`]).
//! * Classify-and-split without re-sorting: each triangle is marked left, right or both from
//!   the split axis' events; the three lists are then partitioned in order (a stable filter
//!   keeps them sorted). With *perfect splits* the triangles marked "both" are clipped to each
//!   child cell ([`super::clip`]); their new events (few: O(√N) per level) are sorted and
//!   merged into the filtered lists.
//! * Flat cells: a plane on the cell boundary is a candidate only when it separates triangles
//!   (the flat side receives the planar triangles and the other side loses them); a split that
//!   leaves a child identical to its parent (same cell, same triangles) is never taken, so the
//!   recursion always progresses.

use super::clip::{clipped_bounds, Aabb};
use super::layout::KdNode;

/// Builder settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KdBuildParams {
    /// Clip straddling triangles to the child cells ("perfect splits").
    pub perfect_splits: bool,
    /// Cost of one traversal step (`K_T`; Wald & Havran use 15).
    pub cost_traversal: f32,
    /// Cost of one triangle test (`K_I`; Wald & Havran use 20).
    pub cost_intersect: f32,
    /// Fraction of the cost forgiven when one side of the split is empty (0.2 → λ = 0.8).
    pub empty_bonus: f32,
    /// Duplication guard: a split is taken only if the children hold at most
    /// `max(max_duplication·N, N + 2)` triangle references together. Not in the paper, whose
    /// SAH keeps splitting heavily overlapping geometry (a thousand overlapping coplanar
    /// triangles) down to the depth bound, each split shaving off a few triangles and
    /// doubling the rest: exponential memory for a tiny gain. `f32::INFINITY` turns it off.
    pub max_duplication: f32,
}

impl Default for KdBuildParams {
    fn default() -> Self {
        KdBuildParams {
            perfect_splits: false,
            cost_traversal: 15.0,
            cost_intersect: 20.0,
            empty_bonus: 0.2,
            max_duplication: 1.5,
        }
    }
}

/// Depth bound for `n` triangles: `8 + 1.3·log2 n` (rounded), and never above
/// [`super::KD_MAX_DEPTH`] (the traversal stack size).
pub fn depth_bound(n: usize) -> u32 {
    let d = 8.0 + 1.3 * (n.max(1) as f64).log2();
    (d.round() as u32).min(super::KD_MAX_DEPTH)
}

const END: u32 = 0;
const PLANAR: u32 = 1;
const START: u32 = 2;

/// One event: a plane position on one axis, the triangle and the event type packed as
/// `tri << 2 | type`.
#[derive(Clone, Copy, Debug)]
struct Event {
    pos: f32,
    code: u32,
}

impl Event {
    #[inline(always)]
    fn tri(&self) -> u32 {
        self.code >> 2
    }
    #[inline(always)]
    fn kind(&self) -> u32 {
        self.code & 3
    }
    /// Sort key `(position, type)`: the f32 bits made monotone, then the type.
    #[inline(always)]
    fn key(&self) -> u64 {
        let b = self.pos.to_bits();
        let ord = if b >> 31 == 1 { !b } else { b | 0x8000_0000 };
        ((ord as u64) << 2) | self.kind() as u64
    }
}

type Events = [Vec<Event>; 3];

fn push_events(tri: u32, b: &Aabb, out: &mut Events) {
    for (k, list) in out.iter_mut().enumerate() {
        // `+ 0.0`: -0 and +0 are the same plane and must sort together.
        let (lo, hi) = (b.min[k] + 0.0, b.max[k] + 0.0);
        if lo == hi {
            list.push(Event {
                pos: lo,
                code: tri << 2 | PLANAR,
            });
        } else {
            list.push(Event {
                pos: lo,
                code: tri << 2 | START,
            });
            list.push(Event {
                pos: hi,
                code: tri << 2 | END,
            });
        }
    }
}

fn sort_events(ev: &mut Events) {
    for list in ev.iter_mut() {
        list.sort_unstable_by_key(Event::key);
    }
}

fn merge(a: Vec<Event>, b: Vec<Event>) -> Vec<Event> {
    if b.is_empty() {
        return a;
    }
    let mut out = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if a[i].key() <= b[j].key() {
            out.push(a[i]);
            i += 1;
        } else {
            out.push(b[j]);
            j += 1;
        }
    }
    out.extend_from_slice(&a[i..]);
    out.extend_from_slice(&b[j..]);
    out
}

/// The chosen plane.
#[derive(Clone, Copy, Debug)]
struct Split {
    cost: f64,
    axis: usize,
    pos: f32,
    planar_left: bool,
}

/// What the builder produced (flattened depth-first: the below child follows its parent).
pub(crate) struct Built {
    pub nodes: Vec<KdNode>,
    pub leaf_prims: Vec<u32>,
    pub bounds: Aabb,
    pub leaves: usize,
    pub empty_leaves: usize,
    pub max_depth: u32,
    pub depth_limit: u32,
    /// `Σ_inner A/A_root + Σ_leaf A/A_root·N` (the [`crate::AccelStats`] convention).
    pub sah_cost: f64,
}

const LEFT: u8 = 1;
const RIGHT: u8 = 2;
const BOTH: u8 = 3;

struct Builder<'a> {
    tris: &'a [[[f32; 3]; 3]],
    p: KdBuildParams,
    side: Vec<u8>,
    out: Built,
    root_area: f64,
}

/// Build over triangles given by their vertices (input order = prim index).
pub(crate) fn build(tris: &[[[f32; 3]; 3]], p: KdBuildParams) -> Built {
    let mut bounds = Aabb::EMPTY;
    let mut ev: Events = std::array::from_fn(|_| Vec::with_capacity(2 * tris.len()));
    for (i, t) in tris.iter().enumerate() {
        let b = Aabb::of_triangle(t);
        bounds = bounds.union(&b);
        push_events(i as u32, &b, &mut ev);
    }
    sort_events(&mut ev);
    let depth_limit = depth_bound(tris.len());
    let mut b = Builder {
        tris,
        p,
        side: vec![0; tris.len()],
        out: Built {
            nodes: Vec::new(),
            leaf_prims: Vec::new(),
            bounds,
            leaves: 0,
            empty_leaves: 0,
            max_depth: 0,
            depth_limit,
            sah_cost: 0.0,
        },
        root_area: bounds.area(),
    };
    if tris.is_empty() {
        b.out.bounds = Aabb {
            min: [0.0; 3],
            max: [0.0; 3],
        };
        b.leaf(&b.out.bounds.clone(), &ev, 0, 0);
    } else {
        b.node(bounds, ev, tris.len(), 0);
    }
    b.out
}

impl Builder<'_> {
    fn area_ratio(&self, cell: &Aabb) -> f64 {
        if self.root_area > 0.0 {
            cell.area() / self.root_area
        } else {
            1.0
        }
    }

    fn leaf(&mut self, cell: &Aabb, ev: &Events, n: usize, depth: u32) {
        let first = self.out.leaf_prims.len();
        // Axis 0 lists every triangle once as a start or planar event.
        self.out
            .leaf_prims
            .extend(ev[0].iter().filter(|e| e.kind() != END).map(|e| e.tri()));
        self.out.leaf_prims[first..].sort_unstable();
        debug_assert_eq!(self.out.leaf_prims.len() - first, n);
        self.out.nodes.push(KdNode::leaf(first as u32, n as u32));
        self.out.leaves += 1;
        self.out.empty_leaves += (n == 0) as usize;
        self.out.max_depth = self.out.max_depth.max(depth);
        self.out.sah_cost += self.area_ratio(cell) * n as f64;
    }

    fn node(&mut self, cell: Aabb, ev: Events, n: usize, depth: u32) {
        let split = if n == 0 || depth >= self.out.depth_limit {
            None
        } else {
            self.find_split(&cell, &ev, n)
        };
        let Some(s) = split else {
            return self.leaf(&cell, &ev, n, depth);
        };
        let (lc, rc) = cell.split(s.axis, s.pos);
        let (l_ev, r_ev, nl, nr) = self.classify_and_split(&ev, &s, &lc, &rc);
        drop(ev);
        let me = self.out.nodes.len();
        self.out.nodes.push(KdNode::default());
        self.out.sah_cost += self.area_ratio(&cell);
        self.node(lc, l_ev, nl, depth + 1);
        let above = self.out.nodes.len() as u32;
        self.out.nodes[me] = KdNode::inner(s.axis as u32, s.pos, above);
        self.node(rc, r_ev, nr, depth + 1);
    }

    /// The cheapest valid plane, or `None` when no split beats a leaf.
    fn find_split(&self, cell: &Aabb, ev: &Events, n: usize) -> Option<Split> {
        let area = cell.area();
        // A NaN area is no cell to split either.
        if area.is_nan() || area <= 0.0 {
            return None;
        }
        let (kt, ki) = (self.p.cost_traversal as f64, self.p.cost_intersect as f64);
        let bonus = 1.0 - self.p.empty_bonus as f64;
        let ref_limit = (self.p.max_duplication as f64 * n as f64).max(n as f64 + 2.0);
        let mut best: Option<Split> = None;
        for (k, list) in ev.iter().enumerate() {
            let (mut nl, mut nr) = (0usize, n);
            let mut i = 0;
            while i < list.len() {
                let pos = list[i].pos;
                let (mut pe, mut pp, mut ps) = (0usize, 0usize, 0usize);
                while i < list.len() && list[i].pos == pos && list[i].kind() == END {
                    pe += 1;
                    i += 1;
                }
                while i < list.len() && list[i].pos == pos && list[i].kind() == PLANAR {
                    pp += 1;
                    i += 1;
                }
                while i < list.len() && list[i].pos == pos && list[i].kind() == START {
                    ps += 1;
                    i += 1;
                }
                let np = pp;
                nr -= pp + pe;
                if cell.min[k] <= pos && pos <= cell.max[k] {
                    let (l, r) = cell.split(k, pos);
                    let (pl, pr) = (l.area() / area, r.area() / area);
                    let left_same = pos == cell.max[k];
                    let right_same = pos == cell.min[k];
                    for planar_left in [true, false] {
                        let (cl, cr) = if planar_left {
                            (nl + np, nr)
                        } else {
                            (nl, nr + np)
                        };
                        if (left_same && cl >= n) || (right_same && cr >= n) {
                            continue; // a child would equal its parent
                        }
                        if (cl + cr) as f64 > ref_limit {
                            continue;
                        }
                        let lambda = if cl == 0 || cr == 0 { bonus } else { 1.0 };
                        let cost = lambda * (kt + ki * (pl * cl as f64 + pr * cr as f64));
                        if best.is_none_or(|b| cost < b.cost) {
                            best = Some(Split {
                                cost,
                                axis: k,
                                pos,
                                planar_left,
                            });
                        }
                    }
                }
                nl += ps + pp;
            }
        }
        best.filter(|b| b.cost < ki * n as f64)
    }

    /// Mark every triangle left/right/both from the split axis' events, then partition the
    /// three lists in order (clipping the "both" triangles to the children with perfect
    /// splits). Returns the children's events and triangle counts.
    fn classify_and_split(
        &mut self,
        ev: &Events,
        s: &Split,
        lc: &Aabb,
        rc: &Aabb,
    ) -> (Events, Events, usize, usize) {
        for e in &ev[s.axis] {
            self.side[e.tri() as usize] = BOTH;
        }
        for e in &ev[s.axis] {
            let t = e.tri() as usize;
            match e.kind() {
                END if e.pos <= s.pos => self.side[t] = LEFT,
                START if e.pos >= s.pos => self.side[t] = RIGHT,
                PLANAR => {
                    self.side[t] = if e.pos < s.pos || (e.pos == s.pos && s.planar_left) {
                        LEFT
                    } else {
                        RIGHT
                    }
                }
                _ => {}
            }
        }
        let mut l: Events = Default::default();
        let mut r: Events = Default::default();
        let clip = self.p.perfect_splits;
        for k in 0..3 {
            for e in &ev[k] {
                match self.side[e.tri() as usize] {
                    LEFT => l[k].push(*e),
                    RIGHT => r[k].push(*e),
                    _ if !clip => {
                        l[k].push(*e);
                        r[k].push(*e);
                    }
                    _ => {}
                }
            }
        }
        let mut nl = l[0].iter().filter(|e| e.kind() != END).count();
        let mut nr = r[0].iter().filter(|e| e.kind() != END).count();
        if clip {
            let mut new_l: Events = Default::default();
            let mut new_r: Events = Default::default();
            for e in ev[0].iter().filter(|e| e.kind() != END) {
                let t = e.tri();
                if self.side[t as usize] != BOTH {
                    continue;
                }
                let v = &self.tris[t as usize];
                let (mut bl, mut br) = (clipped_bounds(v, lc), clipped_bounds(v, rc));
                if bl.is_none() && br.is_none() {
                    // It straddles the plane yet clips to nothing on both sides: rounding at
                    // the extreme. Keep it on both sides with its box cut to each cell.
                    let tb = Aabb::of_triangle(v);
                    (bl, br) = (tb.intersect(lc), tb.intersect(rc));
                }
                if let Some(b) = bl {
                    push_events(t, &b, &mut new_l);
                    nl += 1;
                }
                if let Some(b) = br {
                    push_events(t, &b, &mut new_r);
                    nr += 1;
                }
            }
            sort_events(&mut new_l);
            sort_events(&mut new_r);
            let [a0, a1, a2] = new_l;
            let [b0, b1, b2] = new_r;
            let [l0, l1, l2] = l;
            let [r0, r1, r2] = r;
            l = [merge(l0, a0), merge(l1, a1), merge(l2, a2)];
            r = [merge(r0, b0), merge(r1, b1), merge(r2, b2)];
        }
        (l, r, nl, nr)
    }
}
