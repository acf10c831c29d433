//! Measure the GPU ray-set tracer (kernels::gpu::raytrace) on a scene's primary, shadow and
//! diffuse rays for every GPU accel x scheme x distribution (and workgroup sizes, leaf lists,
//! trusted shaders), checking every answer against the CPU accel, and print a table of
//! Mrays/s from the GPU timestamps (until `rayflow study` measures the same).
//!
//! cargo run --release --example gpu_rays -- --scene ../shared/scenes/conference \
//!     [--width 1920 --height 1200] [--accels bvh2,bvh2-stackless,cwbvh,kdtree] [--schemes fused,split]
//!     [--dists plain,persistent-static,persistent-atomic] [--wg 64] [--leaf-list 8]
//!     [--trusted 0] [--groups 0] [--wg-stack 0] [--reps 3] [--warmup 0.3] [--tile 0x0] [--out DIR]
//!
//! Rays (rayflow::study::rays): primary = the camera's pinhole rays, one per pixel of the
//! width x height film; shadow = from each primary hit to a light sample (any hit);
//! diffuse = cosine-distributed from each primary hit. `--tile WxH` reorders the primary
//! rays into WxH pixel tiles (ray ordering study). Each trace first runs untimed for
//! `--warmup` seconds so the GPU's clocks have ramped up (a trace takes about a millisecond).

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use rayflow::accel::{build_accel, AccelKind, Hit, RaySet};
use rayflow::config::{Accel, TraversalScheme, Variant};
use rayflow::kernels::gpu::raytrace::{GpuTracer, RayQuery, TraceConfig};
use rayflow::kernels::{KernelSettings, SceneResources};
use rayflow::pipeline::gpu::{AdapterPolicy, GpuContext};
use rayflow::pipeline::WorkDistribution;
use rayon::prelude::*;

struct Args {
    opts: HashMap<String, String>,
}

impl Args {
    fn parse() -> Result<Args> {
        let mut opts = HashMap::new();
        let mut it = std::env::args().skip(1);
        while let Some(k) = it.next() {
            let Some(name) = k.strip_prefix("--") else {
                bail!("unexpected argument '{k}' (options are --name value)");
            };
            let v = it
                .next()
                .with_context(|| format!("--{name} needs a value"))?;
            opts.insert(name.to_string(), v);
        }
        Ok(Args { opts })
    }

    fn get(&self, k: &str, default: &str) -> String {
        self.opts
            .get(k)
            .cloned()
            .unwrap_or_else(|| default.to_string())
    }

    fn list<T>(&self, k: &str, default: &str, f: impl Fn(&str) -> Result<T>) -> Result<Vec<T>> {
        self.get(k, default)
            .split(',')
            .map(|s| f(s.trim()))
            .collect()
    }
}

fn num(s: &str) -> Result<u32> {
    s.parse().with_context(|| format!("'{s}' is not a number"))
}

fn scheme(s: &str) -> Result<TraversalScheme> {
    match s {
        "fused" => Ok(TraversalScheme::Fused),
        "split" => Ok(TraversalScheme::Split),
        _ => bail!("--schemes: unknown scheme '{s}' (fused, split)"),
    }
}

fn dist(s: &str) -> Result<WorkDistribution> {
    match s {
        "plain" => Ok(WorkDistribution::Plain),
        "persistent-static" => Ok(WorkDistribution::PersistentStatic),
        "persistent-atomic" => Ok(WorkDistribution::PersistentAtomic),
        _ => bail!("--dists: unknown distribution '{s}'"),
    }
}

/// Reorder the primary rays (a width x height grid, scanline order) into tw x th tiles.
fn tile_order(set: &RaySet, w: usize, h: usize, tw: usize, th: usize) -> RaySet {
    let mut out = RaySet::new(set.kind.clone());
    for ty in (0..h).step_by(th) {
        for tx in (0..w).step_by(tw) {
            for y in ty..(ty + th).min(h) {
                for x in tx..(tx + tw).min(w) {
                    out.rays.push(set.rays[y * w + x]);
                }
            }
        }
    }
    out
}

