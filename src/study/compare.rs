//! When two answers to the same ray agree: the accel contract's criterion (DESIGN.md §4),
//! as the accel tests apply it. Closest hit: both miss, or `t` within 1e-5 relative and the
//! same triangle, or a tie (the other triangle is hit at the same `t` by the watertight test
//! itself). Any hit: the same boolean.

use rayflow_accel::{intersect_triangle, Hit, Ray, RayPrecomp};
use rayflow_scenes::Scene;

fn rel_close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 1e-5 * a.abs().max(b.abs()).max(1e-30)
}

/// Does `got` agree with `want` for `ray`?
pub fn same_closest(scene: &Scene, ray: &Ray, got: &Hit, want: &Hit) -> bool {
    match (got.is_hit(), want.is_hit()) {
        (false, false) => true,
        (true, true) => {
            if !rel_close(got.t, want.t) {
                return false;
            }
            if got.prim == want.prim {
                return true;
            }
            // A tie: the reported triangle must really be hit at the reported t.
            let [a, b, c] = scene.triangle(got.prim as usize);
            let p = RayPrecomp::new(ray);
            matches!(intersect_triangle(&p, a, b, c, ray.tmin, ray.tmax), Some((t, _, _)) if t == got.t)
        }
        _ => false,
    }
}

/// Answers of one backend (or device) to one ray set.
#[derive(Clone, Debug)]
pub enum Answers {
    Closest(Vec<Hit>),
    Any(Vec<bool>),
}

impl Answers {
    pub fn len(&self) -> usize {
        match self {
            Answers::Closest(h) => h.len(),
            Answers::Any(o) => o.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Does ray `i` of `self` agree with ray `j` of `other`?
    pub fn agrees(&self, i: usize, other: &Answers, j: usize, scene: &Scene, ray: &Ray) -> bool {
        match (self, other) {
            (Answers::Closest(a), Answers::Closest(b)) => same_closest(scene, ray, &a[i], &b[j]),
            (Answers::Any(a), Answers::Any(b)) => a[i] == b[j],
            _ => false,
        }
    }
}
