//! Neighbour clamping: no record's validity radius may exceed a neighbour's by more than
//! their distance, Rᵢ ≤ Rⱼ + |pᵢ − pⱼ| for every pair (Křivánek et al. 2006), so a small
//! record (near a crease) is never swamped by a large one beside it.

use glam::Vec3;
use rayon::prelude::*;

use super::record::Record;

/// One pass Rᵢ ← minⱼ (Rⱼ + |pᵢ − pⱼ|) over the current radii is the fixed point: a chain
/// i ← j ← k is never tighter than k directly (triangle inequality), so afterwards every
/// pair satisfies the invariant.
///
/// The minimum is found by branch and bound in a k-d tree of the positions whose nodes
/// know their smallest radius: a node none of whose records can beat the current Rᵢ is
/// skipped. A grid (even one searched in growing rings) must pick one cell size, and with
/// radii spanning decades either the small records wade through crowded cells or the large
/// ones through thousands of empty ones; the tree's bound adapts to both.
pub fn clamp_neighbours(records: &mut [Record]) {
    let n = records.len();
    if n < 2 {
        return;
    }
    let tree = PointTree::new(records);
    // In tree order, so neighbouring queries walk the same nodes.
    let new_r: Vec<f32> = tree
        .points
        .par_iter()
        .map(|pt| tree.min_reach(pt.position, pt.radius))
        .collect();
    for (pt, r) in tree.points.iter().zip(new_r) {
        records[pt.index as usize].set_radius(r);
    }
}

/// The first pair (i, j) that breaks Rᵢ ≤ Rⱼ + |pᵢ − pⱼ| (with a relative float
/// tolerance), by brute force over all pairs: the tests' check.
pub fn invariant_violation(records: &[Record]) -> Option<(usize, usize)> {
    for (i, a) in records.iter().enumerate() {
        for (j, b) in records.iter().enumerate() {
            let d = (a.position() - b.position()).length();
            let bound = b.radius() + d;
            if a.radius() > bound * (1.0 + 1e-5) + 1e-12 {
                return Some((i, j));
            }
        }
    }
    None
}

/// A record as the tree stores it, in tree order.
#[derive(Clone, Copy)]
struct Point {
    position: Vec3,
    radius: f32,
    index: u32,
}

/// Bounds of a subtree: its points' box and smallest radius.
#[derive(Clone, Copy)]
struct Bounds {
    lo: Vec3,
    hi: Vec3,
    min_radius: f32,
}

/// Points at most in a leaf.
const LEAF: usize = 16;

/// A balanced k-d tree over the record positions, stored implicitly: node k covers a range
/// of `points`, split at its middle, with children 2k+1 and 2k+2 (so only bounds are kept).
struct PointTree {
    points: Vec<Point>,
    nodes: Vec<Bounds>,
}

impl PointTree {
    fn new(records: &[Record]) -> PointTree {
        let mut points: Vec<Point> = records
            .iter()
            .enumerate()
            .map(|(i, r)| Point {
                position: r.position(),
                radius: r.radius(),
                index: i as u32,
            })
            .collect();
        let mut leaves = 1usize;
        while points.len().div_ceil(leaves) > LEAF {
            leaves *= 2;
        }
        let empty = Bounds {
            lo: Vec3::ZERO,
            hi: Vec3::ZERO,
            min_radius: 0.0,
        };
        let mut nodes = vec![empty; 2 * leaves - 1];
        // Top down, one level at a time: the nodes of a level own disjoint ranges of
        // `points`, so each level's bounds and splits run in parallel.
        let mut level: Vec<(usize, &mut [Point])> = vec![(0, &mut points[..])];
        while !level.is_empty() {
            let bounds: Vec<Bounds> = level
                .par_iter_mut()
                .with_min_len(16)
                .map(|(_, pts)| split(pts))
                .collect();
            let mut next = Vec::with_capacity(2 * level.len());
            for ((node, pts), b) in level.into_iter().zip(bounds) {
                nodes[node] = b;
                if pts.len() > LEAF {
                    let (left, right) = pts.split_at_mut(pts.len() / 2);
                    next.push((2 * node + 1, left));
                    next.push((2 * node + 2, right));
                }
            }
            level = next;
        }
        PointTree { points, nodes }
    }

