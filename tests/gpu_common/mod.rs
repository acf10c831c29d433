//! Shared helpers of the GPU tests: one device per test binary, skipped (with a message)
//! when there is no Vulkan adapter, except under `CI=true`, where a missing adapter fails.
#![allow(dead_code)]

use std::sync::{Arc, OnceLock};

use rayflow::pipeline::gpu::{AdapterPolicy, GpuContext};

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
