//! Brute-force reference: every triangle, the same watertight test, the same tie policy.

use std::time::Instant;

use glam::Vec3;

use crate::bvh2::TriVerts;
use crate::ray::{Hit, Ray, TraversalCounters};
use crate::stats::AccelStats;
use crate::triangle::{intersect_tri_core, intersect_triangle, RayPrecomp};
use crate::{validate_input, Accel, AccelError};

/// Closest hit over all triangles: smallest `t` in `[tmin, tmax]`, ties to the smallest index.
/// Indices must be in range (not checked beyond the usual slice bounds checks).
pub fn brute_force_intersect(positions: &[Vec3], triangles: &[[u32; 3]], ray: &Ray) -> Hit {
    let pre = RayPrecomp::new(ray);
    let mut best = Hit::miss();
    if !pre.is_valid() {
        return best;
    }
    let mut tmax = ray.tmax;
    for (i, t) in triangles.iter().enumerate() {
        let (a, b, c) = (
            positions[t[0] as usize],
            positions[t[1] as usize],
            positions[t[2] as usize],
        );
        if let Some((th, u, v)) = intersect_triangle(&pre, a, b, c, ray.tmin, tmax) {
            if Hit::is_better(th, i as u32, best.t, best.prim) {
                best = Hit {
                    t: th,
                    prim: i as u32,
                    u,
                    v,
                };
                tmax = th;
            }
        }
    }
    best
}

/// Any hit over all triangles in `[tmin, tmax]`.
pub fn brute_force_occluded(positions: &[Vec3], triangles: &[[u32; 3]], ray: &Ray) -> bool {
    let pre = RayPrecomp::new(ray);
    if !pre.is_valid() {
        return false;
    }
    triangles.iter().any(|t| {
        let (a, b, c) = (
            positions[t[0] as usize],
            positions[t[1] as usize],
            positions[t[2] as usize],
        );
        intersect_triangle(&pre, a, b, c, ray.tmin, ray.tmax).is_some()
    })
}

/// Every hit of the ray in `[tmin, tmax]`, as `(t, prim)` sorted by `t` then prim
/// (for crossing-count tests).
pub fn brute_force_all_hits(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    ray: &Ray,
) -> Vec<(f32, u32)> {
    let pre = RayPrecomp::new(ray);
    let mut out = Vec::new();
    if !pre.is_valid() {
        return out;
    }
    for (i, t) in triangles.iter().enumerate() {
        let (a, b, c) = (
            positions[t[0] as usize],
            positions[t[1] as usize],
            positions[t[2] as usize],
        );
        if let Some((th, _, _)) = intersect_triangle(&pre, a, b, c, ray.tmin, ray.tmax) {
            out.push((th, i as u32));
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    out
}

/// The brute-force backend (`AccelKind::Brute`): triangles stored as [`TriVerts`] in input order.
pub struct BruteAccel {
    tris: Vec<TriVerts>,
    stats: AccelStats,
}

impl BruteAccel {
    pub fn build(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<BruteAccel, AccelError> {
        let t0 = Instant::now();
        validate_input(positions, triangles)?;
        let tris: Vec<TriVerts> = triangles
            .iter()
            .enumerate()
            .map(|(i, t)| {
                TriVerts::new(
                    positions[t[0] as usize].into(),
                    positions[t[1] as usize].into(),
                    positions[t[2] as usize].into(),
                    i as u32,
                )
            })
            .collect();
        let stats = AccelStats {
            backend: "brute".to_string(),
            build_ms: t0.elapsed().as_secs_f64() * 1e3,
            bytes: tris.len() * std::mem::size_of::<TriVerts>(),
            nodes: 0,
            leaves: 1,
            max_depth: 0,
            sah_cost: triangles.len() as f32,
            triangles: triangles.len(),
            cpu_bytes: 0,
            build_phases: Vec::new(),
        };
        Ok(BruteAccel { tris, stats })
    }

    #[inline(always)]
    fn run<const ANY: bool, const COUNT: bool>(&self, ray: &Ray, c: &mut TraversalCounters) -> Hit {
        let pre = RayPrecomp::new(ray);
        let mut best = Hit::miss();
        if !pre.is_valid() {
            return best;
        }
        let mut tmax = ray.tmax;
        if COUNT {
            c.triangle_tests += self.tris.len() as u64;
        }
        for tri in &self.tris {
            if let Some((t, u, v)) =
                intersect_tri_core(&pre, &tri.v0, &tri.v1, &tri.v2, ray.tmin, tmax)
            {
                let prim = tri.prim();
                if ANY {
                    return Hit { t, prim, u, v };
                }
                if Hit::is_better(t, prim, best.t, best.prim) {
                    best = Hit { t, prim, u, v };
                    tmax = t;
                }
            }
        }
        best
    }
}

impl Accel for BruteAccel {
    fn stats(&self) -> &AccelStats {
        &self.stats
    }
    fn intersect(&self, ray: &Ray) -> Hit {
        self.run::<false, false>(ray, &mut TraversalCounters::default())
    }
    fn occluded(&self, ray: &Ray) -> bool {
        self.run::<true, false>(ray, &mut TraversalCounters::default())
            .is_hit()
    }
    fn intersect_counted(&self, ray: &Ray, c: &mut TraversalCounters) -> Hit {
        self.run::<false, true>(ray, c)
    }
    fn occluded_counted(&self, ray: &Ray, c: &mut TraversalCounters) -> bool {
        self.run::<true, true>(ray, c).is_hit()
    }
}
