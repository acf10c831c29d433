//! Where a BVH2 build's time goes: builds a mesh (an OBJ, default the Conference room of
//! ../shared/scenes) several times for the CPU and prints each build's phases, then the
//! fastest total and the process's CPU seconds per build (all threads: on a machine shared
//! with other work, the figure that other processes inflate least). `cargo run --release -p rayflow-accel --example build_phases -- [OBJ] [RUNS]`

#[path = "../tests/common/mod.rs"]
mod common;

use std::path::PathBuf;

use rayflow_accel::{Accel, Bvh2, Bvh2Quality};

/// User + system CPU seconds of this process so far (Linux `/proc/self/stat`, clock ticks).
fn process_cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the parenthesised command name: utime and stime are the 12th and 13th.
    let rest = s.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<f64> = rest
        .split_whitespace()
        .skip(11)
        .take(2)
        .filter_map(|x| x.parse().ok())
        .collect();
    if f.len() == 2 {
        (f[0] + f[1]) / 100.0
    } else {
        f64::NAN
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let path = args.next().map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(common::WORKSPACE).join("../shared/scenes/conference/conference.obj.gz")
    });
    let runs: usize = match args.next() {
        Some(s) => match s.parse() {
            Ok(n) if n > 0 => n,
            _ => {
                eprintln!("RUNS must be a positive integer, not '{s}'");
                std::process::exit(2);
            }
        },
        None => 7,
    };
    let Some(mesh) = common::load_obj(&path) else {
        eprintln!("cannot read {}", path.display());
        std::process::exit(2);
    };
    println!(
        "{}: {} triangles, {} rayon threads",
        path.display(),
        mesh.triangles.len(),
        rayon::current_num_threads()
    );
    let mut best = f64::INFINITY;
    let cpu0 = process_cpu_seconds();
    for _ in 0..runs {
        let bvh = match Bvh2::build(Bvh2Quality::Fast, &mesh.positions, &mesh.triangles) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("build failed: {e}");
                std::process::exit(1);
            }
        };
        // FNV-1a of the node and triangle arrays: equal digests, the same tree and layout.
        let digest = |bytes: &[u8]| {
            bytes.iter().fold(0xcbf29ce484222325u64, |h, &b| {
                (h ^ b as u64).wrapping_mul(0x100000001b3)
            })
        };
        println!(
            "{}; digest nodes {:016x} tris {:016x}",
            bvh.stats(),
            digest(bvh.nodes_bytes()),
            digest(bvh.tris_bytes())
        );
        best = best.min(bvh.stats().build_ms);
    }
    let cpu = (process_cpu_seconds() - cpu0) / runs as f64;
    println!(
        "fastest build: {best:.1} ms; {:.1} CPU ms per build",
        cpu * 1e3
    );
}
