//! `rayflow study build`: build time per triangle against the triangle count N, on generated
//! meshes (noisy cube-spheres, 12·m² triangles), for every builder. An O(N log N) build has a
//! time per triangle that grows like log N; the table gives `ns/(tri·log2 N)` (flat for
//! O(N log N)) and the growth of the time per triangle from the smallest to the largest N
//! beside the growth of log2 N.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use glam::Vec3;
use rayflow_accel::build_accel;
use serde::Serialize;

use crate::plot::{loglog_chart, ErrPoint, LineSeries};

#[derive(Args, Debug, Clone)]
pub struct BuildStudyArgs {
    /// Triangle counts (k and M suffixes), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "10k,30k,100k,300k,1M")]
    pub sizes: Vec<String>,
    /// Builders, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "bvh2,bvh2-hq,kdtree,kdtree-clip"
    )]
    pub backends: Vec<String>,
    /// Builds per size (the fastest counts; builds over 5 s run once).
    #[arg(long, default_value_t = 3)]
    pub repetitions: u32,
    /// Output folder.
    #[arg(long, default_value = "study-build")]
    pub out: PathBuf,
}

pub fn parse_size(s: &str) -> Result<usize> {
    let t = s.trim().to_ascii_lowercase();
    let (num, mul) = if let Some(n) = t.strip_suffix('m') {
        (n, 1_000_000.0)
    } else if let Some(n) = t.strip_suffix('k') {
        (n, 1_000.0)
    } else {
        (t.as_str(), 1.0)
    };
    let v: f64 = num
        .parse()
        .with_context(|| format!("--sizes: '{s}' is not a number (like 30k or 1M)"))?;
    let n = (v * mul).round();
    if !(12.0..=50e6).contains(&n) {
        bail!("--sizes: '{s}' must be between 12 and 50M triangles");
    }
    Ok(n as usize)
}

/// A closed, noisy cube-sphere with about `target` triangles (exactly 12·m²).
pub fn noisy_sphere(target: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let m = ((target as f64 / 12.0).sqrt().round() as usize).max(1);
    let mut pos = Vec::with_capacity(6 * (m + 1) * (m + 1));
    let mut tris = Vec::with_capacity(12 * m * m);
    let noise = |p: Vec3| {
        let h = (p.x * 12.9898 + p.y * 78.233 + p.z * 37.719).sin() * 43758.547;
        1.0 + 0.1 * (7.0 * p.x).sin() * (9.0 * p.y).sin() * (11.0 * p.z).sin()
            + 0.01 * (h - h.floor() - 0.5)
    };
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let base = pos.len() as u32;
            for i in 0..=m {
                for j in 0..=m {
                    let u = -1.0 + 2.0 * i as f32 / m as f32;
                    let v = -1.0 + 2.0 * j as f32 / m as f32;
                    let mut c = [0.0f32; 3];
                    c[axis] = sign;
                    c[(axis + 1) % 3] = u;
                    c[(axis + 2) % 3] = v;
                    let d = Vec3::from_array(c).normalize();
                    pos.push(d * noise(d));
                }
            }
            let id = |i: usize, j: usize| base + (i * (m + 1) + j) as u32;
            for i in 0..m {
                for j in 0..m {
                    let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                    if sign > 0.0 {
                        tris.push([a, b, c]);
                        tris.push([a, c, d]);
                    } else {
                        tris.push([a, c, b]);
                        tris.push([a, d, c]);
                    }
                }
            }
        }
    }
    (pos, tris)
}

#[derive(Clone, Debug, Serialize)]
pub struct BuildRow {
    pub backend: String,
    pub triangles: usize,
    pub build_ms: f64,
    pub ns_per_tri: f64,
    pub ns_per_tri_log2n: f64,
    pub nodes: usize,
    pub bytes: usize,
    pub depth: u32,
    pub sah_cost: f64,
    pub runs: u32,
    /// Wall milliseconds of the fastest build's phases, in order (empty where the builder
    /// does not time them).
    pub phases: Vec<(String, f64)>,
}

