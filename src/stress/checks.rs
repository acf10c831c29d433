//! The stress checks on the CPU: backends against a reference backend and brute force,
//! leaks through closed meshes, self-intersection per offset method.

use rayflow_accel::{Accel, Hit, RaySet};
use rayon::prelude::*;
use serde::Serialize;

use super::rays::{OffsetMethod, Spawn};

/// One backend compared with the reference on a ray set.
#[derive(Clone, Debug, Serialize)]
pub struct BackendMismatch {
    pub backend: String,
    pub rays: usize,
    /// Rays whose closest hit (t, prim, u, v) differs.
    pub closest: u64,
    /// Rays whose any-hit answer differs.
    pub occluded: u64,
    pub build_seconds: f64,
    /// Seconds of the closest and any-hit queries of this comparison.
    pub trace_seconds: f64,
}

impl BackendMismatch {
    pub fn total(&self) -> u64 {
        self.closest + self.occluded
    }
}

/// Closest hits and any-hit answers of `accel` for every ray, and the seconds it took.
pub fn trace_all(accel: &dyn Accel, rays: &RaySet) -> (Vec<Hit>, Vec<bool>, f64) {
    let t0 = std::time::Instant::now();
    let hits: Vec<Hit> = (0..rays.len())
        .into_par_iter()
        .map(|i| accel.intersect(&rays.ray(i)))
        .collect();
    let occ: Vec<bool> = (0..rays.len())
        .into_par_iter()
        .map(|i| accel.occluded(&rays.ray(i)))
        .collect();
    (hits, occ, t0.elapsed().as_secs_f64())
}

/// The reference's own consistency: any-hit must equal "closest hit exists".
pub fn self_consistency(name: &str, hits: &[Hit], occ: &[bool]) -> BackendMismatch {
    BackendMismatch {
        backend: format!("{name} any-hit vs closest"),
        rays: hits.len(),
        closest: 0,
        occluded: hits
            .iter()
            .zip(occ)
            .filter(|(h, o)| h.is_hit() != **o)
            .count() as u64,
        build_seconds: 0.0,
        trace_seconds: 0.0,
    }
}

