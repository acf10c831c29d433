//! Batch sizes of a GPU render under a time budget.
//!
//! A hardware GPU's pool holds several whole passes (11 at 1024×768 in 2 GiB of slots), and
//! one such batch takes tens of milliseconds, so a 0.06-s budget used to run a whole pool
//! and stop far past its time. [`TimedBatches`] starts with one pass (every pixel gets a
//! sample, and its time gives the rate), then gives each batch the whole passes that the
//! remaining time holds at the last batch's rate per pass: at least one, never more than
//! the pool. That rate folds the batch's fixed cost (the bounce loop's tail, its read-backs)
//! into each pass, so it overestimates a longer batch and the batch ends inside the budget.
//! Until session 13 a batch could also at most double the last one's passes; on an H200 a
//! one-pass `path` batch at 1024×768 took 14.6 ms and an eight-pass one 24 ms, so the
//! doubling steps (1, 2, 4, 8 passes) spent most of a 0.1-s budget on fixed costs.

use crate::render::Budget;

/// See the module documentation.
#[derive(Clone, Debug)]
pub struct TimedBatches {
    pixels: usize,
    pool: usize,
    /// The time budget, when the render has one and its pool holds several whole passes.
    seconds: Option<f64>,
    /// The last batch: work items and wall seconds.
    last: Option<(usize, f64)>,
}

impl TimedBatches {
    pub fn new(budget: Budget, pool: usize, pixels: usize) -> TimedBatches {
        let seconds = match budget {
            Budget::Seconds(s) if pixels > 0 && pool > pixels && pool.is_multiple_of(pixels) => {
                Some(s)
            }
            _ => None,
        };
        TimedBatches {
            pixels,
            pool,
            seconds,
            last: None,
        }
    }

    /// Work items of the next batch, `elapsed` seconds into the render (the caller still
    /// caps it by the work a sample budget has left).
    pub fn next_len(&self, elapsed: f64) -> usize {
        let Some(budget) = self.seconds else {
            return self.pool;
        };
        let Some((n, secs)) = self.last else {
            return self.pixels;
        };
        let pool_passes = self.pool / self.pixels;
        let last_passes = (n / self.pixels).max(1);
        let per_pass = secs / last_passes as f64;
        let remaining = budget - elapsed;
        let fit = if per_pass > 0.0 {
            (remaining / per_pass).floor().max(0.0) as usize
        } else {
            pool_passes
        };
        fit.clamp(1, pool_passes) * self.pixels
    }

    /// `n` work items took `seconds`.
    pub fn record(&mut self, n: usize, seconds: f64) {
        self.last = Some((n, seconds));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PX: usize = 1000;

    #[test]
    fn a_sample_budget_or_a_pool_of_one_pass_always_takes_the_pool() {
        let b = TimedBatches::new(Budget::Spp(64), 11 * PX, PX);
        assert_eq!(b.next_len(0.0), 11 * PX);
        let b = TimedBatches::new(Budget::Seconds(0.1), PX, PX);
        assert_eq!(b.next_len(0.0), PX);
        // A pool of part of a pass (a big film): the pool, whatever the time.
        let b = TimedBatches::new(Budget::Seconds(0.1), 700, PX);
        assert_eq!(b.next_len(0.05), 700);
    }

    #[test]
    fn the_first_batch_is_one_pass_and_later_ones_fill_the_remaining_time() {
        let mut b = TimedBatches::new(Budget::Seconds(0.1), 11 * PX, PX);
        assert_eq!(b.next_len(0.0), PX, "one pass first");
        // One pass took 15 ms: 85 ms are left, 5 passes fit at that rate.
        b.record(PX, 0.015);
        assert_eq!(b.next_len(0.015), 5 * PX);
        // 5 passes took 20 ms (4 ms a pass): 65 ms left hold 16, the pool 11.
        b.record(5 * PX, 0.020);
        assert_eq!(b.next_len(0.035), 11 * PX);
        // 11 passes in 22 ms (2 ms a pass), 43 ms left: 21 fit, the pool again.
        b.record(11 * PX, 0.022);
        assert_eq!(b.next_len(0.057), 11 * PX);
        b.record(11 * PX, 0.022);
        // 21 ms left: 10 passes.
        assert_eq!(b.next_len(0.079), 10 * PX);
        b.record(10 * PX, 0.020);
        // Past the budget: one pass (the driver stops before running it).
        assert_eq!(b.next_len(0.101), PX);
    }

    #[test]
    fn a_long_budget_grows_to_the_whole_pool() {
        let mut b = TimedBatches::new(Budget::Seconds(10.0), 11 * PX, PX);
        let mut n = b.next_len(0.0);
        for _ in 0..6 {
            b.record(n, 0.003 * (n / PX) as f64);
            n = b.next_len(0.5);
        }
        assert_eq!(n, 11 * PX);
    }
}
