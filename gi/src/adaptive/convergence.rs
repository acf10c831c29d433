//! Per-tile convergence criteria from the film's odd/even sums (DESIGN §5).
//!
//! The store stage keeps, per pixel, the sum of the samples with an odd sample index and the
//! sum of those with an even one. Two independent half-estimates of the pixel follow; their
//! difference estimates the error of the full estimate. The *means* must be compared: the
//! difference of the raw sums is a random walk that grows like √N and never falls below a
//! fixed ε.
//!
//! * [`Criterion::OddEvenMax`] — the paper's: the largest difference over the tile's pixels
//!   between the odd-pass mean and the even-pass mean (in luminance) must fall below ε.
//! * [`Criterion::Normalised`] — Dammertz et al. 2010 (and Cycles' adaptive sampling in
//!   spirit): the tile mean of |I − A| / √I, with I the full estimate and A the even half,
//!   so bright regions are not held to an absolute threshold that only dark ones can meet.

/// Rec. 709 luminance of linear RGB.
#[inline]
pub fn luminance(c: [f32; 3]) -> f32 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Criterion {
    /// max over pixels |mean_odd − mean_even| (luminance) < ε.
    #[default]
    OddEvenMax,
    /// mean over pixels |I − A| / sqrt(I + δ) < ε (Dammertz et al. 2010).
    Normalised,
}

impl Criterion {
    pub fn parse(s: &str) -> Option<Criterion> {
        match s.trim().to_ascii_lowercase().as_str() {
            "odd-even" | "oddeven" | "paper" | "odd-even-max" => Some(Criterion::OddEvenMax),
            "normalised" | "normalized" | "dammertz" | "relative" => Some(Criterion::Normalised),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Criterion::OddEvenMax => "odd-even",
            Criterion::Normalised => "normalised",
        }
    }
}

/// convergence.wgsl's `TileStatsParams` uniform.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TileStatsParams {
    pub width: u32,
    pub odd_base: u32,
    pub even_base: u32,
    pub tiles: u32,
    pub criterion: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// convergence.wgsl's `TileJob`: one tile of the pass and the samples its pixels have.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TileJob {
    pub x0: u32,
    pub y0: u32,
    pub w: u32,
    pub h: u32,
    pub samples: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// `TileStatsParams::criterion` of `c`.
pub fn criterion_word(c: Criterion) -> u32 {
    match c {
        Criterion::OddEvenMax => 0,
        Criterion::Normalised => 1,
    }
}

/// Keeps the normalised criterion finite on black pixels.
const NORMALISED_DELTA: f32 = 1e-4;

/// The sums of one pixel after `samples` samples with indices `0..samples`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PixelSums {
    pub sum_odd: [f32; 3],
    pub sum_even: [f32; 3],
    pub samples: u32,
}

impl PixelSums {
    /// (mean of the odd samples, mean of the even samples), or None before two samples.
    pub fn half_means(&self) -> Option<([f32; 3], [f32; 3])> {
        let n_odd = self.samples / 2;
        let n_even = self.samples - n_odd;
        if n_odd == 0 {
            return None;
        }
        let o = self.sum_odd.map(|x| x / n_odd as f32);
        let e = self.sum_even.map(|x| x / n_even as f32);
        Some((o, e))
    }
}

/// The tile's error under `criterion` (to be compared with ε); +inf while any pixel has
/// fewer than two samples, so such a tile is never called converged.
pub fn tile_error(criterion: Criterion, pixels: impl IntoIterator<Item = PixelSums>) -> f32 {
    let mut worst = 0f32;
    let mut total = 0f64;
    let mut n = 0usize;
    for p in pixels {
        let Some((o, e)) = p.half_means() else {
            return f32::INFINITY;
        };
        let (lo, le) = (luminance(o), luminance(e));
        match criterion {
            Criterion::OddEvenMax => {
                let d = (lo - le).abs();
                // NaN never converges.
                if d.is_nan() {
                    return f32::INFINITY;
                }
                worst = worst.max(d);
            }
            Criterion::Normalised => {
                let total_sum: f32 = luminance(p.sum_odd) + luminance(p.sum_even);
                let i = total_sum / p.samples as f32;
                let d = (i - le).abs() / (i.max(0.0) + NORMALISED_DELTA).sqrt();
                if d.is_nan() {
                    return f32::INFINITY;
                }
                total += d as f64;
            }
        }
        n += 1;
    }
    match criterion {
        Criterion::OddEvenMax => worst,
        Criterion::Normalised if n > 0 => (total / n as f64) as f32,
        Criterion::Normalised => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sums(samples: &[[f32; 3]]) -> PixelSums {
        let mut p = PixelSums::default();
        for (i, s) in samples.iter().enumerate() {
            let dst = if i % 2 == 1 {
                &mut p.sum_odd
            } else {
                &mut p.sum_even
            };
            for c in 0..3 {
                dst[c] += s[c];
            }
        }
        p.samples = samples.len() as u32;
        p
    }

    #[test]
    fn half_means_use_the_parity_counts() {
        let p = sums(&[[1.0; 3], [3.0; 3], [5.0; 3]]);
        let (o, e) = p.half_means().unwrap();
        assert_eq!(o, [3.0; 3]);
        assert_eq!(e, [3.0; 3]);
        assert!(sums(&[[1.0; 3]]).half_means().is_none());
    }

    #[test]
    fn too_few_samples_or_nan_never_converge() {
        for c in [Criterion::OddEvenMax, Criterion::Normalised] {
            assert_eq!(tile_error(c, [sums(&[[1.0; 3]])]), f32::INFINITY);
            assert_eq!(
                tile_error(c, [sums(&[[f32::NAN; 3], [1.0; 3]])]),
                f32::INFINITY
            );
        }
    }

    #[test]
    fn odd_even_max_is_the_largest_pixel_difference() {
        let a = sums(&[[1.0; 3], [1.0; 3]]);
        let b = sums(&[[1.0; 3], [2.0; 3], [1.0; 3], [2.0; 3]]);
        let e = tile_error(Criterion::OddEvenMax, [a, b]);
        assert!((e - 1.0).abs() < 1e-6, "{e}");
    }

    #[test]
    fn normalised_scales_with_the_square_root_of_intensity() {
        // The same relative noise at 100x the intensity: the absolute criterion grows 100x,
        // the normalised one 10x.
        let dim = sums(&[[1.0; 3], [2.0; 3]]);
        let bright = sums(&[[100.0; 3], [200.0; 3]]);
        let r_abs =
            tile_error(Criterion::OddEvenMax, [bright]) / tile_error(Criterion::OddEvenMax, [dim]);
        let r_norm =
            tile_error(Criterion::Normalised, [bright]) / tile_error(Criterion::Normalised, [dim]);
        assert!((r_abs - 100.0).abs() < 1e-3, "{r_abs}");
        assert!((r_norm - 10.0).abs() < 1e-2, "{r_norm}");
    }
}
