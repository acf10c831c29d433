//! The adaptive tile scheduler (DESIGN §5, after the paper): the screen is cut into tiles,
//! at most TMAX tiles are in flight, each pass traces `rays_per_pixel` paths per pixel of
//! every active tile, a tile leaves when its convergence test passes (after a minimum number
//! of passes) or when it reaches the hard sample cap, and a waiting tile takes its slot.
//! When fewer than TMAX/2 tiles stay active (no tiles left to fill the slots), the
//! rays per pixel double, so the device stays busy while the last tiles converge.
//!
//! Under a time budget the scheduler runs in progressive rounds ([`TileScheduler::progressive`]):
//! the paper budgets in samples, and with TMAX tiles in flight a time budget would run out
//! with tiles never started (black). Round 1 caps every tile at its minimum passes, so the
//! whole image gets samples first; each later round doubles the cap and brings back the
//! tiles that hit it (converged tiles stay done), up to `max_spp`. The driver stops at the
//! budget only once round 1 is done ([`TileScheduler::first_round_done`]).
//!
//! The scheduler only decides; the driver traces the work items, computes the per-tile
//! errors (on the device: only the small per-tile array comes back) and reports them.

use std::collections::VecDeque;

use crate::tiles::{tile_pixels_morton, tiles, Tile};

use super::convergence::{Criterion, TileJob};

#[derive(Clone, Debug, PartialEq)]
pub struct SchedulerSettings {
    /// Tile edge in pixels.
    pub tile_size: u32,
    /// Tiles in flight at once (see [`tmax_from_budget`]).
    pub tmax: usize,
    /// Paths per pixel in a pass at the start.
    pub rays_per_pixel: u32,
    /// Upper bound for the doubled rays per pixel.
    pub max_rays_per_pixel: u32,
    /// Passes before a tile may be called converged.
    pub min_passes: u32,
    /// Hard cap on samples per pixel.
    pub max_spp: u32,
    /// Threshold of the convergence criterion.
    pub epsilon: f32,
    pub criterion: Criterion,
}

impl Default for SchedulerSettings {
    fn default() -> Self {
        SchedulerSettings {
            tile_size: 16,
            tmax: 256,
            rays_per_pixel: 4,
            max_rays_per_pixel: 64,
            min_passes: 4,
            max_spp: 4096,
            epsilon: 0.01,
            criterion: Criterion::OddEvenMax,
        }
    }
}

/// TMAX from a memory budget: each path in flight costs `bytes_per_path`; a tile of
/// `tile_size²` pixels at `rays_per_pixel` holds that many paths. At least one tile.
pub fn tmax_from_budget(
    budget_bytes: u64,
    bytes_per_path: u64,
    tile_size: u32,
    rays_per_pixel: u32,
) -> usize {
    let per_tile = (tile_size as u64).pow(2) * rays_per_pixel.max(1) as u64 * bytes_per_path.max(1);
    (budget_bytes / per_tile).max(1) as usize
}

/// Why a tile left the active list.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TileEnd {
    Converged,
    /// Reached `max_spp` first.
    Capped,
}

#[derive(Clone, Debug)]
pub struct TileState {
    pub tile: Tile,
    /// Pixel indices in Z-curve order.
    pub pixels: Vec<u32>,
    /// Samples every pixel of the tile has (indices `0..samples`).
    pub samples: u32,
    pub passes: u32,
    /// Error after the last pass (+inf before the first).
    pub error: f32,
    pub end: Option<TileEnd>,
}

/// One pass: the active tiles and how many samples each takes.
#[derive(Clone, Debug, PartialEq)]
pub struct Pass {
    pub index: u32,
    /// (tile id, samples per pixel in this pass).
    pub tiles: Vec<(usize, u32)>,
}

impl Pass {
    /// Paths this pass traces.
    pub fn paths(&self, sched: &TileScheduler) -> u64 {
        self.tiles
            .iter()
            .map(|&(t, k)| sched.tiles[t].pixels.len() as u64 * k as u64)
            .sum()
    }
}

pub struct TileScheduler {
    pub settings: SchedulerSettings,
    pub tiles: Vec<TileState>,
    pending: VecDeque<usize>,
    active: Vec<usize>,
    rays_per_pixel: u32,
    passes: u32,
    width: u32,
    height: u32,
    /// Progressive rounds: the final cap (`settings.max_spp` is the current round's).
    final_cap: Option<u32>,
    rounds_done: u32,
}

