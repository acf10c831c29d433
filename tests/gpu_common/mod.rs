//! Shared helpers of the GPU tests: one device per test binary, skipped (with a message)
//! when there is no Vulkan adapter, except under `CI=true`, where a missing adapter fails.
#![allow(dead_code)]

use std::sync::{Arc, OnceLock};

use rayflow::accel::Ray;
use rayflow::pipeline::gpu::wgpu::naga;
use rayflow::pipeline::gpu::{
    bytemuck, run_probe, AdapterPolicy, GpuContext, GpuResourceSet, Probe,
};
use rayflow::render::RenderReport;
use rayflow::scenes::Vec3;

static CTX: OnceLock<Option<Arc<GpuContext>>> = OnceLock::new();

fn in_ci() -> bool {
    std::env::var("CI")
        .map(|v| v == "true" || v == "1")
        .unwrap_or(false)
}

/// The shared context, or None (test skipped) when no adapter exists outside CI.
pub fn context() -> Option<Arc<GpuContext>> {
    CTX.get_or_init(|| match GpuContext::new(AdapterPolicy::Any) {
        Ok(Some(c)) => {
            eprintln!("gpu tests on {}", c.describe());
            Some(Arc::new(c))
        }
        Ok(None) | Err(_) if in_ci() => panic!("CI=true: GPU tests must run, but no Vulkan adapter was found (install mesa-vulkan-drivers for lavapipe)"),
        Ok(None) => None,
        Err(e) => {
            eprintln!("SKIPPED: no GPU adapter ({e}); set CI=true to make this a failure");
            None
        }
    })
    .clone()
}

/// `let Some(ctx) = gpu_or_skip!() else { return };`
#[macro_export]
macro_rules! gpu_or_skip {
    () => {
        match gpu_common::context() {
            Some(c) => Some(c),
            None => {
                eprintln!("SKIPPED {}: no GPU adapter", module_path!());
                None
            }
        }
    };
}

use rayflow::accel::{build_accel, AccelKind};
use rayflow::config::Variant;
use rayflow::kernels::{KernelSettings, SceneResources};

/// SceneResources of a built-in scene with a BVH2, as the render driver builds them.
pub fn resources(scene: &str, width: u32, height: u32, variant: &Variant) -> SceneResources {
    let scene = Arc::new(
        rayflow::scenes::builtin(scene)
            .expect("builtin")
            .expect("scene"),
    );
    let accel = build_accel(
        AccelKind::Bvh2Fast,
        &scene.geometry.positions,
        &scene.geometry.triangles,
    )
    .expect("accel");
    SceneResources::new(
        scene,
        accel,
        width,
        height,
        KernelSettings::from_variant(variant),
    )
}

/// A small deterministic generator for test inputs (splitmix64).
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        z ^ (z >> 31)
    }
    pub fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }
    pub fn unit(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 / (1u32 << 24) as f32
    }
}

pub fn lum(v: [f32; 3]) -> f64 {
    0.2126 * v[0] as f64 + 0.7152 * v[1] as f64 + 0.0722 * v[2] as f64
}

/// `a` and `b` hold the same film, bit for bit: the same sample counts and the same bits
/// in every pixel of `sum`, `sum_odd` and `sum_even`.
pub fn assert_same_film_bits(what: &str, a: &RenderReport, b: &RenderReport) {
    assert_eq!(a.film.count, b.film.count, "{what}: sample counts");
    for (name, x, y) in [
        ("sum", &a.film.sum, &b.film.sum),
        ("sum_odd", &a.film.sum_odd, &b.film.sum_odd),
        ("sum_even", &a.film.sum_even, &b.film.sum_even),
    ] {
        let differ = x
            .iter()
            .zip(y.iter())
            .filter(|(p, q)| p.to_array().map(f32::to_bits) != q.to_array().map(f32::to_bits))
            .count();
        assert_eq!(differ, 0, "{what}: film.{name} differs in {differ} pixels");
    }
}

