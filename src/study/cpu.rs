//! CPU side of the study: trace a ray set with a backend on every core (rayon), best time of
//! a few repetitions, plus one counted pass for traversal steps and triangle tests per ray.

use std::time::Instant;

use rayflow_accel::{
    brute_force_intersect, brute_force_occluded, Accel, RaySet, TraversalCounters,
};
use rayflow_scenes::Scene;
use rayon::prelude::*;

use super::compare::Answers;

pub struct CpuTrace {
    pub answers: Answers,
    pub best_seconds: f64,
    pub steps_per_ray: f64,
    pub tests_per_ray: f64,
}

/// Rays per rayon task: large enough to amortise scheduling, small enough to balance.
const CHUNK: usize = 1024;

pub fn trace(accel: &dyn Accel, set: &RaySet, any_hit: bool, repetitions: u32) -> CpuTrace {
    let n = set.len();
    let mut best = f64::INFINITY;
    let mut answers = None;
    for _ in 0..repetitions.max(1) {
        let t0 = Instant::now();
        let a = if any_hit {
            Answers::Any(
                (0..n)
                    .into_par_iter()
                    .with_min_len(CHUNK)
                    .map(|i| accel.occluded(&set.ray(i)))
                    .collect(),
            )
        } else {
            Answers::Closest(
                (0..n)
                    .into_par_iter()
                    .with_min_len(CHUNK)
                    .map(|i| accel.intersect(&set.ray(i)))
                    .collect(),
            )
        };
        best = best.min(t0.elapsed().as_secs_f64());
        answers = Some(a);
    }
    let counters = (0..n)
        .into_par_iter()
        .with_min_len(CHUNK)
        .fold(TraversalCounters::default, |mut c, i| {
            let r = set.ray(i);
            if any_hit {
                accel.occluded_counted(&r, &mut c);
            } else {
                accel.intersect_counted(&r, &mut c);
            }
            c
        })
        .reduce(TraversalCounters::default, |mut a, b| {
            a.add(&b);
            a
        });
    let per = |x: u64| if n > 0 { x as f64 / n as f64 } else { 0.0 };
    CpuTrace {
        answers: answers.expect("at least one repetition"),
        best_seconds: best,
        steps_per_ray: per(counters.node_visits),
        tests_per_ray: per(counters.triangle_tests),
    }
}

/// Indices of the brute-force subsample: `size` rays evenly spread over the set.
pub fn subsample(n: usize, size: usize) -> Vec<usize> {
    let size = size.min(n);
    (0..size).map(|k| k * n / size.max(1)).collect()
}

/// Brute-force answers for the rays at `idx`.
pub fn brute_answers(scene: &Scene, set: &RaySet, idx: &[usize], any_hit: bool) -> Answers {
    let g = &scene.geometry;
    if any_hit {
        Answers::Any(
            idx.par_iter()
                .map(|&i| brute_force_occluded(&g.positions, &g.triangles, &set.ray(i)))
                .collect(),
        )
    } else {
        Answers::Closest(
            idx.par_iter()
                .map(|&i| brute_force_intersect(&g.positions, &g.triangles, &set.ray(i)))
                .collect(),
        )
    }
}

/// Mismatch counts of `got` (all rays of `set`): against brute force on the subsample `idx`
/// (`brute[k]` answers ray `idx[k]`), against `first` on every ray, and the union.
pub fn mismatches(
    scene: &Scene,
    set: &RaySet,
    got: &Answers,
    brute: &Answers,
    idx: &[usize],
    first: Option<&Answers>,
) -> (usize, usize, usize) {
    let mut bad = vec![false; set.len()];
    let vs_brute = idx
        .iter()
        .enumerate()
        .filter(|&(k, &i)| {
            let wrong = !got.agrees(i, brute, k, scene, &set.ray(i));
            bad[i] |= wrong;
            wrong
        })
        .count();
    let vs_first = match first {
        Some(f) => {
            let wrong: Vec<bool> = (0..set.len())
                .into_par_iter()
                .map(|i| !got.agrees(i, f, i, scene, &set.ray(i)))
                .collect();
            for (b, w) in bad.iter_mut().zip(&wrong) {
                *b |= *w;
            }
            wrong.iter().filter(|&&w| w).count()
        }
        None => 0,
    };
    (vs_brute, vs_first, bad.iter().filter(|&&b| b).count())
}