/// `accel` against the reference answers on the first `limit` rays.
pub fn compare(
    name: &str,
    accel: &dyn Accel,
    rays: &RaySet,
    limit: usize,
    want_hits: &[Hit],
    want_occ: &[bool],
    build_seconds: f64,
) -> BackendMismatch {
    let n = limit.min(rays.len());
    let t0 = std::time::Instant::now();
    let (closest, occluded) = (0..n)
        .into_par_iter()
        .map(|i| {
            let r = rays.ray(i);
            let h = accel.intersect(&r);
            let o = accel.occluded(&r);
            (
                (!same_hit(&h, &want_hits[i])) as u64,
                (o != want_occ[i]) as u64,
            )
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    BackendMismatch {
        backend: name.to_string(),
        rays: n,
        closest,
        occluded,
        build_seconds,
        trace_seconds: t0.elapsed().as_secs_f64(),
    }
}

/// Bit-exact equality of two hits (a miss equals a miss).
pub fn same_hit(a: &Hit, b: &Hit) -> bool {
    a.prim == b.prim
        && (!a.is_hit()
            || (a.t.to_bits() == b.t.to_bits()
                && a.u.to_bits() == b.u.to_bits()
                && a.v.to_bits() == b.v.to_bits()))
}

/// Leaks of one closed mesh's rays.
#[derive(Clone, Debug, Serialize)]
pub struct LeakCount {
    pub mesh: String,
    pub rays: usize,
    /// Closest hit missing, or on an object outside the mesh.
    pub escaped: u64,
    /// Any-hit query (tmax = inf) answered "not occluded".
    pub unoccluded: u64,
    /// Grazing rays among `rays`, and the escaped ones among them.
    pub grazing_rays: usize,
    pub grazing_escaped: u64,
    /// Of the escaped rays, those brute force also lets out (a hole in the triangle test
    /// or the mesh, not in the traversal).
    pub brute_escaped: u64,
    /// The first few escaped rays, to reproduce them.
    pub examples: Vec<LeakExample>,
}

#[derive(Clone, Debug, Serialize)]
pub struct LeakExample {
    /// `[ox, oy, oz, tmin, dx, dy, dz, tmax]`, as in a RaySet.
    pub ray: [f32; 8],
    /// The reference's hit (prim, t, object; prim = u32::MAX for a miss).
    pub prim: u32,
    pub t: f32,
    pub object: Option<u32>,
    pub brute_prim: u32,
    pub brute_t: f32,
}

/// Count the leaks of `rays` (from inside a mesh whose allowed first hits are `objects`).
pub fn leaks(
    accel: &dyn Accel,
    brute: &dyn Accel,
    tri_object: &[u32],
    mesh: &str,
    objects: &[u32],
    rays: &RaySet,
    grazing: &[bool],
) -> LeakCount {
    let escapes = |h: &Hit| !h.is_hit() || !objects.contains(&tri_object[h.prim as usize]);
    let (escaped, unoccluded) = (0..rays.len())
        .into_par_iter()
        .map(|i| {
            let r = rays.ray(i);
            let h = accel.intersect(&r);
            let unocc = !accel.occluded(&r);
            (escapes(&h) as u64, unocc as u64)
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    let mut brute_escaped = 0;
    let mut grazing_escaped = 0;
    let mut examples = Vec::new();
    if escaped + unoccluded > 0 {
        // Rare: look at each leaked ray with brute force.
        for i in 0..rays.len() {
            let r = rays.ray(i);
            let h = accel.intersect(&r);
            if !escapes(&h) {
                continue;
            }
            let b = brute.intersect(&r);
            brute_escaped += escapes(&b) as u64;
            grazing_escaped += grazing.get(i).copied().unwrap_or(false) as u64;
            if examples.len() < 8 {
                examples.push(LeakExample {
                    ray: rays.rays[i],
                    prim: h.prim,
                    t: h.t,
                    object: h.is_hit().then(|| tri_object[h.prim as usize]),
                    brute_prim: b.prim,
                    brute_t: b.t,
                });
            }
        }
    }
    LeakCount {
        mesh: mesh.to_string(),
        rays: rays.len(),
        escaped,
        unoccluded,
        grazing_rays: grazing.iter().filter(|&&g| g).count(),
        grazing_escaped,
        brute_escaped,
        examples,
    }
}

/// Spawned rays of one offset method that hit their own origin triangle.
#[derive(Clone, Debug, Serialize)]
pub struct SelfHits {
    pub method: OffsetMethod,
    pub name: &'static str,
    pub rays: usize,
    pub self_hits: u64,
}

impl SelfHits {
    pub fn rate(&self) -> f64 {
        self.self_hits as f64 / self.rays.max(1) as f64
    }
}

/// Closest hits of `rays` that are the spawn's own triangle.
pub fn self_hits_of(hits: &[Hit], spawns: &[Spawn]) -> u64 {
    hits.iter()
        .zip(spawns)
        .filter(|(h, s)| h.is_hit() && h.prim == s.prim)
        .count() as u64
}

/// Self-intersections of `spawns` under `method`, traced with `accel`.
pub fn self_hits(accel: &dyn Accel, spawns: &[Spawn], method: OffsetMethod) -> SelfHits {
    let rays = super::rays::spawn_rays(spawns, method);
    let hits: Vec<Hit> = (0..rays.len())
        .into_par_iter()
        .map(|i| accel.intersect(&rays.ray(i)))
        .collect();
    SelfHits {
        method,
        name: method.name(),
        rays: spawns.len(),
        self_hits: self_hits_of(&hits, spawns),
    }
}
