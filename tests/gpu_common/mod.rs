//! Shared helpers of the GPU tests: one device per test binary, skipped (with a message)
//! when there is no Vulkan adapter, except under `CI=true`, where a missing adapter fails.
#![allow(dead_code)]

use std::sync::{Arc, OnceLock};

use rayflow::pipeline::gpu::{AdapterPolicy, GpuContext};
use rayflow::render::RenderReport;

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
use rayflow::kernels::{KernelSettings, SceneResources};
use rayflow::pipeline::Variant;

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

/// GPU render against CPU render for the same seed: image means within 4 sigma, per pixel
/// |m_gpu − m_cpu| ≤ 5·sqrt(v_gpu + v_cpu) + 1e-3·(1 + m_cpu) for at least 98 % of pixels,
/// equal paths and rays within 2 %.
pub fn compare_renders(what: &str, cpu: &RenderReport, gpu: &RenderReport) {
    assert_eq!(
        cpu.film.count, gpu.film.count,
        "{what}: sample counts per pixel"
    );
    let (c, g) = (stats(cpu), stats(gpu));
    let p = c.len() as f64;
    let mean_c = c.iter().map(|x| x.0).sum::<f64>() / p;
    let mean_g = g.iter().map(|x| x.0).sum::<f64>() / p;
    let sigma = (c.iter().chain(&g).map(|x| x.1).sum::<f64>() / (p * p)).sqrt();
    let bad = c
        .iter()
        .zip(&g)
        .filter(|(c, g)| (g.0 - c.0).abs() > 5.0 * (c.1 + g.1).sqrt() + 1e-3 * (1.0 + c.0))
        .count();
    eprintln!(
        "{what}: mean luminance cpu {mean_c:.6} gpu {mean_g:.6} (diff {:.2e}, sigma {sigma:.2e}); {bad} of {} pixels outside the per-pixel bound; rays cpu {} gpu {}",
        mean_g - mean_c,
        c.len(),
        cpu.rays_traced,
        gpu.rays_traced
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
    assert_eq!(cpu.paths, gpu.paths, "{what}: paths");
    let rel = (gpu.rays_traced as f64 - cpu.rays_traced as f64).abs() / cpu.rays_traced as f64;
    assert!(
        rel < 0.02,
        "{what}: rays traced cpu {} gpu {}",
        cpu.rays_traced,
        gpu.rays_traced
    );
}
