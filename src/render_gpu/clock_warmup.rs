//! The GPU's clocks brought up just before a timed render starts its clock, in a process
//! that runs many renders (`rayflow bench`): see `rayflow_pipeline::gpu::clock_warmup` for
//! why. The bench arms it before each measured run; the first timed GPU loop of that run
//! (a render's batches, or a hybrid's cache build, whose render then follows at once)
//! takes the arm and warms the clocks off the clock, so a hybrid render warms once.
//!
//! [`ClockWarmup`] (the installed [`Setup`](crate::setup::Setup)'s, from `--warm-clocks`,
//! `--warm-clocks-min`, `--warm-clocks-max`) says when to warm: on an arm (the default),
//! before every timed loop (single renders too), or never (to see the effect); and the
//! shortest and longest warm-up. Each warm-up logs its submissions' times as a debug event
//! of [`BATCH_LOG`](super::BATCH_LOG).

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

/// When timed GPU loops warm the clocks first.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum WarmClocksWhen {
    /// When armed ([`arm_clock_warmup`]: the bench, before each measured run).
    #[default]
    Armed,
    /// Before every timed GPU loop, single renders too.
    Always,
    /// Never, armed or not.
    Never,
}

/// The clock warm-up's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockWarmup {
    pub when: WarmClocksWhen,
    /// Keep the GPU busy at least this many seconds.
    pub min_s: f64,
    /// Never longer than this many seconds.
    pub max_s: f64,
}

impl Default for ClockWarmup {
    fn default() -> Self {
        let d = WarmClocks::default();
        ClockWarmup {
            when: WarmClocksWhen::Armed,
            min_s: d.min_s,
            max_s: d.max_s,
        }
    }
}

/// The next timed GPU render warms the clocks first (unless the warm-up is `never`).
pub fn arm_clock_warmup() {
    if crate::setup::current().warm_clocks.when != WarmClocksWhen::Never {
        ARMED.store(true, Ordering::Relaxed);
    }
}

/// Drop an arm nobody took (the run was on the CPU, or failed before its clock).
pub fn disarm_clock_warmup() {
    ARMED.store(false, Ordering::Relaxed);
}

/// Called just before a timed GPU loop starts its clock: warms `ctx` if armed (taking the
/// arm) or if the warm-up is `always`.
pub(crate) fn warm_clocks_before_timing(ctx: &GpuContext) -> Result<()> {
    let armed = ARMED.swap(false, Ordering::Relaxed);
    let settings = crate::setup::current().warm_clocks;
    let warm = match settings.when {
        WarmClocksWhen::Armed => armed,
        WarmClocksWhen::Always => true,
        WarmClocksWhen::Never => false,
    };
    if !warm {
        return Ok(());
    }
    TAKEN.fetch_add(1, Ordering::Relaxed);
    let w = WarmClocks {
        min_s: settings.min_s,
        max_s: settings.max_s.max(settings.min_s),
        ..WarmClocks::default()
    };
    let r = ctx
        .warm_clocks(w)
        .with_context(|| format!("warming the clocks of {}", ctx.describe()))?;
    if super::batch_log_enabled() && !r.skipped {
        let ms: Vec<String> = r.times.iter().map(|t| format!("{:.2}", t * 1e3)).collect();
        tracing::debug!(
            target: super::BATCH_LOG,
            "gpu clocks warmed: {} submissions in {:.3} s, {:.2} -> {:.2} ms each ({} ms)",
            r.times.len(),
            r.seconds,
            r.first_s() * 1e3,
            r.last_s() * 1e3,
            ms.join(" ")
        );
    }
    Ok(())
}
