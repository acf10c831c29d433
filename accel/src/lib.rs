//! rayflow-accel: acceleration structures for rayflow (DESIGN.md §4, §7).
//!
//! * [`triangle`]: the watertight ray/triangle test (Woop, Benthin, Wald 2013) with a
//!   top-left tie-break on shared edges and vertices, used by every backend.
//! * [`bvh2`]: binary BVH built by obvhs (PLOC), flattened into a GPU-ready layout
//!   ([`Bvh2Node`], [`TriVerts`]; [`Bvh2::intersect_binary`] traverses it exactly as a GPU
//!   kernel would). The CPU hot path (`Accel::intersect`/`occluded`) traverses a 4-wide SSE
//!   collapse of the same tree with SoA triangle blocks ([`bvh2::wide`]); both use the same
//!   conservative, NaN-safe, dilated slab test (Ize 2013, [`bvh2::traverse`]) and return the
//!   same hits.
//! * [`kdtree`]: the paper's SAH kd-tree (Wald & Havran O(N log N) build, 8-byte nodes,
//!   stack traversal), with or without perfect splits.
//! * [`brute`]: the brute-force reference.
//! * [`offset`]: spawned-ray origin offsetting (Wächter & Binder).
//!
//! Every backend returns the same closest hit as brute force, with the same tie policy: among
//! equal `t`, the smallest original triangle index wins.

pub mod brute;
pub mod bvh2;
pub mod kdtree;
pub mod offset;
pub mod ray;
pub mod rayset;
pub mod stats;
pub mod triangle;
pub mod two_level;

pub use glam::Vec3;

pub use brute::{brute_force_all_hits, brute_force_intersect, brute_force_occluded, BruteAccel};
pub use bvh2::{Bvh2, Bvh2Builder, Bvh2Node, Bvh2Quality, BvhBuildParams, TriVerts, MAX_DEPTH};
pub use kdtree::{KdBuildParams, KdNode, KdTree, KD_MAX_DEPTH};
pub use offset::{offset_ray_origin, offset_ray_origin_tri, tri_abs_max};
pub use ray::{Hit, Ray, TraversalCounters};
pub use rayset::{RaySet, RaySetError};
pub use stats::AccelStats;
pub use triangle::{intersect_triangle, RayPrecomp};
pub use two_level::{InstanceMotion, InstancePose, MeshInput, TwoLevel, TwoLevelInstance};

/// The one contract every backend implements.
pub trait Accel: Send + Sync {
    fn stats(&self) -> &AccelStats;
    /// Closest hit with `t ∈ [tmin, tmax]`; ties go to the smallest original prim index.
    fn intersect(&self, ray: &Ray) -> Hit;
    /// Any hit with `t ∈ [tmin, tmax]`.
    fn occluded(&self, ray: &Ray) -> bool;
    fn intersect_counted(&self, ray: &Ray, c: &mut TraversalCounters) -> Hit;
    fn occluded_counted(&self, ray: &Ray, c: &mut TraversalCounters) -> bool;
    /// The flat BVH2 behind this backend, if it is one (for GPU upload).
    fn as_bvh2(&self) -> Option<&Bvh2> {
        None
    }
    /// The kd-tree behind this backend, if it is one (for GPU upload).
    fn as_kdtree(&self) -> Option<&KdTree> {
        None
    }
    /// Closest hit for a ray at `time` (moving geometry: [`TwoLevel`]); a static backend
    /// ignores the time.
    fn intersect_at(&self, ray: &Ray, _time: f32) -> Hit {
        self.intersect(ray)
    }
    /// Any hit for a ray at `time`; a static backend ignores the time.
    fn occluded_at(&self, ray: &Ray, _time: f32) -> bool {
        self.occluded(ray)
    }
    /// [`Accel::intersect_at`] with work counters.
    fn intersect_at_counted(&self, ray: &Ray, _time: f32, c: &mut TraversalCounters) -> Hit {
        self.intersect_counted(ray, c)
    }
    /// The two-level structure behind this backend, if it is one (for GPU upload).
    fn as_two_level(&self) -> Option<&TwoLevel> {
        None
    }
}

