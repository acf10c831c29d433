//! Batch sizes of a render under a time budget: the budget is only checked between
//! batches, so each batch is sized to end in time. Two planners, one per kind of pool.
//!
//! [`TimedBatches`], for a pool of whole passes (a GPU's). A hardware GPU's pool holds
//! several whole passes (11 at 1024×768 in 2 GiB of slots), and one such batch takes tens
//! of milliseconds, so a 0.06-s budget that ran a whole pool would stop far past its time.
//! It starts with one pass (every pixel gets a sample, and its time gives the rate), then
//! gives each batch the whole passes that the remaining time holds at the cost the batches
//! so far ran at: a fixed part per batch (the bounce loop's tail, its syncs and read-backs)
//! plus a part per pass ([`BatchCost`]). At least one pass, never more than the pool. A cost
//! per pass alone (the fixed part folded in) gave a 256×256 render after a 20-ms cache
//! build four one-pass batches of 7–10 ms each, where one batch of all four passes takes
//! about as long as one.
//!
//! [`slice_of_budget`], for a pool whose batches cost in proportion to their size.

use crate::batch_cost::BatchCost;

/// Work items of the next batch from a pool of `pool` under a time budget, `done` items
/// into the render, for a pool that holds no whole pass or whose batches cost in proportion
/// to their size (the CPU's): about an eighth of the budget (and no more than the time left)
/// at the rate measured so far, or a full pool of 131072 paths would overrun a 0.1 s budget
/// several times on a small CPU. The first batch, before any rate is known, is 1024 items.
pub fn slice_of_budget(budget: f64, elapsed: f64, done: u64, pool: usize) -> usize {
    const FIRST: usize = 1024;
    if done == 0 || elapsed <= 0.0 {
        return FIRST.min(pool);
    }
    let rate = done as f64 / elapsed;
    let slice = (budget / 8.0).min((budget - elapsed).max(0.0)).max(1e-3);
    ((rate * slice) as usize).clamp(256.min(pool), pool)
}

/// See the module documentation.
#[derive(Clone, Debug)]
pub struct TimedBatches {
    pixels: usize,
    pool: usize,
    /// The time budget, when the render has one and its pool holds several whole passes.
    seconds: Option<f64>,
    /// The batches so far, in passes.
    cost: BatchCost,
}

impl TimedBatches {
    /// Batches of a render with `time_budget` seconds (`None`: a sample budget, every batch
    /// the pool) over a pool of `pool` work items and `pixels` pixels.
    pub fn new(time_budget: Option<f64>, pool: usize, pixels: usize) -> TimedBatches {
        let whole_passes = pixels > 0 && pool > pixels && pool.is_multiple_of(pixels);
        let seconds = time_budget.filter(|_| whole_passes);
        TimedBatches {
            pixels,
            pool,
            seconds,
            cost: BatchCost::default(),
        }
    }

    /// Work items of the next batch, `elapsed` seconds into the render (the caller still
    /// caps it by the work a sample budget has left).
    pub fn next_len(&self, elapsed: f64) -> usize {
        let Some(budget) = self.seconds else {
            return self.pool;
        };
        let pool_passes = self.pool / self.pixels;
        let Some(fit) = self.cost.units_within(budget - elapsed) else {
            return self.pixels;
        };
        fit.clamp(1, pool_passes) * self.pixels
    }

    /// `n` work items took `seconds`.
    pub fn record(&mut self, n: usize, seconds: f64) {
        self.cost.record((n / self.pixels).max(1), seconds);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PX: usize = 1000;

    #[test]
    fn a_sample_budget_or_a_pool_of_one_pass_always_takes_the_pool() {
        let b = TimedBatches::new(None, 11 * PX, PX);
        assert_eq!(b.next_len(0.0), 11 * PX);
        let b = TimedBatches::new(Some(0.1), PX, PX);
        assert_eq!(b.next_len(0.0), PX);
        // A pool of part of a pass (a big film): the pool, whatever the time.
        let b = TimedBatches::new(Some(0.1), 700, PX);
        assert_eq!(b.next_len(0.05), 700);
    }

    #[test]
    fn the_first_batch_is_one_pass_and_later_ones_fill_the_remaining_time() {
        let mut b = TimedBatches::new(Some(0.1), 11 * PX, PX);
        assert_eq!(b.next_len(0.0), PX, "one pass first");
        // One pass took 20 ms, taken as 10 ms fixed + 10 ms a pass: 80 ms left hold 7.
        b.record(PX, 0.020);
        assert_eq!(b.next_len(0.020), 7 * PX);
        // 7 passes took 24 ms: the line through both is 19.33 ms + 0.67 ms a pass, the
        // 56 ms left hold the whole pool.
        b.record(7 * PX, 0.024);
        assert_eq!(b.next_len(0.044), 11 * PX);
        // Fixed costs dominate: 22 ms left hold one batch of 3 passes, not 1.
        b.record(11 * PX, 0.026);
        assert_eq!(b.next_len(0.078), 3 * PX);
        // Past the budget: one pass (the driver stops before running it).
        assert_eq!(b.next_len(0.101), PX);
    }

    #[test]
    fn a_long_budget_grows_to_the_whole_pool() {
        let mut b = TimedBatches::new(Some(10.0), 11 * PX, PX);
        let mut n = b.next_len(0.0);
        for _ in 0..6 {
            b.record(n, 0.003 * (n / PX) as f64);
            n = b.next_len(0.5);
        }
        assert_eq!(n, 11 * PX);
    }
}