struct Cpu {
    hits: Vec<Hit>,
    occluded: Vec<bool>,
}

fn main() -> Result<()> {
    let a = Args::parse()?;
    let scene_path = a.get("scene", ".gpu/scenes/conference");
    let (w, h) = (
        num(&a.get("width", "1920"))?,
        num(&a.get("height", "1200"))?,
    );
    let t0 = Instant::now();
    let mut scene = rayflow::scenes::load_scene(&scene_path)
        .with_context(|| format!("loading scene {scene_path}"))?;
    scene.width = w;
    scene.height = h;
    let scene = Arc::new(scene);
    let g = &scene.geometry;
    let accel = build_accel(AccelKind::Bvh2Fast, &g.positions, &g.triangles)?;
    eprintln!(
        "{scene_path}: {} triangles, loaded and BVH2 built in {:.2} s",
        g.triangles.len(),
        t0.elapsed().as_secs_f64()
    );
    let kinds: Vec<String> = a.list("rays", "primary,shadow,diffuse", |s| Ok(s.to_string()))?;
    let count = (w * h) as usize;
    let t0 = Instant::now();
    let (mut sets, notes) =
        rayflow::study::rays::generate(&scene, accel.as_ref(), &kinds, count, 1)?;
    let tile = a.get("tile", "0x0");
    let (tw, th) = tile
        .split_once('x')
        .map(|(x, y)| Ok::<_, anyhow::Error>((num(x)? as usize, num(y)? as usize)))
        .context("--tile WxH")??;
    if tw > 0 && th > 0 {
        for s in sets.iter_mut().filter(|s| s.kind == "primary") {
            *s = tile_order(s, w as usize, h as usize, tw, th);
        }
    }
    eprintln!("rays: {notes} ({:.2} s)", t0.elapsed().as_secs_f64());
    let t0 = Instant::now();
    let cpu: Vec<Cpu> = sets
        .iter()
        .map(|s| {
            let any = s.kind == "shadow";
            let idx: Vec<usize> = (0..s.len()).collect();
            Cpu {
                hits: if any {
                    Vec::new()
                } else {
                    idx.par_iter()
                        .map(|&i| accel.intersect(&s.ray(i)))
                        .collect()
                },
                occluded: if any {
                    idx.par_iter().map(|&i| accel.occluded(&s.ray(i))).collect()
                } else {
                    Vec::new()
                },
            }
        })
        .collect();
    eprintln!("CPU answers in {:.2} s", t0.elapsed().as_secs_f64());
    let res = SceneResources::new(
        scene.clone(),
        accel,
        w,
        h,
        KernelSettings::from_variant(&Variant::default()),
    );
    let ctx = match GpuContext::new(AdapterPolicy::Any)? {
        Some(c) => Arc::new(c),
        None => bail!("no Vulkan adapter"),
    };
    eprintln!("adapter: {}", ctx.describe());
    let accels = a.list("accels", "bvh2,bvh2-stackless,cwbvh,kdtree", |s| {
        s.parse::<Accel>()
            .map_err(|e| anyhow::anyhow!("--accels: {e}"))
    })?;
    // The kd-tree walk walks a kd-tree accel (built only when asked for).
    let kd_res = if accels.iter().any(|x| x.cpu() == AccelKind::KdTree) {
        let t0 = Instant::now();
        let kd = build_accel(AccelKind::KdTree, &g.positions, &g.triangles)?;
        eprintln!("kd-tree built in {:.2} s", t0.elapsed().as_secs_f64());
        Some(SceneResources::new(
            scene.clone(),
            kd,
            w,
            h,
            KernelSettings::from_variant(&Variant::default()),
        ))
    } else {
        None
    };
    let schemes = a.list("schemes", "fused,split", scheme)?;
    let dists = a.list("dists", "plain,persistent-static,persistent-atomic", dist)?;
    let wgs = a.list("wg", "64", num)?;
    let ks = a.list("leaf-list", "8", num)?;
    let trusted = a.list("trusted", "0", |s| Ok(s == "1"))?;
    let groups = a.list("groups", "0", num)?;
    let wg_stacks = a.list("wg-stack", "0", |s| Ok(s == "1"))?;
    let reps = num(&a.get("reps", "3"))?;
    let warmup: f64 = a.get("warmup", "0.3").parse().context("--warmup SECONDS")?;
    let mut table = format!(
        "| config | wg | trusted | groups | {} | accel MiB | mismatches |\n|---|---|---|---|{}---|---|\n",
        sets.iter().map(|s| format!("{} Mrays/s", s.kind)).collect::<Vec<_>>().join(" | "),
        "---|".repeat(sets.len())
    );
    println!("{}", table.trim_end());
    for &accel in &accels {
        for &sc in &schemes {
            for &d in &dists {
                for &wg in &wgs {
                    let k_list: &[u32] = if sc == TraversalScheme::Split {
                        &ks
                    } else {
                        &ks[..1]
                    };
                    for &k in k_list {
                        for &tr in &trusted {
                            for (&gr, &ws) in groups
                                .iter()
                                .flat_map(|g| wg_stacks.iter().map(move |w| (g, w)))
                            {
                                let cfg = TraceConfig {
                                    accel,
                                    scheme: sc,
                                    distribution: d,
                                    leaf_list: k,
                                    workgroup_size: wg,
                                    repetitions: reps,
                                    trusted_shaders: tr,
                                    persistent_groups: gr,
                                    workgroup_stack: ws,
                                    warmup_seconds: warmup,
                                    ..TraceConfig::default()
                                };
                                let r = match &kd_res {
                                    Some(k) if accel.cpu() == AccelKind::KdTree => k,
                                    _ => &res,
                                };
                                let row = measure(&ctx, r, &cfg, &sets, &cpu);
                                let line = match row {
                                    Ok(r) => r,
                                    Err(e) => format!(
                                        "| {} | {wg} | {tr} | {gr} | error: {e} |",
                                        cfg.label()
                                    ),
                                };
                                println!("{line}");
                                table.push_str(&line);
                                table.push('\n');
                            }
                        }
                    }
                }
            }
        }
    }
    if let Some(out) = a.opts.get("out") {
        std::fs::create_dir_all(out)?;
        let head = format!(
            "# gpu_rays: {scene_path} {w}x{h}, {}\n\nrays: {notes}\n\n",
            ctx.describe()
        );
        std::fs::write(format!("{out}/gpu_rays.md"), head + &table)?;
    }
    Ok(())
}

