//! A render session behind one trait: the scene's resources, an executor for one graph, the
//! film. [`CpuSession`](crate::cpu_session::CpuSession) and
//! [`GpuSession`](crate::render_gpu::GpuSession) implement it, and one loop,
//! [`render_passes`](crate::render::render_passes), drives either through whole passes of
//! the global work order (pixel `order[g % P]`, sample `g / P`) until its budget is spent:
//! `path` and `direct`, `direct+cache` after its cache, and `hybrid` after its cache, on
//! both backends. A session sizes its own batches (a CPU batch to a slice of the time
//! budget at the measured rate, a GPU batch to whole passes at the fitted batch cost) and
//! feeds its own device (the GPU writes a whole-pass pool's work items once and fills a
//! partial pool's next batch while the current one runs). The adaptive loop,
//! [`render_adaptive::adaptive_passes`](crate::render_adaptive::adaptive_passes), drives one
//! session or several (one per GPU) through the tile scheduler's passes with the same
//! trait: each session traces its tiles and returns their errors (computed on the host on
//! the CPU, on the device on the GPU).

use std::time::Duration;

use anyhow::Result;
use rayflow_gi::adaptive::{Criterion, TileScheduler};

use crate::render::{Film, RenderReport};

/// The time left to a batch: the budget in seconds and the seconds already spent.
#[derive(Clone, Copy, Debug)]
pub struct TimeLeft {
    pub budget: f64,
    pub elapsed: f64,
}

/// See the module documentation.
pub trait Session {
    /// The film's width and height.
    fn size(&self) -> (u32, u32);

    /// Before the render's clock starts: what every batch of a render over `order` shares
    /// (`total`: the render's work items when its budget is a sample count).
    fn prepare(
        &mut self,
        order: &[u32],
        total: Option<u64>,
        time_budget: Option<f64>,
    ) -> Result<()>;

    /// Work items of the next batch, `done` items into the render (the caller caps them by
    /// what a sample budget has left). `time`: under a time budget, the time left to this
    /// batch; `None` gives a whole pool.
    fn next_batch(&self, time: Option<TimeLeft>, done: u64) -> usize;

    /// Trace the global work items `next .. next + n` of `order`; the film accumulates.
    fn trace_range(&mut self, order: &[u32], next: u64, n: usize) -> Result<()>;

    /// Paths in flight.
    fn pool(&self) -> usize;

    /// Trace `tiles` ((tile, samples to take)) of `sched`, an adaptive pass or a device's
    /// share of one: every pixel of a tile its next k samples, in ascending sample order.
    /// Returns the work items traced.
    fn trace_tiles(&mut self, sched: &TileScheduler, tiles: &[(usize, u32)]) -> Result<u64>;

    /// The error under `criterion` of each of `tiles` after [`trace_tiles`](Self::trace_tiles)
    /// traced them, from the film's odd and even sums.
    fn tile_errors(
        &mut self,
        sched: &TileScheduler,
        tiles: &[(usize, u32)],
        criterion: Criterion,
    ) -> Result<Vec<f32>>;

    /// After the last batch: wait for the device.
    fn finish(&mut self) -> Result<()>;

    /// Start from an earlier render's film sums (a resumed reference).
    fn load_film(&mut self, film: &Film) -> Result<()>;

    /// The report of what the session traced: `spp` mean samples per pixel, `elapsed` the
    /// render's time.
    fn report(&self, spp: f64, elapsed: Duration) -> Result<RenderReport>;
}

/// Run `work` on every session at once, each on a thread of its own (one per device), and
/// return their results in the sessions' order; a thread that panicked gives an error.
pub fn on_each<S: Send, T: Send>(
    sessions: &mut [S],
    work: impl Fn(usize, &mut S) -> Result<T> + Sync,
) -> Vec<Result<T>> {
    let work = &work;
    std::thread::scope(|sc| {
        let handles: Vec<_> = sessions
            .iter_mut()
            .enumerate()
            .map(|(d, session)| sc.spawn(move || work(d, session)))
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a device thread panicked")))
            })
            .collect()
    })
}

/// A render handed from one session to another at a sample index: work items of samples
/// `0 .. from` go to `first`, later ones to `second`, and the films add. The hybrid on
/// the GPU renders its samples from `cache.path_from` on (where its lookup schedule stops
/// looking the cache up) through path tracing's own graph: the hybrid graph would still
/// run its cache-lookup stage and the hybrid shading at every bounce of those paths.
/// Whole passes only (the one render loop); an adaptive render keeps one graph.
pub struct HandOff<A, B> {
    pub first: A,
    pub second: B,
    /// The first sample index `second` takes.
    pub from: u32,
    pixels: u64,
}

impl<A: Session, B: Session> HandOff<A, B> {
    pub fn new(first: A, second: B, from: u32) -> Result<Self> {
        anyhow::ensure!(
            first.size() == second.size(),
            "a hand-off from a {:?} session to a {:?} one",
            first.size(),
            second.size()
        );
        let (w, h) = first.size();
        Ok(HandOff {
            first,
            second,
            from,
            pixels: w as u64 * h as u64,
        })
    }

    /// The global work item where `second` takes over.
    fn boundary(&self) -> u64 {
        self.from as u64 * self.pixels
    }
}

impl<A: Session, B: Session> Session for HandOff<A, B> {
    fn size(&self) -> (u32, u32) {
        self.first.size()
    }

    fn prepare(&mut self, order: &[u32], total: Option<u64>, time: Option<f64>) -> Result<()> {
        let b = self.boundary();
        self.first.prepare(order, total.map(|t| t.min(b)), time)?;
        self.second
            .prepare(order, total.map(|t| t.saturating_sub(b)), time)
    }

    fn next_batch(&self, time: Option<TimeLeft>, done: u64) -> usize {
        let b = self.boundary();
        match done < b {
            true => self.first.next_batch(time, done).min((b - done) as usize),
            false => self.second.next_batch(time, done),
        }
    }

    fn trace_range(&mut self, order: &[u32], next: u64, n: usize) -> Result<()> {
        let b = self.boundary();
        let end = next + n as u64;
        if next < b {
            self.first
                .trace_range(order, next, (end.min(b) - next) as usize)?;
        }
        if end > b {
            let start = next.max(b);
            self.second
                .trace_range(order, start, (end - start) as usize)?;
        }
        Ok(())
    }

    fn pool(&self) -> usize {
        self.first.pool().max(self.second.pool())
    }

    fn trace_tiles(&mut self, _sched: &TileScheduler, _tiles: &[(usize, u32)]) -> Result<u64> {
        anyhow::bail!("a hand-off session renders whole passes, not adaptive tiles")
    }

    fn tile_errors(
        &mut self,
        _sched: &TileScheduler,
        _tiles: &[(usize, u32)],
        _criterion: Criterion,
    ) -> Result<Vec<f32>> {
        anyhow::bail!("a hand-off session renders whole passes, not adaptive tiles")
    }

    fn finish(&mut self) -> Result<()> {
        self.first.finish()?;
        self.second.finish()
    }

    fn load_film(&mut self, _film: &Film) -> Result<()> {
        anyhow::bail!("a hand-off session does not resume a film")
    }

    fn report(&self, spp: f64, elapsed: Duration) -> Result<RenderReport> {
        let mut report = self.first.report(spp, elapsed)?;
        let after = self.second.report(spp, elapsed)?;
        report.film.add(&after.film);
        report.add_counters(&after);
        Ok(report)
    }
}
