//! The sampler: Owen-scrambled Sobol (Burley 2020, via `sobol_burley`) with a per-pixel
//! scramble seed, or independent hashed random numbers. Every random number a path uses is
//! a pure function of (pixel, sample index, dimension, seed), so images do not depend on
//! thread count or scheduling.

use crate::config::SamplerKind;

/// Dimensions come in sets of four (sobol_burley's `sample_4d` computes a set for the price
/// of one dimension; a set equals four scalar `sample(index, 4*set + k, seed)` calls, which
/// is what the WGSL twin does).
/// Set 0: pixel jitter x, y, lens x, y. Set 1: shutter time.
pub const SET_CAMERA: u32 = 0;
pub const SET_TIME: u32 = 1;
pub const CAMERA_SETS: u32 = 2;
/// Per bounce two sets: the light set [select, u, v, -] indexed by `sample*S + s` for the
/// s-th of S shadow rays, and the BSDF set [lobe, u, v, roulette] indexed by `sample`.
pub const SETS_PER_BOUNCE: u32 = 2;
/// Legacy scalar dimension names (4*set + lane).
pub const DIM_PIXEL: u32 = 0;
pub const DIM_LENS: u32 = 2;
pub const DIM_TIME: u32 = 4;

/// Dimensions the Sobol branch answers (64 sets; more fall back to hashed numbers), and
/// sobol_burley's 2^16 sample indices.
const SOBOL_DIMS: u32 = 256;
const SOBOL_INDEX_BITS: u32 = 16;
/// Mixed into each dimension set's scramble seed (the WGSL twin uses the same).
const SET_SEED_SALT: u32 = 0x68e3_1da4;

/// 32-bit integer hash (lowbias32 by Chris Wellons): the WGSL twin uses the same constants.
#[inline]
pub fn hash_u32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846ca68b);
    x ^= x >> 16;
    x
}

#[inline]
pub fn hash_combine(a: u32, b: u32) -> u32 {
    hash_u32(a ^ b.wrapping_mul(0x9e3779b9).wrapping_add(0x7f4a7c15))
}

