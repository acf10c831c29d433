//! Neighbour clamping: no record's validity radius may exceed a neighbour's by more than
//! their distance, Rᵢ ≤ Rⱼ + |pᵢ − pⱼ| for every pair (Křivánek et al. 2006), so a small
//! record (near a crease) is never swamped by a large one beside it.

use glam::Vec3;
use rayon::prelude::*;

use super::record::Record;

/// One pass Rᵢ ← minⱼ (Rⱼ + |pᵢ − pⱼ|) over the current radii is the fixed point: a chain
/// i ← j ← k is never tighter than k directly (triangle inequality), so afterwards every
/// pair satisfies the invariant. Neighbours are found in a uniform grid of the positions.
pub fn clamp_neighbours(records: &mut [Record]) {
    let n = records.len();
    if n < 2 {
        return;
    }
    let grid = PointGrid::new(records);
    let new_r: Vec<f32> = (0..n)
        .into_par_iter()
        .map(|i| {
            let p = records[i].position();
            let mut r = records[i].radius();
            // Only neighbours closer than Rᵢ can lower it.
            grid.for_each_within(p, r, |j| {
                let q = &records[j as usize];
                let cand = q.radius() + (p - q.position()).length();
                if cand < r {
                    r = cand;
                }
            });
            r
        })
        .collect();
    for (rec, r) in records.iter_mut().zip(new_r) {
        rec.set_radius(r);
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

/// Record positions bucketed in a uniform grid (cell: the median radius), for radius
/// queries during clamping.
struct PointGrid {
    origin: Vec3,
    cell: f32,
    dims: [i32; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl PointGrid {
    fn new(records: &[Record]) -> PointGrid {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for r in records {
            lo = lo.min(r.position());
            hi = hi.max(r.position());
        }
        let mut radii: Vec<f32> = records.iter().map(|r| r.radius()).collect();
        let mid = radii.len() / 2;
        let median = *radii.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
        let extent = (hi - lo).max_element().max(1e-20);
        // At most ~64 cells a side, at least the median radius.
        let cell = median.max(extent / 64.0).max(1e-20);
        let dims = ((hi - lo) / cell).floor().as_ivec3() + 1;
        let dims = [dims.x, dims.y, dims.z];
        let cells = (dims[0] * dims[1] * dims[2]) as usize;
        let key = |p: Vec3| {
            let c = ((p - lo) / cell).floor().as_ivec3();
            let c = c.clamp(glam::IVec3::ZERO, glam::IVec3::from(dims) - 1);
            ((c.z * dims[1] + c.y) * dims[0] + c.x) as usize
        };
        let mut count = vec![0u32; cells + 1];
        for r in records {
            count[key(r.position()) + 1] += 1;
        }
        for i in 0..cells {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; records.len()];
        for (i, r) in records.iter().enumerate() {
            let k = key(r.position());
            items[fill[k] as usize] = i as u32;
            fill[k] += 1;
        }
        PointGrid {
            origin: lo,
            cell,
            dims,
            start: count,
            items,
        }
    }

    fn for_each_within(&self, p: Vec3, r: f32, mut f: impl FnMut(u32)) {
        let d = glam::IVec3::from(self.dims);
        let lo = ((p - r - self.origin) / self.cell)
            .floor()
            .as_ivec3()
            .clamp(glam::IVec3::ZERO, d - 1);
        let hi = ((p + r - self.origin) / self.cell)
            .floor()
            .as_ivec3()
            .clamp(glam::IVec3::ZERO, d - 1);
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    let c = ((z * d.y + y) * d.x + x) as usize;
                    for &i in &self.items[self.start[c] as usize..self.start[c + 1] as usize] {
                        f(i);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamping_establishes_the_invariant_on_random_records() {
        let mut s = 12345u32;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s as f32 / u32::MAX as f32
        };
        let mut recs: Vec<Record> = (0..600)
            .map(|_| {
                let p = Vec3::new(rnd(), rnd(), rnd() * 0.2);
                let r = 0.002 + rnd().powi(3) * 0.3;
                Record::new(
                    p,
                    Vec3::Z,
                    0.001,
                    Vec3::ONE,
                    r,
                    r,
                    [Vec3::ZERO; 3],
                    [Vec3::ZERO; 3],
                )
            })
            .collect();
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
}
