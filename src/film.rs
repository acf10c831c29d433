//! The accumulated film: per-pixel sums of a render's samples, and the image they make.
//!
//! A hybrid render that hands off to path tracing (`cache.path_from`) keeps the samples from
//! the hand-off on apart as well ([`HandedOff`]): the cache's samples carry an error that
//! does not average away, path tracing's only noise, so where the two estimates differ by
//! more than their noise the image weighs them by their estimated errors instead of by
//! their sample counts ([`Film::weighted_image`]). The weights are a function of the sums
//! alone, so films that add up (devices, parts) give the image of the whole render.

use glam::Vec4;

use crate::image_io::RgbImage;
use crate::metrics::REL_MSE_EPS;

/// Side of the square pixel blocks that share one weight between the samples before and
/// after a hand-off: 256 pixels × 3 channels make the block's error estimates steady, and
/// a block is small enough that the cache's error is alike within it.
pub const WEIGHT_BLOCK: u32 = 16;

/// The per-pixel sums of a render, as the store stage writes them.
#[derive(Clone, Debug)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    /// Sums over every sample of the render (before and after a hand-off).
    pub sum: Vec<Vec4>,
    pub sum_odd: Vec<Vec4>,
    pub sum_even: Vec<Vec4>,
    pub count: Vec<u32>,
    /// The samples from a hand-off on, a subset of the sums above; None without one.
    pub handed_off: Option<Box<HandedOff>>,
}

/// The samples of a render from sample index `from` on (path tracing's, after the hybrid's
/// cache samples `0 .. from`).
#[derive(Clone, Debug)]
pub struct HandedOff {
    pub from: u32,
    pub film: Film,
}

impl Film {
    /// A film of `width` × `height` pixels without samples.
    pub fn empty(width: u32, height: u32) -> Film {
        let n = width as usize * height as usize;
        Film {
            width,
            height,
            sum: vec![Vec4::ZERO; n],
            sum_odd: vec![Vec4::ZERO; n],
            sum_even: vec![Vec4::ZERO; n],
            count: vec![0; n],
            handed_off: None,
        }
    }

    fn mean_of(&self, sums: &[Vec4], counts: impl Fn(usize) -> f32) -> RgbImage {
        let mut img = RgbImage::new(self.width, self.height);
        for (i, px) in img.data.iter_mut().enumerate() {
            let c = counts(i);
            if c > 0.0 {
                let m = sums[i] / c;
                *px = [m.x, m.y, m.z];
            }
        }
        img
    }

    /// Every sample's mean per pixel, sum / count, whether or not the render handed off.
    pub fn plain_image(&self) -> RgbImage {
        self.mean_of(&self.sum, |i| self.count[i] as f32)
    }

    /// The image: the mean per pixel, or, after a hand-off, the two estimates weighted by
    /// their errors ([`Film::weighted_image`]).
    pub fn image(&self) -> RgbImage {
        match &self.handed_off {
            Some(h) if h.film.count.iter().any(|&c| c > 0) => self.weighted_image(h),
            _ => self.plain_image(),
        }
    }

    /// The samples before the hand-off at `h` (the sums less `h`'s).
    pub fn before(&self, h: &HandedOff) -> Film {
        self.minus(&h.film)
    }

    /// This film's samples less `other`'s, a subset of them (an earlier state of the same
    /// film, say).
    pub fn minus(&self, other: &Film) -> Film {
        let sub = |a: &[Vec4], b: &[Vec4]| a.iter().zip(b).map(|(x, y)| *x - *y).collect();
        Film {
            width: self.width,
            height: self.height,
            sum: sub(&self.sum, &other.sum),
            sum_odd: sub(&self.sum_odd, &other.sum_odd),
            sum_even: sub(&self.sum_even, &other.sum_even),
            count: self
                .count
                .iter()
                .zip(&other.count)
                .map(|(a, b)| a.saturating_sub(*b))
                .collect(),
            handed_off: None,
        }
    }