impl TileScheduler {
    pub fn new(width: u32, height: u32, settings: SchedulerSettings) -> TileScheduler {
        let tiles: Vec<TileState> = tiles(width, height, settings.tile_size)
            .into_iter()
            .map(|t| TileState {
                pixels: tile_pixels_morton(&t, width),
                tile: t,
                samples: 0,
                passes: 0,
                error: f32::INFINITY,
                end: None,
            })
            .collect();
        TileScheduler {
            rays_per_pixel: settings.rays_per_pixel.max(1),
            pending: (0..tiles.len()).collect(),
            active: Vec::new(),
            tiles,
            settings,
            passes: 0,
            width,
            height,
            final_cap: None,
            rounds_done: 0,
        }
    }

    /// Progressive rounds for a time budget (module doc): the first round's cap is the
    /// minimum passes at the starting rays per pixel, each next round's twice the last,
    /// up to the settings' `max_spp`.
    pub fn progressive(mut self) -> TileScheduler {
        let last = self.settings.max_spp.max(1);
        let first = (self.settings.min_passes.max(1) * self.rays_per_pixel).clamp(1, last);
        self.final_cap = Some(last);
        self.settings.max_spp = first;
        self
    }

    /// Whether every tile has had its first round (always true outside progressive mode
    /// once the scheduler is done; a time budget may stop the render only after this).
    pub fn first_round_done(&self) -> bool {
        self.rounds_done > 0 || self.is_done()
    }

    /// Rounds completed (progressive mode).
    pub fn rounds(&self) -> u32 {
        self.rounds_done
    }

    /// Progressive mode, every tile ended: raise the cap and bring back the capped tiles.
    /// False when there is no next round (not progressive, at the final cap, or no tile
    /// was capped).
    fn next_round(&mut self) -> bool {
        let Some(last) = self.final_cap else {
            return false;
        };
        self.rounds_done += 1;
        if self.settings.max_spp >= last {
            return false;
        }
        self.settings.max_spp = (self.settings.max_spp.saturating_mul(2)).min(last);
        for (i, t) in self.tiles.iter_mut().enumerate() {
            if t.end == Some(TileEnd::Capped) {
                t.end = None;
                self.pending.push_back(i);
            }
        }
        // Each round starts at the starting rays per pixel (the doubling is per round).
        self.rays_per_pixel = self.settings.rays_per_pixel.max(1);
        !self.pending.is_empty()
    }

    pub fn is_done(&self) -> bool {
        self.active.is_empty() && self.pending.is_empty()
    }

    pub fn active(&self) -> &[usize] {
        &self.active
    }

    pub fn rays_per_pixel(&self) -> u32 {
        self.rays_per_pixel
    }

    pub fn passes(&self) -> u32 {
        self.passes
    }

    /// Fill the free slots from the waiting tiles and return the next pass, or None when
    /// every tile has ended.
    pub fn next_pass(&mut self) -> Option<Pass> {
        while self.active.len() < self.settings.tmax.max(1) {
            match self.pending.pop_front() {
                Some(t) => self.active.push(t),
                None => break,
            }
        }
        if self.active.is_empty() {
            if self.next_round() {
                return self.next_pass();
            }
            return None;
        }
        let cap = self.settings.max_spp.max(1);
        let tiles = self
            .active
            .iter()
            .map(|&t| (t, self.rays_per_pixel.min(cap - self.tiles[t].samples)))
            .collect();
        Some(Pass {
            index: self.passes,
            tiles,
        })
    }

    /// The pass's work as (pixel, sample index) pairs, tile by tile; inside a tile sample-
    /// major with pixels in Z order, so neighbouring paths in the pool start at
    /// neighbouring pixels (coherent primary rays).
    pub fn work_items(&self, pass: &Pass, out: &mut Vec<(u32, u32)>) {
        out.clear();
        for &(t, k) in &pass.tiles {
            let ts = &self.tiles[t];
            for s in ts.samples..ts.samples + k {
                out.extend(ts.pixels.iter().map(|&p| (p, s)));
            }
        }
    }

    /// Record a pass as traced: `errors[i]` is the error of `pass.tiles[i]` after it. Tiles
    /// that converged (after `min_passes`) or hit the cap leave; returns those that ended.
    pub fn finish_pass(&mut self, pass: &Pass, errors: &[f32]) -> Vec<(usize, TileEnd)> {
        assert_eq!(
            errors.len(),
            pass.tiles.len(),
            "one error per tile of the pass"
        );
        let mut ended = Vec::new();
        for (&(t, k), &err) in pass.tiles.iter().zip(errors) {
            let s = &mut self.tiles[t];
            s.samples += k;
            s.passes += 1;
            s.error = err;
            let end = if s.passes >= self.settings.min_passes && err < self.settings.epsilon {
                Some(TileEnd::Converged)
            } else if s.samples >= self.settings.max_spp {
                Some(TileEnd::Capped)
            } else {
                None
            };
            if let Some(e) = end {
                s.end = Some(e);
                ended.push((t, e));
            }
        }
        self.active.retain(|t| self.tiles[*t].end.is_none());
        self.passes += 1;
        // Slots the waiting tiles cannot fill: give the survivors more work per pass.
        if self.pending.is_empty()
            && !self.active.is_empty()
            && self.active.len() < self.settings.tmax.max(1).div_ceil(2)
        {
            self.rays_per_pixel =
                (self.rays_per_pixel * 2).min(self.settings.max_rays_per_pixel.max(1));
        }
        ended
    }