/// Uniform float in [0,1) from the top 24 bits.
#[inline]
pub fn u32_to_unit(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Per-pixel scramble seed from the render seed.
#[inline]
pub fn pixel_seed(pixel: u32, seed: u64) -> u32 {
    hash_combine(
        hash_u32(pixel),
        (seed as u32) ^ hash_u32((seed >> 32) as u32),
    )
}

#[derive(Clone, Copy, Debug)]
pub struct Sampler {
    pub kind: SamplerKind,
    pub seed: u32,
}

impl Sampler {
    pub fn new(kind: SamplerKind, pixel: u32, seed: u64) -> Self {
        Sampler {
            kind,
            seed: pixel_seed(pixel, seed),
        }
    }

    /// The Sobol scramble seed of sample `index`: sample indices past 2^16 continue in a
    /// fresh scramble of the next block.
    #[inline]
    fn block_seed(&self, index: u32) -> u32 {
        let block = index >> SOBOL_INDEX_BITS;
        if block == 0 {
            self.seed
        } else {
            hash_combine(self.seed, block)
        }
    }

    /// The padded sampler's scramble seed of dimension set `set`: every set draws Sobol's
    /// first four dimensions, each set under its own seed (padding, as Burley 2020 and
    /// sobol_burley describe it). The first dimensions are the best stratified (0 and 1 a
    /// (0,2)-sequence) and the seeds decorrelate the sets; the one sequence of
    /// [`SamplerKind::Sobol`] stratifies the sets together instead, which pays at a
    /// thousand samples and costs at tens (docs/conformance.md).
    #[inline]
    fn set_seed(&self, index: u32, set: u32) -> u32 {
        hash_combine(self.block_seed(index), set ^ SET_SEED_SALT)
    }

    /// The sample for (sample index, dimension), in [0,1).
    #[inline]
    pub fn get(&self, index: u32, dim: u32) -> f32 {
        match self.kind {
            SamplerKind::Sobol if dim < SOBOL_DIMS => sobol_burley::sample(
                index & ((1 << SOBOL_INDEX_BITS) - 1),
                dim,
                self.block_seed(index),
            ),
            SamplerKind::PaddedSobol if dim < SOBOL_DIMS => sobol_burley::sample(
                index & ((1 << SOBOL_INDEX_BITS) - 1),
                sobol_dim_of_lane(dim / 4, dim % 4),
                self.set_seed(index, dim / 4),
            ),
            _ => u32_to_unit(hash_combine(hash_combine(self.seed, index), dim)),
        }
    }

    #[inline]
    pub fn get2(&self, index: u32, dim: u32) -> [f32; 2] {
        [self.get(index, dim), self.get(index, dim + 1)]
    }

    /// Four dimensions `4*set .. 4*set+3` at once; equal to four `get` calls.
    #[inline]
    pub fn get4(&self, index: u32, set: u32) -> [f32; 4] {
        match self.kind {
            SamplerKind::Sobol if set * 4 < SOBOL_DIMS => sobol_burley::sample_4d(
                index & ((1 << SOBOL_INDEX_BITS) - 1),
                set,
                self.block_seed(index),
            ),
            SamplerKind::PaddedSobol if set * 4 < SOBOL_DIMS => {
                let v = sobol_burley::sample_4d(
                    index & ((1 << SOBOL_INDEX_BITS) - 1),
                    0,
                    self.set_seed(index, set),
                );
                [0, 1, 2, 3].map(|lane| v[sobol_dim_of_lane(set, lane) as usize])
            }
            _ => [0, 1, 2, 3].map(|k| self.get(index, set * 4 + k)),
        }
    }
}

/// The Sobol dimension (0..4) that lane `lane` of set `set` draws in the padded sampler.
/// Sobol's dimensions 0 and
/// 1 are a (0,2)-sequence, 1 and 2 only a (1,2)-sequence (two points share an elementary
/// box): the camera set's pixel jitter takes 0 and 1, and a bounce set's 2D point (lanes
/// 1 and 2, after the light selection or the BSDF lobe) takes them too.
#[inline]
pub fn sobol_dim_of_lane(set: u32, lane: u32) -> u32 {
    match set < CAMERA_SETS {
        true => lane,
        false => [2, 0, 1, 3][lane as usize & 3],
    }
}

/// Light-sample set of bounce `depth`: [select, u, v, -].
#[inline]
pub fn light_set(depth: u32) -> u32 {
    CAMERA_SETS + depth * SETS_PER_BOUNCE
}

/// BSDF set of bounce `depth`: [lobe, u, v, roulette].
#[inline]
pub fn bsdf_set(depth: u32) -> u32 {
    CAMERA_SETS + depth * SETS_PER_BOUNCE + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// How many of `n` = 2^m points fall in each elementary box of 2^a × 2^(m−a) (every
    /// split of the unit square into n equal boxes): one each in a (0,m,2)-net.
    fn worst_box_count(points: &[[f32; 2]]) -> usize {
        let m = points.len().trailing_zeros();
        let mut worst = 0;
        for a in 0..=m {
            let (nx, ny) = (1usize << a, 1usize << (m - a));
            let mut count = vec![0usize; nx * ny];
            for p in points {
                let (x, y) = ((p[0] * nx as f32) as usize, (p[1] * ny as f32) as usize);
                count[y.min(ny - 1) * nx + x.min(nx - 1)] += 1;
            }
            worst = worst.max(*count.iter().max().unwrap());
        }
        worst
    }

    /// The lanes that carry a 2D sample (the pixel jitter in lanes 0, 1; a light's or a
    /// BSDF's point in lanes 1, 2) are (0,m,2)-nets at power-of-two sample counts, in every
    /// set, not only the first: each set draws Sobol's first dimensions.
    #[test]
    fn every_padded_sets_two_dimensional_samples_are_stratified() {
        let s = Sampler::new(SamplerKind::PaddedSobol, 77, 5);
        for set in [
            SET_CAMERA,
            light_set(0),
            bsdf_set(0),
            light_set(3),
            bsdf_set(7),
        ] {
            let (a, b) = match set {
                SET_CAMERA => (0usize, 1usize),
                _ => (1, 2),
            };
            for n in [16u32, 32, 64] {
                {
                    let pts: Vec<[f32; 2]> = (0..n)
                        .map(|i| {
                            let v = s.get4(i, set);
                            [v[a], v[b]]
                        })
                        .collect();
                    assert_eq!(
                        worst_box_count(&pts),
                        1,
                        "set {set}, lanes {a} and {b}, {n} points"
                    );
                }
            }
        }
    }

    #[test]
    fn get4_equals_four_gets_for_both_kinds_and_past_the_sobol_range() {
        for kind in [
            SamplerKind::Sobol,
            SamplerKind::PaddedSobol,
            SamplerKind::Independent,
        ] {
            let s = Sampler::new(kind, 1234, 99);
            for index in [0u32, 1, 7, 1000, 65535, 65536, 200_000] {
                for set in [0u32, 1, 5, 63, 64, 100] {
                    let v = s.get4(index, set);
                    for k in 0..4 {
                        assert_eq!(v[k as usize].to_bits(), s.get(index, set * 4 + k).to_bits());
                    }
                }
            }
        }
    }
}
