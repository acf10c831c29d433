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
//! [`render_adaptive::adaptive_passes`](crate::render_adaptive::adaptive_passes), drives a
//! session through the tile scheduler's passes with the same trait: it traces its tiles
//! and returns their errors (computed on the host on the CPU, on the device on the GPU).
//! Two composites make several sessions one: [`Devices`] (one per GPU) and [`HandOff`]
//! (the hybrid's samples from `cache.path_from` on kept apart; on the GPU, on path
//! tracing's graph).

use std::time::Duration;

use anyhow::Result;
use rayflow_accel::AccelStats;
use rayflow_gi::adaptive::{Criterion, TileScheduler};
use rayflow_kernels::slots;
use rayflow_pipeline::{StageGraph, StageTimings};

use crate::render::{Film, HandedOff, RenderReport};
use crate::render_gpu::GpuInfo;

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
    /// (`total`: when its budget is a sample count, the global work item where the render
    /// ends, its work items counted from the first).
    fn prepare(&mut self, order: &[u32], total: Option<u64>, time: Option<f64>) -> Result<()> {
        let _ = (order, total, time);
        Ok(())
    }

    /// Work items of the next batch, `done` items into the render (the caller caps them by
    /// what a sample budget has left). `time`: under a time budget, the time left to this
    /// batch; `None` gives a whole pool.
    fn next_batch(&self, time: Option<TimeLeft>, done: u64) -> usize;

    /// Trace the global work items `next .. next + n` of `order`; the film accumulates.
    fn trace_range(&mut self, order: &[u32], next: u64, n: usize) -> Result<()>;

    /// Paths in flight.
    fn pool(&self) -> usize;

    /// Trace `tiles` ((tile, samples to take)) of `sched`, an adaptive pass: every pixel of a
    /// tile its next k samples, in ascending sample order. Returns the work items traced and
    /// each tile's error under `criterion` from the film's odd and even sums after them.
    fn trace_tiles(
        &mut self,
        sched: &TileScheduler,
        tiles: &[(usize, u32)],
        criterion: Criterion,
    ) -> Result<(u64, Vec<f32>)> {
        let _ = (sched, tiles, criterion);
        anyhow::bail!("this session renders whole passes, not adaptive tiles")
    }

    /// Bytes of the pool per path in flight where the pool lives in host memory (sizes an
    /// adaptive render's TMAX from `adaptive.memory_mb`); `None` where the device chose its
    /// own pool, which then bounds TMAX.
    fn host_bytes_per_path(&self) -> Option<u64> {
        None
    }

    /// Just before a timed loop starts its clock (the GPU's clock warm-up).
    fn before_clock(&mut self) -> Result<()> {
        Ok(())
    }

    /// After the last batch: wait for the device.
    fn finish(&mut self) -> Result<()> {
        Ok(())
    }

    /// Start from an earlier render's film sums (a resumed reference: one CPU session).
    fn load_film(&mut self, _film: &Film) -> Result<()> {
        anyhow::bail!("resuming a render (a reference) needs one CPU session")
    }

    /// The report of what the session traced: `spp` mean samples per pixel, `elapsed` the
    /// render's time.
    fn report(&self, spp: f64, elapsed: Duration) -> Result<RenderReport>;

    /// A statistics counter of the graph (`slots::COUNT_*`), summed over devices.
    fn counter(&self, name: &str) -> u64;

    /// The GPU summaries of the devices the session ran on (none on the CPU).
    fn gpu_infos(&self) -> Vec<GpuInfo> {
        Vec::new()
    }
}

/// What a session of one graph reports beside its executor's counters, stage times and
/// film: the film's size, the backend, the accel with its build time, and the graph.
#[derive(Clone, Debug)]
pub struct GraphReport {
    pub size: (u32, u32),
    pub backend: &'static str,
    pub build_time: Duration,
    pub accel: AccelStats,
    pub graph_text: String,
}

impl GraphReport {
    pub fn new<R>(
        size: (u32, u32),
        backend: &'static str,
        build_time: Duration,
        accel: &AccelStats,
        graph: &StageGraph<R>,
    ) -> GraphReport {
        GraphReport {
            size,
            backend,
            build_time,
            accel: accel.clone(),
            graph_text: graph.to_text(),
        }
    }

