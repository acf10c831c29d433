//! The GPU's clocks brought up just before a timed render starts its clock, in a process
//! that runs many renders (`rayflow bench`): see `rayflow_pipeline::gpu::clock_warmup` for
//! why. The bench arms it before each measured run; the first timed GPU loop of that run
//! (a render's batches, or a hybrid's cache build, whose render then follows at once)
//! takes the arm and warms the clocks off the clock, so a hybrid render warms once.
//!
//! `RAYFLOW_GPU_WARM_CLOCKS=0` never warms (to see the effect); `=1` warms single renders
//! too. `RAYFLOW_GPU_WARM_CLOCKS_MIN` / `_MAX` (seconds) override the shortest and longest
//! warm-up; with `RAYFLOW_GPU_BATCH_LOG=1` each warm-up prints its submissions' times.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use anyhow::{Context, Result};
use rayflow_pipeline::gpu::{GpuContext, WarmClocks};

static ARMED: AtomicBool = AtomicBool::new(false);
static TAKEN: AtomicU64 = AtomicU64::new(0);

/// How many timed GPU loops have warmed the clocks in this process (tests: a hybrid
/// render, cache build and render, warms once).
pub fn clock_warmups_taken() -> u64 {
    TAKEN.load(Ordering::Relaxed)
}

fn setting() -> Option<bool> {
    match std::env::var("RAYFLOW_GPU_WARM_CLOCKS").ok()?.trim() {
        "0" => Some(false),
        "1" => Some(true),
        _ => None,
    }
}

/// The next timed GPU render warms the clocks first (unless `RAYFLOW_GPU_WARM_CLOCKS=0`).
pub fn arm_clock_warmup() {
    if setting() != Some(false) {
        ARMED.store(true, Ordering::Relaxed);
    }
}

/// Drop an arm nobody took (the run was on the CPU, or failed before its clock).
pub fn disarm_clock_warmup() {
    ARMED.store(false, Ordering::Relaxed);
}

fn seconds_from_env(key: &str, default: f64) -> f64 {
    std::env::var(key)
        .ok()
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s >= 0.0)
        .unwrap_or(default)
}

/// Called just before a timed GPU loop starts its clock: warms `ctxs` if armed (taking the
/// arm) or if `RAYFLOW_GPU_WARM_CLOCKS=1`.
pub(crate) fn warm_clocks_before_timing(ctxs: &[&GpuContext]) -> Result<()> {
    let armed = ARMED.swap(false, Ordering::Relaxed);
    if !(armed || setting() == Some(true)) {
        return Ok(());
    }
    TAKEN.fetch_add(1, Ordering::Relaxed);
    let d = WarmClocks::default();
    let w = WarmClocks {
        min_s: seconds_from_env("RAYFLOW_GPU_WARM_CLOCKS_MIN", d.min_s),
        max_s: seconds_from_env("RAYFLOW_GPU_WARM_CLOCKS_MAX", d.max_s),
        ..d
    };
    for ctx in ctxs {
        let r = ctx
            .warm_clocks(w)
            .with_context(|| format!("warming the clocks of {}", ctx.describe()))?;
        if super::batch_log_enabled() && !r.skipped {
            let ms: Vec<String> = r.times.iter().map(|t| format!("{:.2}", t * 1e3)).collect();
            eprintln!(
                "gpu clocks warmed: {} submissions in {:.3} s, {:.2} -> {:.2} ms each ({} ms)",
                r.times.len(),
                r.seconds,
                r.first_s() * 1e3,
                r.last_s() * 1e3,
                ms.join(" ")
            );
        }
    }
    Ok(())
}
