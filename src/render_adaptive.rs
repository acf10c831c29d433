//! Adaptive rendering: the tile scheduler of `gi::adaptive` decides which tiles trace how
//! many paths per pass; one loop ([`adaptive_passes`]) hands each pass's tiles to the
//! sessions ([`Session`]: the CPU's, or one GPU session per device); each traces its tiles
//! and returns their errors, computed from the film's odd/even sums of those tiles only (on
//! the GPU the same reduction runs on the device and only the per-tile array comes back,
//! `kernels::gpu::tile_stats`).
//!
//! Budgets: `--spp N` is the hard cap per pixel (tiles that converge earlier stop earlier);
//! `--time T` stops after the pass that crosses T, with `adaptive.max_spp` as the cap.

use std::time::Instant;

use anyhow::{Context, Result};
use rayflow_gi::adaptive::{
    tmax_from_budget, Criterion, SchedulerSettings, TileEnd, TileScheduler,
};
use rayflow_kernels::config::{ConvergenceCriterion, Variant};

use crate::render::{Budget, RenderOptions, RenderReport};
use crate::session::Session;

/// What an adaptive render did besides the image.
#[derive(Clone, Debug)]
pub struct AdaptiveReport {
    pub report: RenderReport,
    /// Samples per pixel, row-major.
    pub sample_map: Vec<u32>,
    pub passes: u32,
    pub tiles: usize,
    pub converged: usize,
    pub capped: usize,
    /// Tiles still active when the time budget ran out.
    pub unfinished: usize,
    pub tmax: usize,
}

/// The adaptive loop over `session` (one device's, or a [`Devices`](crate::session::Devices)
/// composite that shares each pass's tiles among its devices) with an empty film of
/// `opts.width` × `opts.height`: the scheduler (one, on the host) picks each pass's tiles,
/// the session traces them and returns their errors, and the scheduler decides the next
/// pass from them. TMAX (`adaptive.tmax` 0) comes from `adaptive.memory_mb` where the pool
/// lives in host memory, else from the device's own pool: as many tiles as it holds at the
/// starting rays per pixel. The session is finished.
pub fn adaptive_passes<S: Session + ?Sized>(
    session: &mut S,
    variant: &Variant,
    opts: &RenderOptions,
) -> Result<AdaptiveReport> {
    let (w, h) = (opts.width, opts.height);
    let (sw, sh) = session.size();
    anyhow::ensure!(
        (sw, sh) == (w, h),
        "a session of {sw}x{sh} for an adaptive render of {w}x{h}"
    );
    let a = &variant.adaptive;
    let tmax = match (a.tmax, session.host_bytes_per_path()) {
        (0, Some(bytes_per_path)) => tmax_from_budget(
            (a.memory_mb as u64) << 20,
            bytes_per_path,
            a.tile,
            a.rays_per_pixel,
        ),
        (0, None) => {
            let per_tile = (a.tile as usize).pow(2) * a.rays_per_pixel.max(1) as usize;
            (session.pool() / per_tile.max(1)).max(1)
        }
        (t, _) => t as usize,
    };
    let settings = SchedulerSettings {
        tile_size: a.tile,
        tmax,
        rays_per_pixel: a.rays_per_pixel,
        max_rays_per_pixel: a.max_rays_per_pixel,
        min_passes: a.min_passes,
        max_spp: match opts.budget {
            Budget::Spp(n) => n.max(2),
            Budget::Seconds(_) => a.max_spp,
        },
        epsilon: a.epsilon,
        criterion: match a.criterion {
            ConvergenceCriterion::OddEven => Criterion::OddEvenMax,
            ConvergenceCriterion::Normalised => Criterion::Normalised,
        },
    };
    // A time budget's scheduler runs progressive rounds (every tile gets its minimum passes
    // before the budget may stop the render, then the cap doubles round by round; see
    // `gi::adaptive::scheduler`), a sample budget's is the paper's.
    let mut sched = TileScheduler::new(w, h, settings);
    if let Budget::Seconds(_) = opts.budget {
        sched = sched.progressive();
    }
    session.before_clock()?;
    let t0 = Instant::now();
    let mut samples = 0u64;
    while let Some(pass) = sched.next_pass() {
        let (n, errors) = session
            .trace_tiles(&sched, &pass.tiles, sched.settings.criterion)
            .with_context(|| format!("adaptive pass {}", pass.index))?;
        samples += n;
        sched.finish_pass(&pass, &errors);
        // A time budget stops the render once it is spent and the first round is done.
        if let Budget::Seconds(s) = opts.budget {
            if t0.elapsed().as_secs_f64() >= s && sched.first_round_done() {
                break;
            }
        }
    }
    session.finish()?;
    let elapsed = t0.elapsed();
    let report = session.report(samples as f64 / (w * h) as f64, elapsed)?;
    let count = |e: TileEnd| sched.tiles.iter().filter(|t| t.end == Some(e)).count();
    Ok(AdaptiveReport {
        sample_map: sched.sample_map(),
        passes: sched.passes(),
        tiles: sched.tiles.len(),
        converged: count(TileEnd::Converged),
        capped: count(TileEnd::Capped),
        unfinished: sched.tiles.iter().filter(|t| t.end.is_none()).count(),
        tmax: sched.settings.tmax,
        report,
    })
}

/// The sample-count map as an sRGB8 image (magma, log scale from 1 to the largest count).
pub fn sample_map_rgb8(map: &[u32]) -> Vec<u8> {
    let max = map.iter().copied().max().unwrap_or(1).max(2) as f64;
    map.iter()
        .flat_map(|&n| {
            let x = (n.max(1) as f64).ln() / max.ln();
            crate::metrics::magma_lut()[(x.clamp(0.0, 1.0) * 255.0).round() as usize]
        })
        .collect()
}