/// (mean, variance of the mean) per pixel from the film's odd/even sums.
pub fn stats(r: &RenderReport) -> Vec<(f64, f64)> {
    let img = r.film.image();
    let (odd, even) = r.film.odd_even_images();
    img.data
        .iter()
        .zip(odd.data.iter().zip(&even.data))
        .map(|(m, (o, e))| (lum(*m), (lum(*o) - lum(*e)).powi(2) / 4.0))
        .collect()
}

/// How many pixels lie outside the per-pixel bound of tests/gpu_render.rs,
/// |m_b − m_a| > 5·sqrt(v_a + v_b) + 1e-3·(1 + m_a), `a` being the reference's stats.
pub fn pixels_outside_bound(a: &[(f64, f64)], b: &[(f64, f64)]) -> usize {
    a.iter()
        .zip(b)
        .filter(|(a, b)| (b.0 - a.0).abs() > 5.0 * (a.1 + b.1).sqrt() + 1e-3 * (1.0 + a.0))
        .count()
}

/// The image half of tests/gpu_render.rs's bound, for tests whose paths or rays may differ:
/// equal sample counts, image means within 4 sigma, at least 98 % of the pixels within
/// [`pixels_outside_bound`]'s bound, and no non-finite GPU sample.
pub fn assert_images_agree(what: &str, cpu: &RenderReport, gpu: &RenderReport) {
    assert_eq!(
        cpu.film.count, gpu.film.count,
        "{what}: sample counts per pixel"
    );
    let (c, g) = (stats(cpu), stats(gpu));
    let p = c.len() as f64;
    let mean_c = c.iter().map(|x| x.0).sum::<f64>() / p;
    let mean_g = g.iter().map(|x| x.0).sum::<f64>() / p;
    let sigma = (c.iter().chain(&g).map(|x| x.1).sum::<f64>() / (p * p)).sqrt();
    let bad = pixels_outside_bound(&c, &g);
    eprintln!(
        "{what}: mean luminance cpu {mean_c:.6} gpu {mean_g:.6} (diff {:.2e}, sigma {sigma:.2e}); {bad} of {} pixels outside the per-pixel bound",
        mean_g - mean_c,
        c.len()
    );
    assert!(
        (mean_g - mean_c).abs() <= 4.0 * sigma + 1e-6,
        "{what}: image means differ by {:.3e} > 4 sigma = {:.3e}",
        mean_g - mean_c,
        4.0 * sigma
    );
    assert!(
        (bad as f64) <= 0.02 * p,
        "{what}: {bad} pixels outside the per-pixel bound"
    );
    assert_eq!(gpu.bad_samples, 0, "{what}: non-finite samples");
}

/// GPU render against CPU render for the same seed: [`assert_images_agree`], then equal
/// paths and rays within 2 %.
pub fn compare_renders(what: &str, cpu: &RenderReport, gpu: &RenderReport) {
    eprintln!(
        "{what}: rays cpu {} gpu {}",
        cpu.rays_traced, gpu.rays_traced
    );
    assert_images_agree(what, cpu, gpu);
    assert_eq!(cpu.paths, gpu.paths, "{what}: paths");
    let rel = (gpu.rays_traced as f64 - cpu.rays_traced as f64).abs() / cpu.rays_traced as f64;
    assert!(
        rel < 0.02,
        "{what}: rays traced cpu {} gpu {}",
        cpu.rays_traced,
        gpu.rays_traced
    );
}

/// Relative difference of two floats, 0 when they are equal (so that two infinities agree).
pub fn relative_diff(a: f32, b: f32) -> f32 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

/// Axis-aligned bounds (lo, hi) of a scene's vertices: where the ray tests draw origins.
pub fn vertex_bounds(positions: &[Vec3]) -> (Vec3, Vec3) {
    positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        })
}

