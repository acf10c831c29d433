//! A two-level accel for instanced and moving geometry: one structure per mesh (any
//! [`AccelKind`] backend, built in the mesh's own space) and a top-level BVH over the
//! instances' world bounds swept over the shutter interval. A query carries a time; at each
//! top-level leaf the ray goes into that instance's space at its pose at that time, so the
//! bottom structures never change. Hits report the *flattened* triangle index
//! `first_prim + local prim`, with the tie policy of every backend (smallest index among
//! equal `t`), so a caller indexes triangles exactly as for a flat accel.
//!
//! Without a time (the plain [`Accel`] methods) a query sees the poses at shutter open.

mod motion;
mod top;

use std::time::Instant;

use glam::Vec3;

pub use motion::{InstanceMotion, InstancePose};
pub use top::{TopBvh, TopNode, TOP_MAX_DEPTH};

use crate::{build_accel, Accel, AccelError, AccelKind, AccelStats, Hit, Ray, TraversalCounters};
use top::TopSlab;

/// One placement of a mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoLevelInstance {
    /// Index into the meshes given to [`TwoLevel::build`].
    pub mesh: u32,
    /// Flattened index of the instance's first triangle.
    pub first_prim: u32,
    pub motion: InstanceMotion,
}

/// A mesh in its own space.
#[derive(Clone, Copy, Debug)]
pub struct MeshInput<'a> {
    pub positions: &'a [Vec3],
    pub triangles: &'a [[u32; 3]],
}

pub struct TwoLevel {
    meshes: Vec<Box<dyn Accel>>,
    instances: Vec<TwoLevelInstance>,
    top: TopBvh,
    /// The time of the queries without one.
    open: f32,
    stats: AccelStats,
}