    /// Samples per pixel over the image (the sample-count map).
    pub fn sample_map(&self) -> Vec<u32> {
        let mut m = vec![0u32; (self.width * self.height) as usize];
        for t in &self.tiles {
            for &p in &t.pixels {
                m[p as usize] = t.samples;
            }
        }
        m
    }
}

/// The job of tile `t` of `sched` after it has taken `k` more samples.
pub fn tile_job(sched: &TileScheduler, t: usize, k: u32) -> TileJob {
    let ts = &sched.tiles[t];
    TileJob {
        x0: ts.tile.x0,
        y0: ts.tile.y0,
        w: ts.tile.w,
        h: ts.tile.h,
        samples: ts.samples + k,
        ..TileJob::default()
    }
}

/// One batch of a pass: pixels, sample indices, store period.
pub type Batch = (Vec<u32>, Vec<u32>, u32);

/// The batches of `pass` for a pool of `pool` paths: (items, samples, store period).
pub fn pass_batches(sched: &TileScheduler, pass: &Pass, pool: usize) -> Vec<Batch> {
    tile_batches(sched, &pass.tiles, pool)
}

/// The batches of `tiles` ((tile, samples to take)) for a pool of `pool` paths: the tiles
/// grouped by the samples they take (k), each group's items layer by layer (sample
/// `samples_t + j` of every pixel of the group for j = 0..k), so items g and g + P (P = the
/// group's pixels) share a pixel and a store adds each pixel's samples in ascending order
/// without atomics.
pub fn tile_batches(sched: &TileScheduler, tiles: &[(usize, u32)], pool: usize) -> Vec<Batch> {
    let mut ks: Vec<u32> = tiles.iter().map(|&(_, k)| k).collect();
    ks.sort_unstable();
    ks.dedup();
    let mut out = Vec::new();
    for k in ks {
        // The group's pixels and each one's first sample of the pass.
        let (mut px, mut base) = (Vec::new(), Vec::new());
        for &(t, tk) in tiles {
            if tk == k {
                let ts = &sched.tiles[t];
                px.extend_from_slice(&ts.pixels);
                base.extend(std::iter::repeat_n(ts.samples, ts.pixels.len()));
            }
        }
        layer_batches(&px, &base, k, pool, &mut out);
    }
    out
}

/// Samples `base[i] .. base[i] + k` of every pixel `px[i]`, layer by layer (sample
/// `base + j` of every pixel for j = 0..k), cut into batches of at most `pool` items with
/// their store period (items g and g + P share a pixel, P = `px.len()`).
pub fn layer_batches(px: &[u32], base: &[u32], k: u32, pool: usize, out: &mut Vec<Batch>) {
    let p = px.len();
    let total = p * k as usize;
    let mut g = 0;
    while g < total {
        let n = pool.max(1).min(total - g);
        let (mut items, mut samples) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for x in g..g + n {
            let (layer, pos) = (x / p, x % p);
            items.push(px[pos]);
            samples.push(base[pos] + layer as u32);
        }
        out.push((items, samples, n.min(p) as u32));
        g += n;
    }
}

#[cfg(test)]
mod tests {
    use super::super::convergence::{tile_error, PixelSums};
    use super::*;