/// Rays as the probes read them: two vec4 per ray, (origin, tmin) and (dir, tmax).
pub fn ray_words<'a>(rays: impl IntoIterator<Item = &'a Ray>) -> Vec<[f32; 4]> {
    rays.into_iter()
        .flat_map(|r| {
            [
                r.origin.extend(r.tmin).to_array(),
                r.dir.extend(r.tmax).to_array(),
            ]
        })
        .collect()
}

/// Runs a probe composed from `set`'s library with `set` as bind group 1: one thread per
/// item (workgroups of 64, as every probe declares), `out_words` vec4<u32> out per item.
pub fn run_scene_probe(
    ctx: &GpuContext,
    set: &GpuResourceSet,
    wgsl: &str,
    inputs: Vec<Vec<u8>>,
    items: usize,
    out_words: usize,
) -> Vec<[u32; 4]> {
    let out = run_probe(
        ctx,
        &Probe {
            source: set
                .library
                .compose_source("probe", wgsl, &[])
                .unwrap()
                .source,
            entry: "main",
            inputs,
            output_bytes: (items * out_words) as u64 * 16,
            workgroups: (items as u32).div_ceil(64),
            resources: Some((&set.layout, &set.bind_group)),
        },
    )
    .unwrap();
    bytemuck::pod_collect_to_vec(&out)
}

/// [`run_scene_probe`] for a ray probe: the rays at binding 0 as [`ray_words`], then
/// `per_ray` (one entry per ray each) at the next bindings; one thread per ray.
pub fn run_ray_probe<'a>(
    ctx: &GpuContext,
    set: &GpuResourceSet,
    wgsl: &str,
    rays: impl IntoIterator<Item = &'a Ray>,
    per_ray: &[&[u8]],
    out_words: usize,
) -> Vec<[u32; 4]> {
    let words = ray_words(rays);
    let mut inputs = vec![bytemuck::cast_slice(&words).to_vec()];
    inputs.extend(per_ray.iter().map(|b| b.to_vec()));
    run_scene_probe(ctx, set, wgsl, inputs, words.len() / 2, out_words)
}

/// The verdict of the ray-against-CPU tests: no mismatch on interior rays, at most 1 % on
/// rays aimed exactly at edges or vertices (the tie rule), and none at all on lavapipe.
pub fn assert_ray_mismatches(
    ctx: &GpuContext,
    bad: &[String],
    bad_edge: &[String],
    edge_rays: usize,
) {
    assert!(
        bad.is_empty(),
        "{} mismatches, e.g.\n{}",
        bad.len(),
        bad[..bad.len().min(12)].join("\n")
    );
    assert!(
        bad_edge.len() * 100 <= edge_rays,
        "{} mismatches on edge rays, e.g.\n{}",
        bad_edge.len(),
        bad_edge[..bad_edge.len().min(12)].join("\n")
    );
    if ctx.is_software() {
        assert!(
            bad_edge.is_empty(),
            "lavapipe computes like the CPU: no edge-ray mismatch expected, e.g.\n{}",
            bad_edge[..bad_edge.len().min(12)].join("\n")
        );
    }
}

/// (struct name, Rust size, [(member, Rust offset)]) of a Pod struct shared with WGSL.
pub type StructLayout = (&'static str, usize, Vec<(&'static str, usize)>);

/// The [`StructLayout`] of Rust type `$ty` as WGSL struct `$wgsl`, whose members bear the
/// Rust fields' names: `struct_layout!("FillParams", GpuFillParams, [count, position_base])`.
#[macro_export]
macro_rules! struct_layout {
    ($wgsl:literal, $ty:ty, [$($field:ident),* $(,)?]) => {
        (
            $wgsl,
            std::mem::size_of::<$ty>(),
            vec![$((stringify!($field), std::mem::offset_of!($ty, $field))),*],
        )
    };
}

