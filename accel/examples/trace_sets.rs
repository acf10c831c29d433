//! Traversal throughput per CPU second on saved ray sets (`rayflow study accel --out DIR`
//! writes them): builds a BVH2 over an OBJ and traces each set on one thread, timing the
//! thread's own CPU time (Linux `/proc/thread-self/schedstat`), which other processes on a
//! shared machine do not inflate as they do wall time.
//! `cargo run --release -p rayflow-accel --example trace_sets -- OBJ DIR [REPETITIONS]`

#[path = "../tests/common/mod.rs"]
mod common;

use std::path::PathBuf;

use rayflow_accel::{Accel, Bvh2, Bvh2Quality, RaySet};

/// This thread's CPU time in seconds.
fn thread_cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap_or_default();
    let ns: f64 = s
        .split_whitespace()
        .next()
        .and_then(|x| x.parse().ok())
        .unwrap_or(f64::NAN);
    ns * 1e-9
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        eprintln!("usage: trace_sets OBJ RAYSET_DIR [REPETITIONS]");
        std::process::exit(2);
    }
    let reps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3).max(1);
    let Some(mesh) = common::load_obj(&PathBuf::from(&args[0])) else {
        eprintln!("cannot read {}", args[0]);
        std::process::exit(2);
    };
    let bvh =
        Bvh2::build(Bvh2Quality::Fast, &mesh.positions, &mesh.triangles).unwrap_or_else(|e| {
            eprintln!("build failed: {e}");
            std::process::exit(1);
        });
    println!("{}", bvh.stats());
    for kind in ["primary", "shadow", "diffuse"] {
        let path = PathBuf::from(&args[1]).join(format!("rays_{kind}.bin"));
        let set = match RaySet::load(&path) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{}: {e}", path.display());
                continue;
            }
        };
        let rays: Vec<_> = (0..set.len()).map(|i| set.ray(i)).collect();
        let any = kind == "shadow";
        let mut best = f64::INFINITY;
        let mut checksum = 0u64;
        for _ in 0..reps {
            let t0 = thread_cpu_seconds();
            let mut sum = 0u64;
            for r in &rays {
                if any {
                    sum += bvh.occluded(r) as u64;
                } else {
                    sum = sum.wrapping_add(bvh.intersect(r).prim as u64);
                }
            }
            best = best.min(thread_cpu_seconds() - t0);
            checksum = sum;
        }
        println!(
            "{kind}: {} rays, {:.2} Mrays per CPU second (one thread), checksum {checksum}",
            rays.len(),
            rays.len() as f64 / best * 1e-6
        );
    }
}
