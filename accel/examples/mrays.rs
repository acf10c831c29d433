//! Quick single-thread CPU throughput of the BVH2 backends.
//!
//! `cargo run --release -p rayflow-accel --example mrays [scene...]`, scenes: `teapot`
//! (Cornell teapot, 16k tris), `conference` (275k), `bunny` (69k); default: teapot conference.
//! Rays: primary rays from the scene camera (`camera.json`), and incoherent diffuse rays
//! (cosine-distributed about the geometric normal, origin offset with offset_ray_origin) from
//! the primary hits. Each set is traced single-threaded, closest hit and any hit, best of 3.
//! Mrays/s/core uses this thread's CPU time (so a loaded machine does not count other
//! processes' time slices against us); "wall" uses wall time.
//!
//! Flags: `--quick` (one pass, for valgrind), `--tune slow:8:3,fast:4:1` (build with obvhs
//! preset fast|med|slow|vslow, max leaf size, collapse traversal cost instead of the two
//! AccelKinds); `--features baseline-traversal` times the baseline-SSE build of the traversal.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayflow_accel::*;

fn load_obj(path: &Path) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let text = if path.extension().is_some_and(|e| e == "gz") {
        let mut s = String::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_string(&mut s)
            .unwrap();
        s
    } else {
        String::from_utf8(bytes).unwrap()
    };
    let (mut p, mut t) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).map(|s| s.parse().unwrap()).collect();
                p.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let n = p.len() as i64;
                let idx: Vec<u32> = it
                    .map(|s| {
                        let i: i64 = s.split('/').next().unwrap().parse().unwrap();
                        (if i < 0 { n + i } else { i - 1 }) as u32
                    })
                    .collect();
                for k in 1..idx.len() - 1 {
                    t.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    (p, t)
}

/// eye, target, up, vfov_deg, width, height
type Camera = ([f32; 3], [f32; 3], [f32; 3], f32, usize, usize);

/// Minimal camera.json reader.
fn load_camera(path: &Path) -> Option<Camera> {
    let s = std::fs::read_to_string(path).ok()?;
    let nums = |key: &str| -> Vec<f32> {
        let i = s.find(&format!("\"{key}\"")).unwrap() + key.len() + 2;
        let rest = &s[i..];
        let rest = &rest[rest.find(':').unwrap() + 1..];
        let end = rest
            .find(|c| c == ']' || c == ',' && !rest.trim_start().starts_with('['))
            .unwrap_or(rest.len());
        let body = if rest.trim_start().starts_with('[') {
            &rest[rest.find('[').unwrap() + 1..rest.find(']').unwrap()]
        } else {
            &rest[..end]
        };
        body.split(',')
            .map(|x| x.trim().trim_end_matches('}').trim().parse().unwrap())
            .collect()
    };
    let v3 = |k: &str| {
        let n = nums(k);
        [n[0], n[1], n[2]]
    };
    Some((
        v3("eye"),
        v3("target"),
        v3("up"),
        nums("vfov_deg")[0],
        nums("width")[0] as usize,
        nums("height")[0] as usize,
    ))
}

fn primary_rays(cam: Camera, w: usize, h: usize) -> Vec<Ray> {
    let (eye, target, up, vfov, _, _) = cam;
    let eye = Vec3::from(eye);
    let f = (Vec3::from(target) - eye).normalize();
    let r = f.cross(Vec3::from(up)).normalize();
    let u = r.cross(f);
    let th = (vfov.to_radians() * 0.5).tan();
    let aspect = w as f32 / h as f32;
    let mut rays = Vec::with_capacity(w * h);
    for j in 0..h {
        for i in 0..w {
            let x = (2.0 * (i as f32 + 0.5) / w as f32 - 1.0) * th * aspect;
            let y = (1.0 - 2.0 * (j as f32 + 0.5) / h as f32) * th;
            rays.push(Ray::new(eye, (f + r * x + u * y).normalize()));
        }
    }
    rays
}

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) * (1.0 / 16777216.0)
    }
}

fn diffuse_rays(primary: &[Ray], accel: &dyn Accel, p: &[Vec3], t: &[[u32; 3]]) -> Vec<Ray> {
    let mut rng = Rng(17);
    let mut out = Vec::new();
    for r in primary {
        let h = accel.intersect(r);
        if !h.is_hit() {
            continue;
        }
        let tri = t[h.prim as usize];
        let (a, b, c) = (p[tri[0] as usize], p[tri[1] as usize], p[tri[2] as usize]);
        let mut n = (b - a).cross(c - a).normalize();
        if n.dot(r.dir) > 0.0 {
            n = -n;
        }
        let hp = a * (1.0 - h.u - h.v) + b * h.u + c * h.v;
        let o = offset_ray_origin(hp, n);
        // cosine-weighted about n
        let (u1, u2) = (rng.f(), rng.f());
        let (rr, phi) = (u1.sqrt(), 2.0 * std::f32::consts::PI * u2);
        let tx = if n.x.abs() > 0.5 { Vec3::Y } else { Vec3::X }
            .cross(n)
            .normalize();
        let ty = n.cross(tx);
        let d = tx * (rr * phi.cos()) + ty * (rr * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt();
        out.push(Ray::new(o, d));
    }
    out
}

/// CPU time of this thread in seconds (from /proc/thread-self/schedstat, ns resolution), so
/// that a loaded machine does not distort the per-core numbers; falls back to wall time.
fn cpu_now() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    Some(s.split_whitespace().next()?.parse::<f64>().ok()? * 1e-9)
}