    /// Per block of [`WEIGHT_BLOCK`]² pixels: the estimate before the hand-off (H, the
    /// cache's samples: an error that stays) and the one after it (P, path tracing's:
    /// unbiased) differ by more than their noise where the cache is biased. Each one's
    /// variance (V_H, V_P) comes from its odd and even halves; E[(H − P)²] = b² + V_H + V_P
    /// for a bias b, all summed over the block with relMSE's weights 1 / (y² + ε). Where
    /// mean (H − P)² exceeds twice V_H + V_P, the block's pixels take
    /// w·H + (1 − w)·P with the w that minimises the expected squared error,
    /// V_P / (b² + V_H + V_P) = V_P / mean (H − P)², if that is below the plain mean's
    /// share of H (from / n): the cache's error fades as path tracing's noise falls,
    /// where the plain mean would keep a from / n share of it. Elsewhere the pixels keep
    /// the plain mean, which also keeps a low-discrepancy sequence's samples stratified
    /// across the hand-off (the two halves' errors are then anti-correlated, which an
    /// inverse-variance weight would throw away). Pixels with fewer than two samples on
    /// either side keep the plain mean.
    pub fn weighted_image(&self, h: &HandedOff) -> RgbImage {
        let mut img = self.plain_image();
        let head = self.before(h);
        let tail = &h.film;
        let (w, ht) = (self.width, self.height);
        // The variance of the mean of m samples from index `first` on, per channel, from the
        // means of their odd- and even-indexed halves (a, b): σ²/m with
        // E[(a − b)²] = σ² (1/m_odd + 1/m_even).
        let variance = |f: &Film, i: usize, first: u32| -> Option<Vec4> {
            let m = f.count[i];
            let mo = match first % 2 {
                0 => m / 2,
                _ => m.div_ceil(2),
            };
            let me = m - mo;
            if mo == 0 || me == 0 {
                return None;
            }
            let d = f.sum_odd[i] / mo as f32 - f.sum_even[i] / me as f32;
            Some(d * d / (1.0 / mo as f32 + 1.0 / me as f32) / m as f32)
        };
        for by in (0..ht).step_by(WEIGHT_BLOCK as usize) {
            for bx in (0..w).step_by(WEIGHT_BLOCK as usize) {
                let mut pixels = Vec::with_capacity((WEIGHT_BLOCK * WEIGHT_BLOCK) as usize);
                let (mut diff, mut var_h, mut var_p) = (0.0f64, 0.0f64, 0.0f64);
                for y in by..(by + WEIGHT_BLOCK).min(ht) {
                    for x in bx..(bx + WEIGHT_BLOCK).min(w) {
                        let i = (y * w + x) as usize;
                        let (Some(vh), Some(vp)) =
                            (variance(&head, i, 0), variance(tail, i, h.from))
                        else {
                            continue;
                        };
                        let d =
                            head.sum[i] / head.count[i] as f32 - tail.sum[i] / tail.count[i] as f32;
                        let y = img.data[i];
                        let (mut dd, mut hh, mut pp) = (0.0, 0.0, 0.0);
                        for c in 0..3 {
                            let weight = 1.0 / ((y[c] as f64).powi(2) + REL_MSE_EPS);
                            dd += weight * (d[c] as f64).powi(2);
                            hh += weight * vh[c] as f64;
                            pp += weight * vp[c] as f64;
                        }
                        if dd.is_finite() && hh.is_finite() && pp.is_finite() {
                            (diff, var_h, var_p) = (diff + dd, var_h + hh, var_p + pp);
                            pixels.push(i);
                        }
                    }
                }
                if diff <= 2.0 * (var_h + var_p) {
                    continue;
                }
                let optimal = (var_p / diff) as f32;
                for &i in &pixels {
                    let share = head.count[i] as f32 / self.count[i] as f32;
                    let wh = optimal.min(share);
                    let v = head.sum[i] / head.count[i] as f32 * wh
                        + tail.sum[i] / tail.count[i] as f32 * (1.0 - wh);
                    img.data[i] = [v.x, v.y, v.z];
                }
            }
        }
        img
    }

    /// Add `other`'s samples (a film of the same size: another device's or part's, or the
    /// same render's later samples from another session), the handed-off ones included.
    pub fn add(&mut self, other: &Film) {
        self.add_sums(other);
        if let Some(o) = &other.handed_off {
            let (w, h) = (self.width, self.height);
            self.handed_off
                .get_or_insert_with(|| {
                    Box::new(HandedOff {
                        from: o.from,
                        film: Film::empty(w, h),
                    })
                })
                .film
                .add_sums(&o.film);
        }
    }

    fn add_sums(&mut self, other: &Film) {
        let add = |a: &mut Vec<Vec4>, b: &[Vec4]| a.iter_mut().zip(b).for_each(|(x, y)| *x += *y);
        add(&mut self.sum, &other.sum);
        add(&mut self.sum_odd, &other.sum_odd);
        add(&mut self.sum_even, &other.sum_even);
        self.count
            .iter_mut()
            .zip(&other.count)
            .for_each(|(x, y)| *x += *y);
    }