    /// minⱼ (Rⱼ + |p − pⱼ|), starting from r (record i's own term, Rᵢ + 0): the same f32
    /// expression per candidate as a scan over all j, so the same bits.
    fn min_reach(&self, p: Vec3, mut r: f32) -> f32 {
        // (bound, node, first point, end); depth ≤ log₂(n/LEAF)+1 so a small stack does.
        let mut stack = [(0f32, 0u32, 0u32, 0u32); 64];
        let mut top = 0usize;
        let (mut node, mut lo, mut hi) = (0u32, 0u32, self.points.len() as u32);
        let mut bound = self.bound(0, p);
        loop {
            // r only shrinks, so a bound computed earlier still decides; a NaN bound (from
            // infinities) prunes nothing.
            let pruned = bound >= r;
            if !pruned {
                if (hi - lo) as usize <= LEAF {
                    for q in &self.points[lo as usize..hi as usize] {
                        let cand = q.radius + (p - q.position).length();
                        if cand < r {
                            r = cand;
                        }
                    }
                } else {
                    let mid = lo + (hi - lo) / 2;
                    let (a, b) = (2 * node + 1, 2 * node + 2);
                    let (ba, bb) = (self.bound(a, p), self.bound(b, p));
                    // Nearer child first: it is likelier to lower r and prune the other.
                    let (near, far) = if ba <= bb {
                        ((ba, a, lo, mid), (bb, b, mid, hi))
                    } else {
                        ((bb, b, mid, hi), (ba, a, lo, mid))
                    };
                    stack[top] = far;
                    top += 1;
                    (bound, node, lo, hi) = near;
                    continue;
                }
            }
            if top == 0 {
                return r;
            }
            top -= 1;
            (bound, node, lo, hi) = stack[top];
        }
    }

    /// A value no candidate of the node's subtree computes below. Per axis the gap to the
    /// box is formed by the same rounded subtraction as a point's offset, and rounding is
    /// monotone, so each |component| — and hence `length()` and the sum with Rⱼ ≥
    /// min_radius — is no larger than the point's own: skipping on `bound ≥ r` is exact.
    #[inline]
    fn bound(&self, node: u32, p: Vec3) -> f32 {
        let b = &self.nodes[node as usize];
        let gap = (b.lo - p).max(p - b.hi).max(Vec3::ZERO);
        b.min_radius + gap.length()
    }
}

