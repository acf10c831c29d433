//! Sizing batches to a deadline.

/// A batch's wall time as a fixed part plus a part per unit of work (a record of a cache
/// gather, a pass of a render), fitted to the batches measured so far, so that work under a
/// deadline sizes its next batch to end before it. A GPU batch's fixed part is large (the
/// bounce loop's roulette tail, its syncs and read-backs: on an H100 a gather of 2,048
/// records took 8.6 ms and one of 3,414 took 11.9 ms; a one-pass 256x256 render took 9 ms
/// and a 22-pass one 24 ms), so a cost per unit alone misjudges the batch after a small one:
/// a cache build overran its share by half, and a short render ran one-pass batches.
/// Batches a fit looks back over.
const FIT_BATCHES: usize = 4;

#[derive(Clone, Debug, Default)]
pub struct BatchCost {
    /// (units, seconds) of every batch measured.
    batches: Vec<(f64, f64)>,
}

impl BatchCost {
    pub fn record(&mut self, units: usize, seconds: f64) {
        if units > 0 {
            self.batches.push((units as f64, seconds.max(0.0)));
        }
    }

    /// (fixed seconds, seconds per unit), from the latest batches: a least-squares line
    /// through the last [`FIT_BATCHES`] of them, its fixed part kept between zero and the
    /// fastest one's time. The first batch leaves the fit once two more have run: it runs
    /// on cold caches and clocks (30 ms for a pass that then takes 8), and a line through
    /// it told later batches that passes were dear. One batch alone, or batches whose line
    /// does not rise with their size, are read as the latest batch split half and half, an
    /// estimate that errs towards a smaller next batch.
    fn fit(&self) -> Option<(f64, f64)> {
        let settled = match self.batches.len() {
            0 => return None,
            1 | 2 => &self.batches[..],
            _ => &self.batches[1..],
        };
        let pts = &settled[settled.len().saturating_sub(FIT_BATCHES)..];
        let &(last_x, last_y) = pts.last()?;
        let halves = (0.5 * last_y, 0.5 * last_y / last_x);
        if pts.len() < 2 {
            return Some(halves);
        }
        let n = pts.len() as f64;
        let (sx, sy) = pts
            .iter()
            .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
        let (mx, my) = (sx / n, sy / n);
        let sxx: f64 = pts.iter().map(|&(x, _)| (x - mx) * (x - mx)).sum();
        let sxy: f64 = pts.iter().map(|&(x, y)| (x - mx) * (y - my)).sum();
        if sxx <= 0.0 || sxy <= 0.0 {
            return Some(halves);
        }
        let per_unit = sxy / sxx;
        let fastest = pts.iter().map(|&(_, y)| y).fold(f64::INFINITY, f64::min);
        Some(((my - per_unit * mx).clamp(0.0, fastest), per_unit))
    }

    /// The most units a batch can take and still end within `seconds` (`None` before
    /// any batch was measured); 0 when not even the fixed part fits.
    pub fn units_within(&self, seconds: f64) -> Option<usize> {
        let (fixed, per_unit) = self.fit()?;
        let left = seconds - fixed;
        Some(if left <= 0.0 {
            0
        } else if per_unit <= 0.0 {
            usize::MAX
        } else {
            (left / per_unit).floor().min(usize::MAX as f64 / 2.0) as usize
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batch_cost_splits_fixed_and_per_unit_time_and_sizes_batches_to_the_time_left() {
        let mut c = BatchCost::default();
        assert_eq!(c.units_within(1.0), None, "no batch measured yet");
        // One batch: half of it taken as fixed, so the next batch errs small.
        c.record(2048, 0.008);
        assert_eq!(c.units_within(0.004), Some(0));
        assert_eq!(c.units_within(0.008), Some(2048));
        // Two sizes on the line 4 ms + 2 us per record: the line is recovered.
        let mut c = BatchCost::default();
        c.record(1000, 0.006);
        c.record(3000, 0.010);
        assert_eq!(c.units_within(0.003), Some(0), "under the fixed part");
        let n = c.units_within(0.014).unwrap();
        assert!((4990..=5000).contains(&n), "{n}");
        // A noisy line never gives a negative fixed part or a batch past the time.
        let mut c = BatchCost::default();
        c.record(1000, 0.002);
        c.record(2000, 0.0021);
        c.record(4000, 0.009);
        let n = c.units_within(0.009).unwrap();
        assert!(n <= 4000, "{n}");
        // A cold first batch (30 ms for one unit, then 8 ms for three) does not make units
        // dear: the latest batch, halved, says 4 ms fixed and 1.33 ms a unit.
        let mut c = BatchCost::default();
        c.record(1, 0.030);
        c.record(3, 0.008);
        assert_eq!(c.units_within(0.062), Some(43));
        // Once two more batches ran, the cold one leaves the fit: 7.25 ms + 0.25 ms a unit.
        c.record(11, 0.010);
        assert_eq!(c.units_within(0.050), Some(171));
    }
}