struct Clock(Instant, Option<f64>);
impl Clock {
    fn start() -> Clock {
        Clock(Instant::now(), cpu_now())
    }
    /// (wall, cpu) seconds
    fn stop(&self) -> (f64, f64) {
        let wall = self.0.elapsed().as_secs_f64();
        let cpu = match (self.1, cpu_now()) {
            (Some(a), Some(b)) => b - a,
            _ => wall,
        };
        (wall, cpu)
    }
}

fn bench(label: &str, accel: &dyn Accel, rays: &[Ray], quick: bool) {
    // closest hit
    let mut best = (f64::MAX, f64::MAX);
    let mut hits = 0;
    let reps = if quick {
        1
    } else {
        (2_000_000 / rays.len()).clamp(1, 50)
    };
    let rounds = if quick { 1 } else { 3 };
    for _ in 0..rounds {
        let c = Clock::start();
        hits = 0;
        for _ in 0..reps {
            for r in rays {
                hits += accel.intersect(r).is_hit() as usize;
            }
        }
        let (w, cpu) = c.stop();
        best = (best.0.min(w), best.1.min(cpu));
    }
    let n = (rays.len() * reps) as f64;
    let mut best_o = (f64::MAX, f64::MAX);
    for _ in 0..rounds {
        let c = Clock::start();
        let mut occ = 0usize;
        for _ in 0..reps {
            for r in rays {
                occ += accel.occluded(r) as usize;
            }
        }
        std::hint::black_box(occ);
        let (w, cpu) = c.stop();
        best_o = (best_o.0.min(w), best_o.1.min(cpu));
    }
    let mut c = TraversalCounters::default();
    for r in rays {
        accel.intersect_counted(r, &mut c);
    }
    println!(
        "  {label:<8} {:>7} rays, {:>5.1}% hit | closest {:>6.2} Mrays/s/core ({:>5.2} wall) | any {:>6.2} ({:>5.2} wall) | {:.1} nodes, {:.1} tris /ray",
        rays.len(),
        100.0 * hits as f64 / n,
        n / best.1 / 1e6,
        n / best.0 / 1e6,
        n / best_o.1 / 1e6,
        n / best_o.0 / 1e6,
        c.node_visits as f64 / rays.len() as f64,
        c.triangle_tests as f64 / rays.len() as f64
    );
}

fn main() {
    let shared = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/scenes"));
    let (mut scenes, mut quick, mut tune) = (Vec::new(), false, None);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--quick" => quick = true,
            "--tune" => tune = Some(args.next().expect("--tune needs a spec")),
            _ => scenes.push(a),
        }
    }
    if scenes.is_empty() {
        scenes = vec!["teapot".into(), "conference".into()];
    }
    for s in scenes {
        let (obj, cam) = match s.as_str() {
            "teapot" => ("cornell_teapot/scene.obj", "cornell_teapot/camera.json"),
            "conference" => ("conference/conference.obj.gz", "conference/camera.json"),
            "bunny" => ("bunny/bunny.obj.gz", "cornell_teapot/camera.json"),
            "cornell" => ("cornell/scene.obj", "cornell/camera.json"),
            other => panic!("unknown scene {other}"),
        };
        let (p, t) = load_obj(&shared.join(obj));
        let cam = load_camera(&shared.join(cam)).expect("camera");
        let (w, h) = if s == "bunny" {
            (512, 512)
        } else {
            (cam.4, cam.5)
        };
        let mut cam = cam;
        if s == "bunny" {
            // look at the bunny
            let (lo, hi) = p.iter().fold(
                (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
                |(l, h), v| (l.min(*v), h.max(*v)),
            );
            let c = (lo + hi) * 0.5;
            cam.0 = (c + Vec3::new(0.0, 0.0, (hi - lo).max_element() * 2.5)).to_array();
            cam.1 = c.to_array();
        }
        println!("{s}: {} triangles, {}x{} primary rays", t.len(), w, h);
        let mut accels: Vec<Box<dyn Accel>> = Vec::new();
        if let Some(spec) = &tune {
            // base:leaf:cost,... with base in fast|slow|vslow|med
            for item in spec.split(',') {
                let f: Vec<&str> = item.split(':').collect();
                let mut prm = match f[0] {
                    "fast" => BvhBuildParams::fast_build(),
                    "med" => BvhBuildParams::medium_build(),
                    "slow" => BvhBuildParams::slow_build(),
                    _ => BvhBuildParams::very_slow_build(),
                };
                prm.max_prims_per_leaf = f[1].parse().unwrap();
                prm.collapse_traversal_cost = f[2].parse().unwrap();
                accels.push(Box::new(
                    Bvh2::build_with_params(item, prm, &p, &t).unwrap(),
                ));
            }
        } else {
            for kind in [AccelKind::Bvh2Fast, AccelKind::Bvh2Hq] {
                accels.push(build_accel(kind, &p, &t).unwrap());
            }
        }
        for accel in accels {
            println!(" {}", accel.stats());
            let primary = primary_rays(cam, w, h);
            bench("primary", accel.as_ref(), &primary, quick);
            let diffuse = diffuse_rays(&primary, accel.as_ref(), &p, &t);
            bench("diffuse", accel.as_ref(), &diffuse, quick);
        }
    }
}