    /// The report of a session that traced `film`: its executor's counters
    /// (`slots::COUNT_*`) and stage times, and its slots' bytes less the film's as the pool's.
    pub fn report(
        &self,
        film: Film,
        spp: f64,
        elapsed: Duration,
        counter: impl Fn(&str) -> u64,
        timings: StageTimings,
        slot_bytes: u64,
    ) -> RenderReport {
        let film_bytes = self.size.0 as u64 * self.size.1 as u64 * (3 * 16 + 4);
        RenderReport {
            film,
            spp,
            elapsed,
            build_time: self.build_time,
            rays_traced: counter(slots::COUNT_RAYS),
            shadow_rays: counter(slots::COUNT_SHADOW_RAYS),
            paths: counter(slots::COUNT_PATHS),
            bad_samples: counter(slots::COUNT_BAD_SAMPLES),
            timings,
            accel: self.accel.clone(),
            backend: self.backend,
            pool_bytes: slot_bytes.saturating_sub(film_bytes) as usize,
            graph_text: self.graph_text.clone(),
        }
    }
}

/// Work items `next .. next + items.len()` of a render's global order: pixel
/// `order[g % P]`, sample `g / P`, without a division per item.
pub fn fill_work(order: &[u32], next: u64, items: &mut [u32], samples: &mut [u32]) {
    let p = order.len() as u64;
    let (mut j, mut s) = ((next % p) as usize, (next / p) as u32);
    for (item, sample) in items.iter_mut().zip(samples) {
        (*item, *sample) = (order[j], s);
        j += 1;
        if j == order.len() {
            j = 0;
            s += 1;
        }
    }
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

/// The first error of [`on_each`]'s results, if any.
fn all_ok(results: Vec<Result<()>>) -> Result<()> {
    results.into_iter().collect()
}

/// A render handed from one session to another at a sample index, so that the samples
/// from `cache.path_from` on (where the hybrid's lookup schedule stops looking the cache up)
/// are told apart, and the image weighs the cache's samples and path tracing's by their
/// errors (crate::film). With a `second` session (the GPU's: path tracing's own graph, as
/// the hybrid graph would still run its cache-lookup stage and the hybrid shading at every
/// bounce of those paths), work items of samples `0 .. from` go to `first`, later ones to
/// `second`, and the films add. Without one (the CPU's one graph), `first` traces them all
/// and its film at the hand-off is kept. Whole passes only (the one render loop); an
/// adaptive render keeps one graph.
pub struct HandOff {
    pub first: Box<dyn Session + Send>,
    pub second: Option<Box<dyn Session + Send>>,
    /// The first sample index after the hand-off.
    pub from: u32,
    /// Pixels of a pass, from the order [`Session::prepare`] gives.
    pixels: u64,
    /// Without `second`: `first`'s film when it reached the hand-off.
    at_hand_off: Option<Film>,
}

impl HandOff {
    pub fn new(
        first: Box<dyn Session + Send>,
        second: Option<Box<dyn Session + Send>>,
        from: u32,
    ) -> Result<Self> {
        if let Some(second) = &second {
            anyhow::ensure!(
                first.size() == second.size(),
                "a hand-off from a {:?} session to a {:?} one",
                first.size(),
                second.size()
            );
        }
        Ok(HandOff {
            first,
            second,
            from,
            pixels: 0,
            at_hand_off: None,
        })
    }

    /// The global work item where the samples after the hand-off start.
    fn boundary(&self) -> u64 {
        self.from as u64 * self.pixels
    }
}

impl Session for HandOff {
    fn size(&self) -> (u32, u32) {
        self.first.size()
    }

    fn prepare(&mut self, order: &[u32], total: Option<u64>, time: Option<f64>) -> Result<()> {
        // A pass is the order's pixels: the whole film's, or a part's (`Devices::part`).
        self.pixels = order.len() as u64;
        // `total` is where the render's work ends (items are global indices): with a second
        // session, the first one's ends at the boundary at the latest.
        let b = self.boundary();
        match &mut self.second {
            Some(second) => {
                self.first.prepare(order, total.map(|t| t.min(b)), time)?;
                second.prepare(order, total, time)
            }
            None => self.first.prepare(order, total, time),
        }
    }

    fn next_batch(&self, time: Option<TimeLeft>, done: u64) -> usize {
        let b = self.boundary();
        match (done < b, &self.second) {
            (true, _) => self.first.next_batch(time, done).min((b - done) as usize),
            (false, Some(second)) => second.next_batch(time, done),
            (false, None) => self.first.next_batch(time, done),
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
            let (start, first) = (next.max(b), &mut self.first);
            let after = match &mut self.second {
                Some(second) => second,
                None => {
                    if self.at_hand_off.is_none() {
                        self.at_hand_off = Some(first.report(0.0, Duration::ZERO)?.film);
                    }
                    first
                }
            };
            after.trace_range(order, start, (end - start) as usize)?;
        }
        Ok(())
    }

    fn pool(&self) -> usize {
        let second = self.second.as_ref().map_or(0, |s| s.pool());
        self.first.pool().max(second)
    }

    fn finish(&mut self) -> Result<()> {
        self.first.finish()?;
        self.second.as_mut().map_or(Ok(()), |s| s.finish())
    }

    fn report(&self, spp: f64, elapsed: Duration) -> Result<RenderReport> {
        let mut report = self.first.report(spp, elapsed)?;
        let after = match (&self.second, &self.at_hand_off) {
            (Some(second), _) => {
                let after = second.report(spp, elapsed)?;
                report.add_counters(&after);
                report.film.add(&after.film);
                after.film
            }
            (None, Some(before)) => report.film.minus(before),
            (None, None) => return Ok(report),
        };
        let from = self.from;
        report.film.handed_off = Some(Box::new(HandedOff { from, film: after }));
        Ok(report)
    }

    fn counter(&self, name: &str) -> u64 {
        let second = self.second.as_ref().map_or(0, |s| s.counter(name));
        self.first.counter(name) + second
    }

    fn gpu_infos(&self) -> Vec<GpuInfo> {
        self.first.gpu_infos()
    }
}

/// Runs of the global order per device: about eight per device, dealt out in turn, so
/// that each device's share is spread over the image.
const RUNS_PER_DEVICE: usize = 8;

/// One render over several devices' sessions (`--gpus N`). Every pixel belongs to one
/// device for the whole render: the global order is cut into runs of consecutive pixels
/// (tiles in Z order), dealt to the devices in turn, and each device traces whole passes
/// over its own pixels, all devices a batch of the same passes at once. A pixel's samples
/// are thus added on one device in ascending sample order, as one device adds them, and
/// the films add on the host (the other devices hold exact zeros there): the image is the
/// single device's, bit for bit, whatever the number of devices.
///
/// The same dealing makes a part of a render (`--part K/N`, [`Devices::part`]): one session
/// that takes share K of N, the pixels device K of N would trace.
pub struct Devices {
    pub sessions: Vec<Box<dyn Session + Send>>,
    /// Shares the global order is dealt into, and the share each session takes.
    shares: usize,
    share_of: Vec<usize>,
    /// Pixels of the global order (a pass).
    pixels: u64,
    /// Each session's pixels, in the global order's order.
    orders: Vec<Vec<u32>>,
    /// `prefix[d][i]`: device d's pixels among the first i of the global order.
    prefix: Vec<Vec<u32>>,
    /// The device each tile of an adaptive render belongs to, once handed out.
    owner: Vec<Option<usize>>,
}

impl Devices {
    pub fn new(sessions: Vec<Box<dyn Session + Send>>) -> Result<Self> {
        anyhow::ensure!(!sessions.is_empty(), "a render over no devices");
        let size = sessions[0].size();
        anyhow::ensure!(
            sessions.iter().all(|s| s.size() == size),
            "device sessions of different film sizes"
        );
        Ok(Devices {
            shares: sessions.len(),
            share_of: (0..sessions.len()).collect(),
            sessions,
            pixels: 0,
            orders: Vec::new(),
            prefix: Vec::new(),
            owner: Vec::new(),
        })
    }

    /// Share `index` of `count` through `session` alone: part `index` of a render split into
    /// `count` parts.
    pub fn part(session: Box<dyn Session + Send>, index: usize, count: usize) -> Result<Self> {
        anyhow::ensure!(index < count, "part {index} of {count}");
        let mut d = Devices::new(vec![session])?;
        d.shares = count;
        d.share_of = vec![index];
        Ok(d)
    }

    /// Device `d`'s local work index of global work item `g` (`p` pixels in a pass).
    fn local(&self, d: usize, g: u64, p: u64) -> u64 {
        let own = self.orders[d].len() as u64;
        (g / p) * own + self.prefix[d][(g % p) as usize] as u64
    }
}

impl Session for Devices {
    fn size(&self) -> (u32, u32) {
        self.sessions[0].size()
    }

    fn prepare(&mut self, order: &[u32], total: Option<u64>, time: Option<f64>) -> Result<()> {
        let n = self.sessions.len();
        let run = order.len().div_ceil(RUNS_PER_DEVICE * self.shares).max(1);
        // The session taking each share, if one does.
        let mut taker = vec![None; self.shares];
        for (d, &s) in self.share_of.iter().enumerate() {
            taker[s] = Some(d);
        }
        self.pixels = order.len() as u64;
        self.orders = vec![Vec::new(); n];
        self.prefix = vec![Vec::with_capacity(order.len() + 1); n];
        for (i, &px) in order.iter().enumerate() {
            for (d, pre) in self.prefix.iter_mut().enumerate() {
                pre.push(self.orders[d].len() as u32);
            }
            if let Some(d) = taker[(i / run) % self.shares] {
                self.orders[d].push(px);
            }
        }
        for (d, pre) in self.prefix.iter_mut().enumerate() {
            pre.push(self.orders[d].len() as u32);
        }
        let p = order.len() as u64;
        let totals: Vec<Option<u64>> = (0..n).map(|d| total.map(|t| self.local(d, t, p))).collect();
        let orders = &self.orders;
        all_ok(on_each(&mut self.sessions, |d, s| {
            match orders[d].is_empty() {
                true => Ok(()),
                false => s.prepare(&orders[d], totals[d], time),
            }
        }))
    }

    fn next_batch(&self, time: Option<TimeLeft>, done: u64) -> usize {
        // Each device's next batch and pixels, and the passes every device's next batch
        // holds (all take the same ones).
        let lens: Vec<(usize, usize)> = (0..self.sessions.len())
            .map(|d| {
                let n = self.sessions[d].next_batch(time, self.local(d, done, self.pixels));
                (n, self.orders[d].len())
            })
            .collect();
        let active = lens.iter().filter(|l| l.1 > 0);
        match active.map(|&(n, own)| n / own).min().unwrap_or(1) {
            // A device's pool holds less than its share of a pass: batches of the smallest
            // pool, which no device's share of a range exceeds.
            0 => lens.iter().map(|l| l.0).min().unwrap_or(1).max(1),
            k => k * self.pixels as usize,
        }
    }

    fn trace_range(&mut self, order: &[u32], next: u64, n: usize) -> Result<()> {
        let p = order.len() as u64;
        let ranges: Vec<(u64, usize)> = (0..self.sessions.len())
            .map(|d| {
                let a = self.local(d, next, p);
                (a, (self.local(d, next + n as u64, p) - a) as usize)
            })
            .collect();
        let orders = &self.orders;
        all_ok(on_each(&mut self.sessions, |d, s| match ranges[d] {
            (_, 0) => Ok(()),
            (a, m) => s.trace_range(&orders[d], a, m),
        }))
    }

    fn pool(&self) -> usize {
        self.sessions.iter().map(|s| s.pool()).sum()
    }

    fn trace_tiles(
        &mut self,
        sched: &TileScheduler,
        tiles: &[(usize, u32)],
        criterion: Criterion,
    ) -> Result<(u64, Vec<f32>)> {
        anyhow::ensure!(
            self.shares == self.sessions.len(),
            "an adaptive render does not split into parts (its scheduler decides from every tile)"
        );
        // Each device's share of the pass: (index in the pass, tile, samples). A tile stays
        // with the device it was first handed to (the one with the fewest tiles of that pass
        // so far) for as long as it is active, so its film and statistics stay there.
        self.owner.resize(sched.tiles.len(), None);
        let mut share: Vec<Vec<(usize, (usize, u32))>> = vec![Vec::new(); self.sessions.len()];
        for (i, &(t, k)) in tiles.iter().enumerate() {
            let d = *self.owner[t].get_or_insert_with(|| {
                (0..share.len())
                    .min_by_key(|&d| share[d].len())
                    .unwrap_or(0)
            });
            share[d].push((i, (t, k)));
        }
        let results = on_each(&mut self.sessions, |d, s| {
            let mine: Vec<(usize, u32)> = share[d].iter().map(|m| m.1).collect();
            match mine.is_empty() {
                true => Ok((0, Vec::new())),
                false => s.trace_tiles(sched, &mine, criterion),
            }
        });
        let (mut traced, mut errors) = (0, vec![f32::INFINITY; tiles.len()]);
        for (d, r) in results.into_iter().enumerate() {
            let (n, errs) = r?;
            traced += n;
            for (&(i, _), e) in share[d].iter().zip(errs) {
                errors[i] = e;
            }
        }
        Ok((traced, errors))
    }

    fn before_clock(&mut self) -> Result<()> {
        self.sessions.iter_mut().try_for_each(|s| s.before_clock())
    }

    fn finish(&mut self) -> Result<()> {
        all_ok(on_each(&mut self.sessions, |_, s| s.finish()))
    }

    fn report(&self, spp: f64, elapsed: Duration) -> Result<RenderReport> {
        let mut report = self.sessions[0].report(spp, elapsed)?;
        for s in &self.sessions[1..] {
            let r = s.report(spp, elapsed)?;
            report.film.add(&r.film);
            report.add_counters(&r);
        }
        Ok(report)
    }
    fn counter(&self, name: &str) -> u64 {
        self.sessions.iter().map(|s| s.counter(name)).sum()
    }

    fn gpu_infos(&self) -> Vec<GpuInfo> {
        self.sessions.iter().flat_map(|s| s.gpu_infos()).collect()
    }
}
