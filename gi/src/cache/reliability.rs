//! Which gathered records a cache keeps: a record whose irradiance rests on a handful of
//! bright gather paths (its estimated relative error above `cache.max_rel_error`) is
//! rejected, so its pixels are path traced rather than smeared with its error.

use super::{Record, LUMINANCE};

/// Whether a gathered record's irradiance is trustworthy enough to interpolate: its
/// estimated relative standard error at most `max_rel_error` (0: every finite record).
pub fn reliable(r: &Record, max_rel_error: f32) -> bool {
    r.irradiance().is_finite() && (max_rel_error <= 0.0 || r.rel_error() <= max_rel_error)
}

/// The records a cache build rejected as unreliable, and the irradiance they carried
/// against all gathered (luminance sums).
#[derive(Default)]
pub struct RejectedRecords {
    pub count: usize,
    pub luminance: f64,
    pub gathered_luminance: f64,
}

impl RejectedRecords {
    /// The reliable ones of `records` (gathered at `pixels`, one each) and their pixels.
    pub fn filter(
        &mut self,
        records: Vec<Record>,
        pixels: &[u32],
        max_rel_error: f32,
    ) -> (Vec<Record>, Vec<u32>) {
        let mut kept = Vec::with_capacity(records.len());
        let mut kept_pixels = Vec::with_capacity(records.len());
        for (r, &px) in records.into_iter().zip(pixels) {
            let y = r.irradiance().dot(LUMINANCE) as f64;
            let y = if y.is_finite() { y } else { 0.0 };
            self.gathered_luminance += y;
            if reliable(&r, max_rel_error) {
                kept.push(r);
                kept_pixels.push(px);
            } else {
                self.count += 1;
                self.luminance += y;
            }
        }
        (kept, kept_pixels)
    }

    /// Share of the gathered irradiance the rejected records held.
    pub fn share(&self) -> f64 {
        if self.gathered_luminance > 0.0 {
            self.luminance / self.gathered_luminance
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;

    #[test]
    fn unreliable_records_are_rejected_and_counted() {
        let rec = |e: f32, err: f32| {
            let mut r = Record::new(Vec3::ZERO, Vec3::Z, 0.01, Vec3::splat(e), 1.0, 1.0);
            r.set_rel_error(err);
            r
        };
        let mut rej = RejectedRecords::default();
        let records = vec![
            rec(1.0, 0.05),
            rec(3.0, 0.9),
            rec(1.0, 0.25),
            rec(f32::NAN, 0.0),
        ];
        let (kept, pixels) = rej.filter(records, &[10, 11, 12, 13], 0.25);
        assert_eq!(pixels, vec![10, 12]);
        assert_eq!(kept.len(), 2);
        assert_eq!(rej.count, 2);
        assert!((rej.share() - 3.0 / 5.0).abs() < 1e-9, "{}", rej.share());
        // 0 keeps every finite record.
        let mut all = RejectedRecords::default();
        let (kept, _) = all.filter(vec![rec(1.0, 0.9)], &[0], 0.0);
        assert_eq!(kept.len(), 1);
    }
}
