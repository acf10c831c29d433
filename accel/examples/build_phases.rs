//! Where a BVH2 build's time goes: builds a mesh (an OBJ, default the Conference room of
//! ../shared/scenes) several times for the CPU and prints each build's phases, then the
//! fastest total and the process's CPU seconds per build (all threads: on a machine shared
//! with other work, the figure that other processes inflate least). MESH is an OBJ path or
//! `sphere:N` (a noisy cube-sphere of about N triangles, like `rayflow study build`'s).
//! MESH may also be `field:N` (`stress:big`'s shape: spheres of 80 triangles on a grid over a
//! ground quad, under a light quad). BUILDER is `chunked` (the default; MAX_CHUNK its chunk
//! size) or `ploc` ([`rayflow_accel::Bvh2Builder`]).
//! `cargo run --release -p rayflow-accel --example build_phases -- [MESH] [RUNS] [BUILDER [MAX_CHUNK]]`

#[path = "../tests/common/mod.rs"]
mod common;

use std::path::PathBuf;

use rayflow_accel::{Accel, AccelUse, Bvh2, Bvh2Builder, Bvh2Quality, Vec3};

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

/// `stress:big`'s shape: about N triangles as spheres of 80 (8×6 segments; radius 0.5 to
/// 1.4) on a jittered grid of spacing 3 over a ground quad, under a light quad as large.
fn sphere_field(n: usize) -> common::Mesh {
    let count = ((n - 4) / 80).max(1);
    let side = (count as f64).sqrt().ceil() as usize;
    let extent = side as f32 * 3.0;
    let mut mesh = common::Mesh {
        name: format!("field:{n}"),
        ..Default::default()
    };
    let (lo, hi) = (-10.0, extent + 10.0);
    for y in [0.0, 0.25 * extent + 40.0] {
        let q = [
            Vec3::new(lo, y, lo),
            Vec3::new(hi, y, lo),
            Vec3::new(hi, y, hi),
            Vec3::new(lo, y, hi),
        ];
        mesh.push_tri(q[0], q[1], q[2]);
        mesh.push_tri(q[0], q[2], q[3]);
    }
    let mut rng = common::Rng::new(14);
    for k in 0..count {
        let (i, j) = (k % side, k / side);
        let r = rng.range(0.5, 1.4);
        let c = Vec3::new(
            (i as f32 + 0.5) * 3.0 + rng.range(-0.05, 0.05),
            r + 0.01,
            (j as f32 + 0.5) * 3.0 + rng.range(-0.05, 0.05),
        );
        let p = |a: usize, b: usize| {
            let (th, ph) = (
                std::f32::consts::PI * a as f32 / 6.0,
                std::f32::consts::TAU * b as f32 / 8.0,
            );
            c + r * Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin())
        };
        for a in 0..6 {
            for b in 0..8 {
                let (p00, p01, p10, p11) = (p(a, b), p(a, b + 1), p(a + 1, b), p(a + 1, b + 1));
                if a > 0 {
                    mesh.push_tri(p00, p10, p01);
                }
                if a < 5 {
                    mesh.push_tri(p01, p10, p11);
                }
            }
        }
    }
    mesh
}

/// A closed, noisy cube-sphere of 12·m² triangles, m = round(sqrt(target / 12)).
fn noisy_sphere(target: usize) -> common::Mesh {
    let m = ((target as f64 / 12.0).sqrt().round() as usize).max(1);
    let noise = |p: Vec3| {
        let h = (p.x * 12.9898 + p.y * 78.233 + p.z * 37.719).sin() * 43758.547;
        1.0 + 0.1 * (7.0 * p.x).sin() * (9.0 * p.y).sin() * (11.0 * p.z).sin()
            + 0.01 * (h - h.floor() - 0.5)
    };
    let mut mesh = common::Mesh {
        name: format!("sphere:{target}"),
        ..Default::default()
    };
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let base = mesh.positions.len() as u32;
            for i in 0..=m {
                for j in 0..=m {
                    let mut c = [0.0f32; 3];
                    c[axis] = sign;
                    c[(axis + 1) % 3] = -1.0 + 2.0 * i as f32 / m as f32;
                    c[(axis + 2) % 3] = -1.0 + 2.0 * j as f32 / m as f32;
                    let d = Vec3::from_array(c).normalize();
                    mesh.positions.push(d * noise(d));
                }
            }
            let id = |i: usize, j: usize| base + (i * (m + 1) + j) as u32;
            for i in 0..m {
                for j in 0..m {
                    let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                    if sign > 0.0 {
                        mesh.triangles.extend([[a, b, c], [a, c, d]]);
                    } else {
                        mesh.triangles.extend([[a, c, b], [a, d, c]]);
                    }
                }
            }
        }
    }
    mesh
}

fn main() {
    let mut args = std::env::args().skip(1);
    let arg = args.next();
    let sphere = arg.as_deref().and_then(|a| a.strip_prefix("sphere:"));
    let field = arg.as_deref().and_then(|a| a.strip_prefix("field:"));
    let path = arg.as_deref().map(PathBuf::from).unwrap_or_else(|| {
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
    let builder = match args.next().as_deref() {
        None | Some("chunked") => match args.next().map(|c| c.parse::<usize>()) {
            None => Bvh2Builder::CHUNKED,
            Some(Ok(max_chunk)) if max_chunk > 0 => Bvh2Builder::Chunked { max_chunk },
            Some(_) => {
                eprintln!("MAX_CHUNK must be a positive integer");
                std::process::exit(2);
            }
        },
        Some("ploc") => Bvh2Builder::Ploc,
        Some(b) => {
            eprintln!("BUILDER is chunked or ploc, not '{b}'");
            std::process::exit(2);
        }
    };
    let mesh = match field.map(|n| n.parse::<usize>()) {
        Some(Ok(n)) if n >= 100 => sphere_field(n),
        Some(_) => {
            eprintln!("field:N needs N >= 100");
            std::process::exit(2);
        }
        None => match sphere {
            Some(n) => match n.parse::<usize>() {
                Ok(n) if n >= 12 => noisy_sphere(n),
                _ => {
                    eprintln!("sphere:N needs N >= 12, not '{n}'");
                    std::process::exit(2);
                }
            },
            None => match common::load_obj(&path) {
                Some(m) => m,
                None => {
                    eprintln!("cannot read {}", path.display());
                    std::process::exit(2);
                }
            },
        },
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
        let bvh = match Bvh2::build_with(
            builder,
            Bvh2Quality::Fast,
            &mesh.positions,
            &mesh.triangles,
            AccelUse::Cpu,
        ) {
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