/// The bounds of `points`; unless they make a leaf, also partitions them about the middle
/// along the widest axis (the children's halves).
fn split(points: &mut [Point]) -> Bounds {
    let mut b = Bounds {
        lo: Vec3::splat(f32::INFINITY),
        hi: Vec3::splat(f32::NEG_INFINITY),
        min_radius: f32::INFINITY,
    };
    // f32::min and max skip NaN (glam's Vec3::min does not: one NaN would reset the box
    // past the points before it). A NaN coordinate or radius gives a NaN candidate, which
    // never wins, so leaving it out of the bounds is exact.
    for q in points.iter() {
        let p = q.position;
        b.lo = Vec3::new(b.lo.x.min(p.x), b.lo.y.min(p.y), b.lo.z.min(p.z));
        b.hi = Vec3::new(b.hi.x.max(p.x), b.hi.y.max(p.y), b.hi.z.max(p.z));
        b.min_radius = b.min_radius.min(q.radius);
    }
    if points.len() > LEAF {
        let mid = points.len() / 2;
        // One comparator per axis, so the selection's inner loop does not branch on it.
        match (b.hi - b.lo).max_position() {
            0 => points.select_nth_unstable_by(mid, |a, b| a.position.x.total_cmp(&b.position.x)),
            1 => points.select_nth_unstable_by(mid, |a, b| a.position.y.total_cmp(&b.position.y)),
            _ => points.select_nth_unstable_by(mid, |a, b| a.position.z.total_cmp(&b.position.z)),
        };
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::cache::xorshift_unit as xorshift;

    fn record(p: Vec3, r: f32) -> Record {
        Record::new(p, Vec3::Z, 0.001, Vec3::ONE, r, r)
    }

    fn random_records() -> Vec<Record> {
        let mut rnd = xorshift(12345);
        (0..600)
            .map(|_| {
                let p = Vec3::new(rnd(), rnd(), rnd() * 0.2);
                let r = 0.002 + rnd().powi(3) * 0.3;
                record(p, r)
            })
            .collect()
    }

    /// The definition, over all pairs, with the expression `clamp_neighbours` must match.
    fn clamp_reference(records: &[Record]) -> Vec<f32> {
        records
            .iter()
            .map(|rec| {
                let p = rec.position();
                let mut r = rec.radius();
                for q in records {
                    let cand = q.radius() + (p - q.position()).length();
                    if cand < r {
                        r = cand;
                    }
                }
                r
            })
            .collect()
    }

    /// Bit-exact agreement with the reference; returns how many radii it lowered.
    fn assert_matches_reference(mut recs: Vec<Record>) -> usize {
        let want = clamp_reference(&recs);
        let before: Vec<f32> = recs.iter().map(|r| r.radius()).collect();
        clamp_neighbours(&mut recs);
        for (i, (r, w)) in recs.iter().zip(&want).enumerate() {
            assert_eq!(
                r.radius().to_bits(),
                w.to_bits(),
                "record {i}: {} vs reference {}",
                r.radius(),
                w
            );
        }
        recs.iter()
            .zip(before)
            .filter(|(r, b)| r.radius() != *b)
            .count()
    }

    #[test]
    fn clamping_establishes_the_invariant_on_random_records() {
        let mut recs = random_records();
        assert!(
            invariant_violation(&recs).is_some(),
            "the test data must need clamping"
        );
        let before: Vec<f32> = recs.iter().map(|r| r.radius()).collect();
        clamp_neighbours(&mut recs);
        assert_eq!(invariant_violation(&recs), None);
        // Clamping only shrinks.
        for (r, b) in recs.iter().zip(before) {
            assert!(r.radius() <= b);
        }
    }

    #[test]
    fn clamping_equals_the_brute_force_minimum_on_random_records() {
        assert!(assert_matches_reference(random_records()) > 50);
    }

    #[test]
    fn clamping_equals_the_brute_force_minimum_with_radii_over_four_decades_in_clusters() {
        let mut rnd = xorshift(777);
        let centres: Vec<Vec3> = (0..6)
            .map(|_| Vec3::new(rnd(), rnd(), rnd()) * 10.0 - 5.0)
            .collect();
        let recs: Vec<Record> = (0..2500)
            .map(|i| {
                // Tight clusters, a sparse background, and a few huge records.
                let p = if i % 5 == 0 {
                    Vec3::new(rnd(), rnd(), rnd()) * 12.0 - 6.0
                } else {
                    let c = centres[i % centres.len()];
                    c + (Vec3::new(rnd(), rnd(), rnd()) - 0.5) * 0.05 * (1 + i % 3) as f32
                };
                let r = if i % 97 == 0 {
                    20.0 + rnd() * 10.0
                } else {
                    1e-4 * 1e4f32.powf(rnd())
                };
                record(p, r)
            })
            .collect();
        assert!(assert_matches_reference(recs) > 500);
    }

    #[test]
    fn clamping_equals_the_brute_force_minimum_on_degenerate_layouts() {
        // All records at one point: every radius becomes the smallest.
        let one_point: Vec<Record> = (0..50)
            .map(|i| record(Vec3::new(0.3, -2.0, 7.0), 0.01 + i as f32 * 0.37))
            .collect();
        assert_eq!(assert_matches_reference(one_point.clone()), 49);
        let mut c = one_point;
        clamp_neighbours(&mut c);
        assert!(c.iter().all(|r| r.radius() == 0.01));
        // Two records, and two identical ones.
        assert_eq!(
            assert_matches_reference(vec![
                record(Vec3::ZERO, 5.0),
                record(Vec3::new(1.0, 0.0, 0.0), 0.5)
            ]),
            1
        );
        assert_eq!(
            assert_matches_reference(vec![record(Vec3::ONE, 2.0), record(Vec3::ONE, 2.0)]),
            0
        );
        // Records on a line (a flat box in two axes), with repeats, radii growing along it.
        let mut rnd = xorshift(31);
        let line: Vec<Record> = (0..700)
            .map(|i| {
                let t = (i / 2) as f32 * 0.013;
                record(
                    Vec3::new(1.0, 2.0, 3.0) + Vec3::new(0.6, -0.8, 0.0) * t,
                    0.001 + rnd() * t,
                )
            })
            .collect();
        assert!(assert_matches_reference(line) > 100);
        // An axis-aligned line, and a single record.
        let axis: Vec<Record> = (0..300)
            .map(|i| {
                record(
                    Vec3::new(0.0, 0.0, i as f32 * 0.01),
                    1.0 / (1 + i % 7) as f32,
                )
            })
            .collect();
        assert!(assert_matches_reference(axis) > 50);
        assert_eq!(assert_matches_reference(vec![record(Vec3::X, 1.0)]), 0);
    }

    #[test]
    fn clamping_equals_the_brute_force_minimum_with_nan_and_infinite_values() {
        let mut rnd = xorshift(4242);
        let recs: Vec<Record> = (0..400)
            .map(|i| {
                let mut p = Vec3::new(rnd(), rnd(), rnd());
                let mut r = 0.01 + rnd() * 0.5;
                match i % 37 {
                    0 => p.y = f32::NAN,
                    1 => r = f32::NAN,
                    2 => p.x = f32::INFINITY,
                    3 => r = f32::INFINITY,
                    4 => p.z = f32::NEG_INFINITY,
                    _ => {}
                }
                record(p, r)
            })
            .collect();
        assert!(assert_matches_reference(recs) > 100);
    }
}