/// The available backends.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AccelKind {
    /// BVH2, obvhs `fast_build()`.
    Bvh2Fast,
    /// BVH2, obvhs `slow_build()` (spatial pre-splits).
    Bvh2Hq,
    /// BVH2, obvhs `fast_build()` over all triangles at once ([`Bvh2Builder::Ploc`]; `bvh2` is
    /// the chunked build of the same settings), for comparisons.
    Bvh2Ploc,
    /// Every triangle for every ray (reference).
    Brute,
    /// SAH kd-tree (Wald & Havran), triangles referenced by their boxes.
    KdTree,
    /// SAH kd-tree with perfect splits (triangles clipped to the cells).
    KdTreeClip,
}

impl AccelKind {
    /// `"bvh2"` (= fast), `"bvh2-fast"`, `"bvh2-hq"`, `"brute"`, `"kdtree"`, `"kdtree-clip"`;
    /// case-insensitive.
    pub fn parse(name: &str) -> Option<AccelKind> {
        match name.trim().to_ascii_lowercase().as_str() {
            "bvh2" | "bvh2-fast" | "bvh2_fast" | "bvh2fast" => Some(AccelKind::Bvh2Fast),
            "bvh2-hq" | "bvh2_hq" | "bvh2hq" => Some(AccelKind::Bvh2Hq),
            "bvh2-ploc" | "bvh2_ploc" => Some(AccelKind::Bvh2Ploc),
            "brute" | "brute-force" | "brute_force" => Some(AccelKind::Brute),
            "kdtree" | "kd-tree" | "kd" => Some(AccelKind::KdTree),
            "kdtree-clip" | "kdtree_clip" | "kd-tree-clip" => Some(AccelKind::KdTreeClip),
            _ => None,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            AccelKind::Bvh2Fast => "bvh2",
            AccelKind::Bvh2Hq => "bvh2-hq",
            AccelKind::Bvh2Ploc => "bvh2-ploc",
            AccelKind::Brute => "brute",
            AccelKind::KdTree => "kdtree",
            AccelKind::KdTreeClip => "kdtree-clip",
        }
    }

    pub fn all() -> &'static [AccelKind] {
        &[
            AccelKind::Bvh2Fast,
            AccelKind::Bvh2Hq,
            AccelKind::Bvh2Ploc,
            AccelKind::Brute,
            AccelKind::KdTree,
            AccelKind::KdTreeClip,
        ]
    }
}

impl std::fmt::Display for AccelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Input errors, each naming the offending triangle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AccelError {
    #[error(
        "triangle {triangle}: vertex index {index} out of range (mesh has {vertex_count} vertices)"
    )]
    IndexOutOfRange {
        triangle: usize,
        index: u32,
        vertex_count: usize,
    },
    #[error("triangle {triangle}: vertex {index} has a non-finite position {position:?}")]
    NonFiniteVertex {
        triangle: usize,
        index: u32,
        position: [f32; 3],
    },
    #[error("too many triangles: {0} (at most {max})", max = u32::MAX - 1)]
    TooManyTriangles(usize),
    /// A two-level accel's instance that names a missing mesh or has an unusable pose.
    #[error("{0}")]
    BadInstance(String),
}

/// Check every triangle's indices and vertex positions.
pub fn validate_input(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<(), AccelError> {
    if triangles.len() >= u32::MAX as usize {
        return Err(AccelError::TooManyTriangles(triangles.len()));
    }
    use rayon::prelude::*;
    const BLOCK: usize = 1 << 14;
    // The first bad triangle, whichever thread finds it.
    let first_error = triangles
        .par_chunks(BLOCK)
        .enumerate()
        .find_map_first(|(b, ts)| {
            for (j, t) in ts.iter().enumerate() {
                let i = b * BLOCK + j;
                for &idx in t {
                    let Some(p) = positions.get(idx as usize) else {
                        return Some(AccelError::IndexOutOfRange {
                            triangle: i,
                            index: idx,
                            vertex_count: positions.len(),
                        });
                    };
                    if !p.is_finite() {
                        return Some(AccelError::NonFiniteVertex {
                            triangle: i,
                            index: idx,
                            position: p.to_array(),
                        });
                    }
                }
            }
            None
        });
    first_error.map_or(Ok(()), Err)
}

/// Who traces the accel a build makes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AccelUse {
    /// The CPU: every CPU-only view is built (the BVH2's 4-wide collapse).
    #[default]
    Cpu,
    /// The GPU, from the accel's layout alone: CPU-only views are skipped (a BVH2's CPU
    /// queries then walk the binary tree, with the same hits).
    Gpu,
}

