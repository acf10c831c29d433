//! Perfect splits: the bounding box of a triangle clipped to a cell (Sutherland–Hodgman in
//! f64, rounded outward to f32), so the builder classifies what really lies in each child.

use std::cmp::Ordering;

/// Axis-aligned box, closed on both ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: [f32::INFINITY; 3],
        max: [f32::NEG_INFINITY; 3],
    };

    pub fn of_triangle(v: &[[f32; 3]; 3]) -> Aabb {
        let mut b = Aabb::EMPTY;
        for p in v {
            b.grow(*p);
        }
        b
    }

    pub fn grow(&mut self, p: [f32; 3]) {
        for (k, x) in p.into_iter().enumerate() {
            self.min[k] = self.min[k].min(x);
            self.max[k] = self.max[k].max(x);
        }
    }

    pub fn union(&self, o: &Aabb) -> Aabb {
        let mut b = *self;
        for k in 0..3 {
            b.min[k] = b.min[k].min(o.min[k]);
            b.max[k] = b.max[k].max(o.max[k]);
        }
        b
    }

    /// Empty when on some axis min > max, or min and max are not comparable (NaN).
    pub fn is_empty(&self) -> bool {
        (0..3).any(|k| {
            self.min[k]
                .partial_cmp(&self.max[k])
                .is_none_or(Ordering::is_gt)
        })
    }

    /// `self ∩ o`, or `None` when empty.
    pub fn intersect(&self, o: &Aabb) -> Option<Aabb> {
        let mut b = *self;
        for k in 0..3 {
            b.min[k] = b.min[k].max(o.min[k]);
            b.max[k] = b.max[k].min(o.max[k]);
        }
        (!b.is_empty()).then_some(b)
    }

    /// Surface area (f64: flat and tiny cells must not round to zero early).
    pub fn area(&self) -> f64 {
        let d: [f64; 3] = std::array::from_fn(|k| (self.max[k] - self.min[k]).max(0.0) as f64);
        2.0 * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0])
    }

    /// The two halves of the box at `pos` on `axis` (`pos` inside the box).
    pub fn split(&self, axis: usize, pos: f32) -> (Aabb, Aabb) {
        let (mut lo, mut hi) = (*self, *self);
        lo.max[axis] = pos;
        hi.min[axis] = pos;
        (lo, hi)
    }
}

/// Bounding box of `triangle ∩ cell`, or `None` when they do not meet. Conservative: the
/// result contains every point of the exact intersection (f64 clipping, then outward f32
/// rounding, then intersected with the cell, whose bounds are exact f32 values).
pub fn clipped_bounds(v: &[[f32; 3]; 3], cell: &Aabb) -> Option<Aabb> {
    let mut poly: Vec<[f64; 3]> = v
        .iter()
        .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
        .collect();
    let mut next = Vec::with_capacity(9);
    for k in 0..3 {
        for (bound, keep_below) in [(cell.min[k] as f64, false), (cell.max[k] as f64, true)] {
            next.clear();
            let inside = |p: &[f64; 3]| {
                if keep_below {
                    p[k] <= bound
                } else {
                    p[k] >= bound
                }
            };
            for i in 0..poly.len() {
                let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
                let (ia, ib) = (inside(&a), inside(&b));
                if ia {
                    next.push(a);
                }
                if ia != ib {
                    let s = (bound - a[k]) / (b[k] - a[k]);
                    let mut p: [f64; 3] = std::array::from_fn(|j| a[j] + (b[j] - a[j]) * s);
                    p[k] = bound;
                    next.push(p);
                }
            }
            std::mem::swap(&mut poly, &mut next);
            if poly.is_empty() {
                return None;
            }
        }
    }
    let mut b = Aabb::EMPTY;
    for p in &poly {
        for (k, &x) in p.iter().enumerate() {
            // Outward rounding, then never beyond the cell.
            let lo = round_down(x).max(cell.min[k]);
            let hi = round_up(x).min(cell.max[k]);
            b.min[k] = b.min[k].min(lo);
            b.max[k] = b.max[k].max(hi);
        }
    }
    // The triangle's own box bounds the clipped polygon as well.
    let tb = Aabb::of_triangle(v);
    for k in 0..3 {
        b.min[k] = b.min[k].max(tb.min[k]);
        b.max[k] = b.max[k].min(tb.max[k]);
    }
    (!b.is_empty()).then_some(b)
}

fn round_down(x: f64) -> f32 {
    let f = x as f32;
    if (f as f64) > x {
        f.next_down()
    } else {
        f
    }
}

fn round_up(x: f64) -> f32 {
    let f = x as f32;
    if (f as f64) < x {
        f.next_up()
    } else {
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_straddling_triangle() {
        let tri = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 4.0, 0.0]];
        let cell = Aabb {
            min: [2.0, -1.0, -1.0],
            max: [5.0, 5.0, 1.0],
        };
        let b = clipped_bounds(&tri, &cell).unwrap();
        assert_eq!(b.min, [2.0, 0.0, 0.0]);
        assert_eq!(b.max, [4.0, 2.0, 0.0]);
        let away = Aabb {
            min: [3.0, 3.0, -1.0],
            max: [5.0, 5.0, 1.0],
        };
        assert_eq!(clipped_bounds(&tri, &away), None);
        // Touching a corner of the cell only: a point.
        let corner = Aabb {
            min: [4.0, -1.0, -1.0],
            max: [5.0, 0.0, 1.0],
        };
        let b = clipped_bounds(&tri, &corner).unwrap();
        assert_eq!((b.min, b.max), ([4.0, 0.0, 0.0], [4.0, 0.0, 0.0]));
    }
}