    /// A deterministic splitmix64 stream for the simulated pixels.
    struct Rng(u64);
    impl Rng {
        fn next_f32(&mut self) -> f32 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    /// Drive one scheduler over a simulated film where pixel p's samples are drawn by
    /// `sample(p, rng)`; returns the scheduler when every tile ended.
    fn simulate(
        w: u32,
        h: u32,
        settings: SchedulerSettings,
        mut sample: impl FnMut(u32, &mut Rng) -> f32,
    ) -> TileScheduler {
        let mut sched = TileScheduler::new(w, h, settings);
        let mut film = vec![PixelSums::default(); (w * h) as usize];
        let mut rng = Rng(7);
        let mut work = Vec::new();
        let mut guard = 0;
        while let Some(pass) = sched.next_pass() {
            sched.work_items(&pass, &mut work);
            for &(p, s) in &work {
                let x = sample(p, &mut rng);
                let f = &mut film[p as usize];
                let dst = if s & 1 == 1 {
                    &mut f.sum_odd
                } else {
                    &mut f.sum_even
                };
                for c in dst.iter_mut() {
                    *c += x;
                }
                f.samples = f.samples.max(s + 1);
            }
            let errors: Vec<f32> = pass
                .tiles
                .iter()
                .map(|&(t, _)| {
                    tile_error(
                        sched.settings.criterion,
                        sched.tiles[t].pixels.iter().map(|&p| film[p as usize]),
                    )
                })
                .collect();
            sched.finish_pass(&pass, &errors);
            guard += 1;
            assert!(guard < 100_000, "scheduler does not terminate");
        }
        sched
    }

    /// Passes with noise that never converges (epsilon 0) until `stop` says so; the paths
    /// traced.
    fn run_until(sched: &mut TileScheduler, mut stop: impl FnMut(&TileScheduler) -> bool) -> u64 {
        let mut paths = 0;
        while let Some(pass) = sched.next_pass() {
            paths += pass.paths(sched);
            let errors = vec![1.0; pass.tiles.len()];
            sched.finish_pass(&pass, &errors);
            if stop(sched) {
                break;
            }
        }
        paths
    }

    #[test]
    fn progressive_rounds_cover_every_tile_before_a_time_budget_may_stop() {
        // 16 tiles, 2 in flight, nothing converges (epsilon 0).
        let settings = SchedulerSettings {
            tmax: 2,
            rays_per_pixel: 2,
            min_passes: 2,
            max_spp: 64,
            epsilon: 0.0,
            ..Default::default()
        };
        let mut sched = TileScheduler::new(64, 64, settings.clone()).progressive();
        assert_eq!(
            sched.settings.max_spp, 4,
            "round 1 cap = min passes x rays per pixel"
        );
        let paths = run_until(&mut sched, |s| s.first_round_done());
        assert!(
            sched.tiles.iter().all(|t| t.samples == 4),
            "round 1: 4 spp everywhere"
        );
        assert_eq!(paths, 64 * 64 * 4);
        // The paper's scheduler stopped after the same work: most tiles never started.
        let mut plain = TileScheduler::new(64, 64, settings);
        let mut done = 0;
        run_until(&mut plain, |s| {
            done = s.tiles.iter().map(|t| t.samples as u64 * 256).sum::<u64>();
            done >= paths
        });
        let unstarted = plain.tiles.iter().filter(|t| t.samples == 0).count();
        assert!(unstarted >= 14, "{unstarted} of 16 tiles without samples");
        // Run on: rounds 8, 16, 32, 64, and every tile ends capped at the final cap.
        run_until(&mut sched, |_| false);
        assert_eq!(sched.rounds(), 5, "rounds at caps 4, 8, 16, 32, 64");
        assert!(sched
            .tiles
            .iter()
            .all(|t| t.samples == 64 && t.end == Some(TileEnd::Capped)));
    }

    #[test]
    fn progressive_rounds_leave_converged_tiles_alone() {
        let settings = SchedulerSettings {
            rays_per_pixel: 2,
            min_passes: 2,
            max_spp: 64,
            ..Default::default()
        };
        // Tile 0 constant (converges in round 1), the others noisy.
        let mut sched = TileScheduler::new(32, 16, settings).progressive();
        while let Some(pass) = sched.next_pass() {
            let errors: Vec<f32> = pass
                .tiles
                .iter()
                .map(|&(t, _)| if t == 0 { 0.0 } else { 1.0 })
                .collect();
            sched.finish_pass(&pass, &errors);
        }
        assert_eq!(sched.tiles[0].end, Some(TileEnd::Converged));
        assert_eq!(sched.tiles[0].samples, 4);
        assert_eq!(sched.tiles[1].samples, 64);
    }

    #[test]
    fn constant_tile_stops_after_the_minimum_passes() {
        let settings = SchedulerSettings {
            min_passes: 3,
            rays_per_pixel: 2,
            ..Default::default()
        };
        let sched = simulate(16, 16, settings, |_, _| 0.5);
        let t = &sched.tiles[0];
        assert_eq!(t.end, Some(TileEnd::Converged));
        assert_eq!(t.passes, 3);
        assert_eq!(t.error, 0.0);
    }