/// Each struct's size, member names and offsets in `module` (composed from `wgsl_file`) are
/// naga's layout of it: the check that keeps Rust's Pod structs in step with the WGSL.
pub fn assert_structs_match_naga(module: &naga::Module, wgsl_file: &str, expect: &[StructLayout]) {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    for (name, size, members) in expect {
        let (h, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(*name))
            .unwrap_or_else(|| panic!("{wgsl_file} declares no struct {name}"));
        let naga::TypeInner::Struct { members: wm, .. } = &ty.inner else {
            panic!("{name} is not a struct")
        };
        assert_eq!(layouter[h].size as usize, *size, "{name}: size");
        assert_eq!(wm.len(), members.len(), "{name}: member count");
        for (w, (rname, roff)) in wm.iter().zip(members) {
            assert_eq!(w.name.as_deref(), Some(*rname), "{name}: member order");
            assert_eq!(w.offset as usize, *roff, "{name}.{rname}: offset");
        }
    }
}

/// The GPU adaptive render spent its samples as the CPU one did: an uneven sample map (the
/// test must exercise convergence) and the same count in every pixel. Returns the CPU map's
/// (min, max) spp for the caller's log line.
pub fn assert_same_sample_maps(
    what: &str,
    cpu: &rayflow::render_adaptive::AdaptiveReport,
    gpu: &rayflow::render_adaptive::AdaptiveReport,
) -> (u32, u32) {
    let min = *cpu.sample_map.iter().min().expect("a sample map");
    let max = *cpu.sample_map.iter().max().expect("a sample map");
    assert!(
        min < max,
        "{what}: the adaptive render spent samples unevenly"
    );
    let differ = cpu
        .sample_map
        .iter()
        .zip(&gpu.sample_map)
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(
        differ, 0,
        "{what}: {differ} pixels with other sample counts"
    );
    (min, max)
}

/// `rayflow render SCENE --size 16x16 --spp SPP --quiet -o TMP/out.png ARGS` in a fresh
/// temp folder named after `tag` (removed afterwards): (output, stdout, stderr), echoed to
/// the test's log.
pub fn render_cli(
    tag: &str,
    scene: &str,
    spp: u32,
    args: &[&str],
) -> (std::process::Output, String, String) {
    let dir = std::env::temp_dir().join(format!(
        "rayflow-{tag}-{}-{}",
        std::process::id(),
        args.join("_").replace(['/', '=', '"', ' ', ':'], "")
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let spp = spp.to_string();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rayflow"))
        .args([
            "render", scene, "--size", "16x16", "--spp", &spp, "--quiet", "-o",
        ])
        .arg(dir.join("out.png"))
        .args(args)
        .output()
        .expect("running rayflow");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    eprintln!(
        "--- rayflow render {scene} {args:?}: {:?}\nstdout: {stdout}\nstderr: {stderr}",
        out.status
    );
    std::fs::remove_dir_all(&dir).ok();
    (out, stdout, stderr)
}

/// A render target of `ctx` (or of `n` logical devices on its adapter: `devices`) with
/// executor options `g`.
pub fn target(
    ctx: &Arc<GpuContext>,
    g: &rayflow::pipeline::gpu::GpuOptions,
) -> rayflow::render::Target {
    rayflow::render::Target::Gpu {
        ctxs: vec![ctx.clone()],
        options: g.clone(),
    }
}

/// A render of `scene` on `ctx` alone with executor options `g` (the one driver,
/// `render::render_on`): its report and the device's summary.
pub fn render_on(
    ctx: Arc<GpuContext>,
    scene: Arc<rayflow::scenes::Scene>,
    v: &rayflow::config::Variant,
    o: &rayflow::render::RenderOptions,
    g: &rayflow::pipeline::gpu::GpuOptions,
) -> anyhow::Result<(RenderReport, rayflow::render_gpu::GpuInfo)> {
    let mut out = rayflow::render::render_on(&target(&ctx, g), scene, v, o)?;
    Ok((out.report, out.gpu.remove(0)))
}