pub fn run(a: &BuildStudyArgs) -> Result<()> {
    let kinds = super::parse_backends(&a.backends)?;
    let mut sizes: Vec<usize> = a
        .sizes
        .iter()
        .map(|s| parse_size(s))
        .collect::<Result<_>>()?;
    sizes.sort_unstable();
    sizes.dedup();
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut rows = Vec::new();
    for &n in &sizes {
        let (pos, tris) = noisy_sphere(n);
        for &kind in &kinds {
            let mut best: Option<(f64, rayflow_accel::AccelStats)> = None;
            let mut runs = 0;
            for _ in 0..a.repetitions.max(1) {
                let t0 = Instant::now();
                let accel = build_accel(kind, &pos, &tris)?;
                let ms = t0.elapsed().as_secs_f64() * 1e3;
                runs += 1;
                if best.as_ref().is_none_or(|b| ms < b.0) {
                    best = Some((ms, accel.stats().clone()));
                }
                if ms > 5000.0 {
                    break;
                }
            }
            let (ms, st) = best.expect("one build");
            let nt = tris.len();
            let ns_per_tri = ms * 1e6 / nt as f64;
            let row = BuildRow {
                backend: kind.name().to_string(),
                triangles: nt,
                build_ms: ms,
                ns_per_tri,
                ns_per_tri_log2n: ns_per_tri / (nt as f64).log2(),
                nodes: st.nodes,
                bytes: st.bytes,
                depth: st.max_depth,
                sah_cost: st.sah_cost as f64,
                runs,
                phases: st
                    .build_phases
                    .iter()
                    .map(|&(name, ms)| (name.to_string(), ms))
                    .collect(),
            };
            eprintln!(
                "study build: {} {} tris {:.1} ms ({:.0} ns/tri){}",
                row.backend,
                nt,
                ms,
                ns_per_tri,
                phase_list(&row.phases)
            );
            rows.push(row);
        }
    }
    let md = markdown(
        &rows,
        &kinds
            .iter()
            .map(|k| k.name().to_string())
            .collect::<Vec<_>>(),
    );
    std::fs::write(a.out.join("build.md"), &md)?;
    let mut csv = String::from(
        "backend,triangles,build_ms,ns_per_tri,ns_per_tri_log2n,nodes,bytes,depth,sah_cost,runs\n",
    );
    for r in &rows {
        csv.push_str(&format!(
            "{},{},{:.3},{:.2},{:.3},{},{},{},{:.3},{}\n",
            r.backend,
            r.triangles,
            r.build_ms,
            r.ns_per_tri,
            r.ns_per_tri_log2n,
            r.nodes,
            r.bytes,
            r.depth,
            r.sah_cost,
            r.runs
        ));
    }
    std::fs::write(a.out.join("build.csv"), csv)?;
    std::fs::write(
        a.out.join("build.json"),
        serde_json::to_string_pretty(&rows)?,
    )?;
    let series: Vec<LineSeries> = kinds
        .iter()
        .map(|k| LineSeries {
            label: k.name().to_string(),
            points: rows
                .iter()
                .filter(|r| r.backend == k.name())
                .map(|r| ErrPoint::exact(r.triangles as f64, r.ns_per_tri))
                .collect(),
        })
        .collect();
    loglog_chart(
        a.out.join("build_ns_per_tri"),
        "Build time per triangle (noisy spheres)",
        "triangles N (log scale: position ∝ log N)",
        "ns per triangle",
        &series,
    )?;
    print!("{md}");
    eprintln!("study build: wrote {}", a.out.display());
    Ok(())
}

/// ` [ms: name 1.0, ...]`, or nothing where a build has no phases.
fn phase_list(phases: &[(String, f64)]) -> String {
    if phases.is_empty() {
        return String::new();
    }
    let items: Vec<String> = phases
        .iter()
        .map(|(name, ms)| format!("{name} {ms:.1}"))
        .collect();
    format!(" [ms: {}]", items.join(", "))
}

fn markdown(rows: &[BuildRow], kinds: &[String]) -> String {
    let mut s = format!(
        "# Build scaling (noisy cube-spheres), {} rayon threads\n\n| backend | triangles | build ms | ns/tri | ns/(tri·log2 N) | nodes | MiB | depth | SAH | runs |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        rayon::current_num_threads()
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {:.1} | {:.0} | {:.1} | {} | {:.1} | {} | {:.1} | {} |\n",
            r.backend,
            r.triangles,
            r.build_ms,
            r.ns_per_tri,
            r.ns_per_tri_log2n,
            r.nodes,
            r.bytes as f64 / (1024.0 * 1024.0),
            r.depth,
            r.sah_cost,
            r.runs
        ));
    }
    if rows.iter().any(|r| !r.phases.is_empty()) {
        s.push_str("\nPhases of the fastest build (wall ms; their sum is at most the build time):\n\n| backend | triangles | phases |\n|---|---:|---|\n");
        for r in rows.iter().filter(|r| !r.phases.is_empty()) {
            let items: Vec<String> = r
                .phases
                .iter()
                .map(|(name, ms)| format!("{name} {ms:.1}"))
                .collect();
            s.push_str(&format!(
                "| {} | {} | {} |\n",
                r.backend,
                r.triangles,
                items.join(", ")
            ));
        }
    }
    s.push_str("\nGrowth from the smallest to the largest N (O(N log N) means time/tri grows by at most the log2 N ratio):\n\n");
    for k in kinds {
        let rs: Vec<&BuildRow> = rows.iter().filter(|r| &r.backend == k).collect();
        if let (Some(a), Some(b)) = (rs.first(), rs.last()) {
            if a.triangles < b.triangles {
                s.push_str(&format!(
                    "- {k}: time/tri ×{:.2} from {} to {} triangles; log2 N ×{:.2}\n",
                    b.ns_per_tri / a.ns_per_tri,
                    a.triangles,
                    b.triangles,
                    (b.triangles as f64).log2() / (a.triangles as f64).log2()
                ));
            }
        }
    }
    s
}