/// Build a backend over an indexed triangle mesh, for the CPU.
pub fn build_accel(
    kind: AccelKind,
    positions: &[Vec3],
    triangles: &[[u32; 3]],
) -> Result<Box<dyn Accel>, AccelError> {
    build_accel_for(kind, positions, triangles, AccelUse::Cpu)
}

/// Build a backend over an indexed triangle mesh for `user` ([`AccelUse`]).
pub fn build_accel_for(
    kind: AccelKind,
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    user: AccelUse,
) -> Result<Box<dyn Accel>, AccelError> {
    let bvh2 = |q: Bvh2Quality| Bvh2::build_for(q, positions, triangles, user);
    Ok(match kind {
        AccelKind::Bvh2Fast => Box::new(bvh2(Bvh2Quality::Fast)?),
        AccelKind::Bvh2Hq => Box::new(bvh2(Bvh2Quality::High)?),
        AccelKind::Bvh2Ploc => Box::new(Bvh2::build_with(
            Bvh2Builder::Ploc,
            Bvh2Quality::Fast,
            positions,
            triangles,
            user,
        )?),
        AccelKind::Brute => Box::new(BruteAccel::build(positions, triangles)?),
        AccelKind::KdTree => Box::new(KdTree::build(
            "kdtree",
            KdBuildParams::default(),
            positions,
            triangles,
        )?),
        AccelKind::KdTreeClip => Box::new(KdTree::build(
            "kdtree-clip",
            KdBuildParams {
                perfect_splits: true,
                ..KdBuildParams::default()
            },
            positions,
            triangles,
        )?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3;

    #[test]
    fn kinds_roundtrip() {
        for &k in AccelKind::all() {
            assert_eq!(AccelKind::parse(k.name()), Some(k));
        }
        assert_eq!(AccelKind::parse("bvh2"), Some(AccelKind::Bvh2Fast));
        assert_eq!(AccelKind::parse("nope"), None);
    }

    #[test]
    fn errors_name_the_triangle() {
        let p = vec![
            vec3(0.0, 0.0, 0.0),
            vec3(1.0, 0.0, 0.0),
            vec3(0.0, f32::NAN, 0.0),
        ];
        let e = build_accel(AccelKind::Bvh2Fast, &p, &[[0, 1, 0], [0, 1, 2]])
            .err()
            .unwrap();
        assert!(
            matches!(
                e,
                AccelError::NonFiniteVertex {
                    triangle: 1,
                    index: 2,
                    ..
                }
            ),
            "{e}"
        );
        let e = build_accel(AccelKind::Brute, &p, &[[0, 1, 0], [0, 1, 0], [0, 7, 1]])
            .err()
            .unwrap();
        assert!(
            matches!(
                e,
                AccelError::IndexOutOfRange {
                    triangle: 2,
                    index: 7,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("triangle 2"));
    }

    #[test]
    fn empty_and_single() {
        for &k in AccelKind::all() {
            let a = build_accel(k, &[], &[]).unwrap();
            let r = Ray::new(vec3(0.0, 0.0, -1.0), vec3(0.0, 0.0, 1.0));
            assert!(!a.intersect(&r).is_hit());
            assert!(!a.occluded(&r));
            let p = [
                vec3(-1.0, -1.0, 0.0),
                vec3(1.0, -1.0, 0.0),
                vec3(0.0, 1.0, 0.0),
            ];
            let a = build_accel(k, &p, &[[0, 1, 2]]).unwrap();
            let h = a.intersect(&r);
            assert_eq!(h.prim, 0);
            assert_eq!(h.t, 1.0);
            assert!(a.occluded(&r));
        }
    }
}