impl TwoLevel {
    /// Build every mesh with `kind` and the top level over the instances.
    pub fn build(
        kind: AccelKind,
        meshes: &[MeshInput<'_>],
        instances: Vec<TwoLevelInstance>,
    ) -> Result<TwoLevel, AccelError> {
        let start = Instant::now();
        for inst in &instances {
            if inst.mesh as usize >= meshes.len() {
                return Err(AccelError::BadInstance(format!(
                    "instance of mesh {} but only {} meshes",
                    inst.mesh,
                    meshes.len()
                )));
            }
            let m = &inst.motion;
            let finite = |p: &InstancePose| {
                p.translate.is_finite() && p.rotate.is_finite() && p.scale.is_finite()
            };
            let positive = |p: &InstancePose| p.scale.cmpgt(Vec3::ZERO).all();
            if !(finite(&m.open) && finite(&m.close) && positive(&m.open) && positive(&m.close)) {
                return Err(AccelError::BadInstance(format!(
                    "instance of mesh {} (first triangle {}): pose not finite or scale not > 0",
                    inst.mesh, inst.first_prim
                )));
            }
            if !(m.shutter[0].is_finite() && m.shutter[1] >= m.shutter[0]) {
                return Err(AccelError::BadInstance(format!(
                    "instance of mesh {}: shutter {:?} must be finite with close >= open",
                    inst.mesh, m.shutter
                )));
            }
        }
        let built = meshes
            .iter()
            .map(|m| build_accel(kind, m.positions, m.triangles))
            .collect::<Result<Vec<_>, _>>()?;
        let local_bounds: Vec<Option<(Vec3, Vec3)>> = meshes
            .iter()
            .map(|m| {
                let mut it = m
                    .triangles
                    .iter()
                    .flatten()
                    .map(|&i| m.positions[i as usize]);
                let first = it.next()?;
                Some(it.fold((first, first), |(lo, hi), p| (lo.min(p), hi.max(p))))
            })
            .collect();
        // Instances of empty meshes get no leaf.
        let placed: Vec<TwoLevelInstance> = instances
            .into_iter()
            .filter(|i| local_bounds[i.mesh as usize].is_some())
            .collect();
        let boxes: Vec<(Vec3, Vec3)> = placed
            .iter()
            .map(|i| {
                i.motion
                    .swept_bounds(local_bounds[i.mesh as usize].unwrap())
            })
            .collect();
        let top = TopBvh::build(&boxes);
        let open = placed.first().map_or(0.0, |i| i.motion.shutter[0]);
        let triangles: usize = placed
            .iter()
            .map(|i| built[i.mesh as usize].stats().triangles)
            .sum();
        let mut stats = AccelStats {
            backend: format!("two-level({kind})"),
            triangles,
            nodes: top.nodes.len(),
            leaves: placed.len(),
            max_depth: top.depth,
            bytes: top.nodes.len() * std::mem::size_of::<TopNode>()
                + placed.len() * std::mem::size_of::<TwoLevelInstance>(),
            ..AccelStats::default()
        };
        for m in &built {
            let s = m.stats();
            stats.bytes += s.bytes;
            stats.cpu_bytes += s.cpu_bytes;
            stats.nodes += s.nodes;
            stats.leaves += s.leaves;
            stats.sah_cost += s.sah_cost;
        }
        stats.build_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(TwoLevel {
            meshes: built,
            instances: placed,
            top,
            open,
            stats,
        })
    }

    pub fn instances(&self) -> &[TwoLevelInstance] {
        &self.instances
    }
    pub fn meshes(&self) -> &[Box<dyn Accel>] {
        &self.meshes
    }
    pub fn top(&self) -> &TopBvh {
        &self.top
    }

    /// Closest (or, with `ANY`, any) hit at `time`. `counters` count top-level node boxes
    /// tested as node visits, plus the bottom structures' own counts.
    fn trace<const ANY: bool>(
        &self,
        ray: &Ray,
        time: f32,
        mut counters: Option<&mut TraversalCounters>,
    ) -> Hit {
        let mut best = Hit::miss();
        if self.top.nodes.is_empty() {
            return best;
        }
        let slab = TopSlab::new(ray);
        let tmax = |best: &Hit| best.t.min(ray.tmax);
        // Each stack entry: a node whose box the ray enters at `near` (tested when its
        // parent was opened, so a pop only compares `near` with the current best).
        let mut stack = [(0u32, 0.0f32); top::TOP_MAX_DEPTH + 2];
        let root = &self.top.nodes[0];
        if let Some(c) = counters.as_deref_mut() {
            c.node_visits += 1;
        }
        let Some(root_near) = slab.hit(root, tmax(&best)) else {
            return best;
        };
        stack[0] = (0, root_near);
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let (index, near) = stack[sp];
            if near > tmax(&best) {
                continue;
            }
            let node = &self.top.nodes[index as usize];
            if !node.is_leaf() {
                let (l, r) = (node.index, node.index + 1);
                if let Some(c) = counters.as_deref_mut() {
                    c.node_visits += 2;
                }
                let hl = slab.hit(&self.top.nodes[l as usize], tmax(&best));
                let hr = slab.hit(&self.top.nodes[r as usize], tmax(&best));
                // The nearer child goes on top, so it is opened first.
                match (hl, hr) {
                    (Some(a), Some(b)) => {
                        let (first, second) = if a <= b {
                            ((l, a), (r, b))
                        } else {
                            ((r, b), (l, a))
                        };
                        stack[sp] = second;
                        stack[sp + 1] = first;
                        sp += 2;
                    }
                    (Some(a), None) => {
                        stack[sp] = (l, a);
                        sp += 1;
                    }
                    (None, Some(b)) => {
                        stack[sp] = (r, b);
                        sp += 1;
                    }
                    (None, None) => {}
                }
                continue;
            }
            let inst = &self.instances[node.index as usize];
            let mut local = inst.motion.pose_at(time).ray_to_local(ray);
            local.tmax = best.t.min(ray.tmax);
            let mesh = &self.meshes[inst.mesh as usize];
            if ANY {
                let hit = match counters.as_deref_mut() {
                    Some(c) => mesh.occluded_counted(&local, c),
                    None => mesh.occluded(&local),
                };
                if hit {
                    best.t = 0.0;
                    best.prim = inst.first_prim;
                    return best;
                }
                continue;
            }
            let h = match counters.as_deref_mut() {
                Some(c) => mesh.intersect_counted(&local, c),
                None => mesh.intersect(&local),
            };
            if h.is_hit() {
                let prim = inst.first_prim + h.prim;
                if Hit::is_better(h.t, prim, best.t, best.prim) {
                    best = Hit { prim, ..h };
                }
            }
        }
        best
    }
}

impl Accel for TwoLevel {
    fn stats(&self) -> &AccelStats {
        &self.stats
    }
    fn intersect(&self, ray: &Ray) -> Hit {
        self.trace::<false>(ray, self.open, None)
    }
    fn occluded(&self, ray: &Ray) -> bool {
        self.trace::<true>(ray, self.open, None).is_hit()
    }
    fn intersect_counted(&self, ray: &Ray, c: &mut TraversalCounters) -> Hit {
        self.trace::<false>(ray, self.open, Some(c))
    }
    fn occluded_counted(&self, ray: &Ray, c: &mut TraversalCounters) -> bool {
        self.trace::<true>(ray, self.open, Some(c)).is_hit()
    }
    fn intersect_at(&self, ray: &Ray, time: f32) -> Hit {
        self.trace::<false>(ray, time, None)
    }
    fn occluded_at(&self, ray: &Ray, time: f32) -> bool {
        self.trace::<true>(ray, time, None).is_hit()
    }
    fn intersect_at_counted(&self, ray: &Ray, time: f32, c: &mut TraversalCounters) -> Hit {
        self.trace::<false>(ray, time, Some(c))
    }
    fn as_two_level(&self) -> Option<&TwoLevel> {
        Some(self)
    }
}