    #[test]
    fn noisy_tile_converges_with_the_means_criterion() {
        // Uniform noise on [0, 1): the difference of the two half means over n samples has
        // standard deviation sqrt(2 * (1/12) / (n/2)) = sqrt(1/(3n)).
        let settings = SchedulerSettings {
            epsilon: 0.05,
            max_spp: 1 << 16,
            rays_per_pixel: 8,
            max_rays_per_pixel: 1024,
            ..Default::default()
        };
        let sched = simulate(16, 16, settings, |_, r| r.next_f32());
        let t = &sched.tiles[0];
        assert_eq!(t.end, Some(TileEnd::Converged), "{t:?}");
        // With n samples the worst of 256 pixel differences is near 3.2 * sqrt(1/(3n));
        // below 0.05 needs n of about 1400. Allow a factor of 4 either way.
        let n = t.samples as f64;
        assert!((350.0..6000.0).contains(&n), "converged after {n} samples");
    }

    #[test]
    fn raw_sum_difference_would_never_converge() {
        // The reason the criterion compares means: |sum_odd - sum_even| of zero-mean noise
        // grows like sqrt(N). Over 4096 samples its typical size is far above any eps that
        // the means criterion meets at a few hundred samples.
        let mut rng = Rng(3);
        let (mut so, mut se) = (0f64, 0f64);
        for i in 0..4096 {
            let x = rng.next_f32() as f64 - 0.5;
            if i % 2 == 1 {
                so += x
            } else {
                se += x
            }
        }
        let raw = (so - se).abs();
        let means = ((so - se) / 2048.0).abs();
        assert!(
            raw > 100.0 * means && raw > 0.05,
            "raw {raw}, means {means}"
        );
    }

    #[test]
    fn cap_ends_a_tile_that_never_converges_and_slots_refill() {
        // Tiles in the left half are constant, those in the right half are pure noise with
        // an impossible eps: they end by the cap, and every tile ends.
        let settings = SchedulerSettings {
            tmax: 2,
            epsilon: 1e-9,
            max_spp: 64,
            rays_per_pixel: 4,
            ..Default::default()
        };
        let w = 64;
        let sched = simulate(
            w,
            16,
            settings,
            |p, r| {
                if p % w < 32 {
                    1.0
                } else {
                    r.next_f32()
                }
            },
        );
        for t in &sched.tiles {
            if t.tile.x0 < 32 {
                assert_eq!(t.end, Some(TileEnd::Converged));
                assert_eq!(t.passes, 4);
            } else {
                assert_eq!(t.end, Some(TileEnd::Capped));
                assert_eq!(t.samples, 64, "the cap is exact");
            }
        }
        let map = sched.sample_map();
        assert!(map[0] < map[40], "noisy pixels get more samples");
    }

    #[test]
    fn rays_per_pixel_double_when_few_tiles_stay_active() {
        let settings = SchedulerSettings {
            tmax: 4,
            rays_per_pixel: 2,
            max_rays_per_pixel: 16,
            epsilon: 1e-9,
            max_spp: 1 << 12,
            ..Default::default()
        };
        // One tile only: 1 < tmax / 2 from the first pass on.
        let mut sched = TileScheduler::new(16, 16, settings);
        let mut seen = Vec::new();
        for _ in 0..5 {
            let pass = sched.next_pass().unwrap();
            seen.push(pass.tiles[0].1);
            sched.finish_pass(&pass, &[1.0]);
        }
        assert_eq!(seen, vec![2, 4, 8, 16, 16]);
    }

    #[test]
    fn work_items_are_sample_major_in_z_order_and_continue_the_sample_sequence() {
        let mut sched = TileScheduler::new(
            4,
            4,
            SchedulerSettings {
                tile_size: 4,
                tmax: 1,
                rays_per_pixel: 2,
                ..Default::default()
            },
        );
        let pass = sched.next_pass().unwrap();
        let mut w = Vec::new();
        sched.work_items(&pass, &mut w);
        assert_eq!(w.len(), 32);
        assert_eq!(&w[..4], &[(0, 0), (1, 0), (4, 0), (5, 0)]);
        assert!(w[16..].iter().all(|&(_, s)| s == 1));
        sched.finish_pass(&pass, &[1.0]);
        let pass = sched.next_pass().unwrap();
        sched.work_items(&pass, &mut w);
        assert!(w.iter().all(|&(_, s)| s == 2 || s == 3));
    }

    #[test]
    fn tmax_follows_the_memory_budget() {
        // 1 GiB / (256 pixels * 4 paths * 256 bytes)
        assert_eq!(tmax_from_budget(1 << 30, 256, 16, 4), 4096);
        assert_eq!(tmax_from_budget(10, 256, 16, 4), 1);
    }
}