    /// Means of the odd- and of the even-indexed samples (for noise estimates).
    pub fn odd_even_images(&self) -> (RgbImage, RgbImage) {
        // Samples 0..count alternate even, odd: count/2 odd ones, the rest even.
        let odd = self.mean_of(&self.sum_odd, |i| (self.count[i] / 2) as f32);
        let even = self.mean_of(&self.sum_even, |i| {
            (self.count[i] - self.count[i] / 2) as f32
        });
        (odd, even)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A film of one channel value per sample, from `samples(pixel, index)`, over sample
    /// indices `range`.
    fn film_of(
        w: u32,
        h: u32,
        range: std::ops::Range<u32>,
        samples: impl Fn(usize, u32) -> f32,
    ) -> Film {
        let mut f = Film::empty(w, h);
        for i in 0..(w * h) as usize {
            for s in range.clone() {
                let v = Vec4::splat(samples(i, s));
                f.sum[i] += v;
                match s % 2 {
                    0 => f.sum_even[i] += v,
                    _ => f.sum_odd[i] += v,
                }
                f.count[i] += 1;
            }
        }
        f
    }

    /// A hash-based uniform in [0, 1) per (pixel, sample, stream): fixed and independent.
    fn uniform(i: usize, s: u32, stream: u32) -> f32 {
        let mut x = (i as u64) << 32 ^ (s as u64) << 8 ^ stream as u64;
        x = x.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        x ^= x >> 31;
        x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x ^= x >> 29;
        (x >> 40) as f32 / (1u64 << 24) as f32
    }

    fn rel_mse(img: &RgbImage, truth: f32) -> f64 {
        let t = truth as f64;
        img.data
            .iter()
            .map(|p| (p[0] as f64 - t).powi(2) / (t * t + REL_MSE_EPS))
            .sum::<f64>()
            / img.data.len() as f64
    }

    /// A render of 64 samples handed off at 16: the first 16 are `head(pixel, sample)`,
    /// the rest unbiased noise about 0.5.
    fn handed_off_film(head: impl Fn(usize, u32) -> f32) -> Film {
        let (w, h, from, n) = (32, 32, 16, 64);
        let path = |i: usize, s: u32| uniform(i, s, 1); // mean 0.5, σ² 1/12
        let mut f = film_of(w, h, 0..from, head);
        let tail = film_of(w, h, from..n, path);
        f.add_sums(&tail);
        f.handed_off = Some(Box::new(HandedOff { from, film: tail }));
        f
    }

    #[test]
    fn a_biased_estimate_before_the_hand_off_fades_and_an_unbiased_one_keeps_the_plain_mean() {
        // The cache's samples: 0.5 + 0.1 bias with little noise. The plain mean keeps a
        // quarter of the bias (16 of 64 samples): 0.025 in every pixel.
        let biased = handed_off_film(|i, s| 0.6 + 0.02 * (uniform(i, s, 2) - 0.5));
        let (plain, weighted) = (biased.plain_image(), biased.image());
        let (ep, ew) = (rel_mse(&plain, 0.5), rel_mse(&weighted, 0.5));
        // Path's 48 samples alone: σ²/48 = 1/576 per pixel.
        let path_alone = (1.0 / 576.0) / (0.25 + REL_MSE_EPS);
        assert!(ew < ep, "biased cache: weighted {ew:.3e}, plain {ep:.3e}");
        assert!(
            ew < 1.15 * path_alone,
            "weighted {ew:.3e}, path alone {path_alone:.3e}"
        );

        // An unbiased cache: no block's difference exceeds the noise, and the image is the
        // plain mean.
        let unbiased = handed_off_film(|i, s| 0.5 + 0.5 * (uniform(i, s, 2) - 0.5));
        assert_eq!(unbiased.image().data, unbiased.plain_image().data);
    }

    #[test]
    fn films_that_add_up_give_the_whole_films_image() {
        let whole = handed_off_film(|i, s| 0.6 + 0.1 * uniform(i, s, 3));
        // Two parts: alternate rows of pixels, the rest of each left at zero.
        let mut parts = [Film::empty(32, 32), Film::empty(32, 32)];
        for (k, p) in parts.iter_mut().enumerate() {
            let keep = |i: usize| (i / 32) % 2 == k;
            let mask = |f: &Film| {
                let mut m = f.clone();
                m.handed_off = None;
                for i in 0..m.count.len() {
                    if !keep(i) {
                        m.sum[i] = Vec4::ZERO;
                        m.sum_odd[i] = Vec4::ZERO;
                        m.sum_even[i] = Vec4::ZERO;
                        m.count[i] = 0;
                    }
                }
                m
            };
            let t = whole.handed_off.as_ref().unwrap();
            *p = mask(&whole);
            p.handed_off = Some(Box::new(HandedOff {
                from: t.from,
                film: mask(&t.film),
            }));
        }
        let mut merged = Film::empty(32, 32);
        merged.add(&parts[0]);
        merged.add(&parts[1]);
        assert_eq!(merged.image().data, whole.image().data);
    }
}