fn measure(
    ctx: &Arc<GpuContext>,
    res: &SceneResources,
    cfg: &TraceConfig,
    sets: &[RaySet],
    cpu: &[Cpu],
) -> Result<String> {
    let mut tracer = GpuTracer::new(ctx.clone(), res, cfg.clone())?;
    let mut cells = Vec::new();
    let mut bad = 0usize;
    for (s, c) in sets.iter().zip(cpu) {
        let any = s.kind == "shadow";
        let q = if any {
            RayQuery::Any
        } else {
            RayQuery::Closest
        };
        let out = tracer.trace(s, q)?;
        bad += if any {
            out.occluded
                .iter()
                .zip(&c.occluded)
                .filter(|(a, b)| a != b)
                .count()
        } else {
            out.hits
                .iter()
                .zip(&c.hits)
                .filter(|(g, h)| {
                    g.prim != h.prim
                        || (h.is_hit() && (g.t - h.t).abs() > 1e-6 * g.t.abs().max(h.t.abs()))
                })
                .count()
        };
        let rounds = if cfg.scheme == TraversalScheme::Split {
            format!(" ({} rounds)", out.rounds)
        } else {
            String::new()
        };
        cells.push(format!("{:.1}{rounds}", out.mrays_per_s(s.len())));
    }
    Ok(format!(
        "| {} | {} | {} | {} | {} | {:.1} | {bad} |",
        cfg.label(),
        cfg.workgroup_size,
        cfg.trusted_shaders,
        cfg.persistent_groups,
        cells.join(" | "),
        tracer.accel_bytes() as f64 / (1 << 20) as f64
    ))
}
