//! Rays, hits and traversal counters shared by every backend.

use glam::Vec3;

/// A ray `origin + t * dir` restricted to `t ∈ [tmin, tmax]` (both ends inclusive).
///
/// `dir` need not be normalised; `t` is measured in units of `dir`. Zero components in `dir`
/// are fine (the slab test handles the resulting infinities). `tmin` is expected to be `>= 0`
/// (the conservative box test is derived for non-negative parameters). A zero `dir` never hits.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Vec3,
    pub tmin: f32,
    pub dir: Vec3,
    pub tmax: f32,
}

impl Ray {
    /// A ray over `[0, +inf]`.
    #[inline]
    pub fn new(origin: Vec3, dir: Vec3) -> Ray {
        Ray {
            origin,
            tmin: 0.0,
            dir,
            tmax: f32::INFINITY,
        }
    }

    /// A ray over `[tmin, tmax]`.
    #[inline]
    pub fn with_range(origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Ray {
        Ray {
            origin,
            tmin,
            dir,
            tmax,
        }
    }

    /// The point at parameter `t`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }
}

/// The result of a closest-hit query.
///
/// `prim` is the ORIGINAL triangle index (position in the `triangles` slice given to the
/// builder), or [`Hit::MISS_PRIM`] for a miss. The hit point is
/// `(1 - u - v) * a + u * b + v * c` for the triangle `[a, b, c]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub prim: u32,
    pub u: f32,
    pub v: f32,
}

impl Hit {
    /// `prim` of a miss.
    pub const MISS_PRIM: u32 = u32::MAX;

    /// A miss: `t = +inf`, `prim = MISS_PRIM`, `u = v = 0`.
    #[inline]
    pub fn miss() -> Hit {
        Hit {
            t: f32::INFINITY,
            prim: Self::MISS_PRIM,
            u: 0.0,
            v: 0.0,
        }
    }

    #[inline]
    pub fn is_hit(&self) -> bool {
        self.prim != Self::MISS_PRIM
    }

    /// The tie policy shared by all backends: a candidate `(t, prim)` replaces the current
    /// best when it is strictly nearer, or equally near with a smaller original prim index.
    #[inline(always)]
    pub fn is_better(t: f32, prim: u32, best_t: f32, best_prim: u32) -> bool {
        t < best_t || (t == best_t && prim < best_prim)
    }
}

impl Default for Hit {
    fn default() -> Self {
        Hit::miss()
    }
}

/// Work counters filled by the `*_counted` queries.
///
/// `node_visits` counts node bounding boxes tested against the ray (the root included);
/// `triangle_tests` counts ray/triangle tests (a triangle referenced from several leaves, as
/// happens with spatial splits, counts each time it is tested).
#[derive(Default, Clone, Copy, Debug)]
pub struct TraversalCounters {
    pub node_visits: u64,
    pub triangle_tests: u64,
}

impl TraversalCounters {
    pub fn add(&mut self, other: &TraversalCounters) {
        self.node_visits += other.node_visits;
        self.triangle_tests += other.triangle_tests;
    }
}
