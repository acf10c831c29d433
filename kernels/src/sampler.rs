//! The sampler: Owen-scrambled Sobol (Burley 2020, via `sobol_burley`) with a per-pixel
//! scramble seed, or independent hashed random numbers. Every random number a path uses is
//! a pure function of (pixel, sample index, dimension, seed), so images do not depend on
//! thread count or scheduling.

use rayflow_pipeline::SamplerKind;

/// Dimensions used before the first bounce: pixel jitter (2), lens (2), shutter time (1).
pub const DIM_PIXEL: u32 = 0;
pub const DIM_LENS: u32 = 2;
pub const DIM_TIME: u32 = 4;
pub const CAMERA_DIMS: u32 = 5;
/// Per bounce: light select, light uv (2), BSDF lobe, BSDF direction (2), roulette.
pub const DIMS_PER_BOUNCE: u32 = 7;
pub const BOUNCE_LIGHT_SELECT: u32 = 0;
pub const BOUNCE_LIGHT_UV: u32 = 1;
pub const BOUNCE_LOBE: u32 = 3;
pub const BOUNCE_BSDF_UV: u32 = 4;
pub const BOUNCE_RR: u32 = 6;

/// sobol_burley offers 256 dimensions and 2^16 sample indices.
const SOBOL_DIMS: u32 = 256;
const SOBOL_INDEX_BITS: u32 = 16;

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
    hash_combine(hash_u32(pixel), (seed as u32) ^ hash_u32((seed >> 32) as u32))
}

#[derive(Clone, Copy, Debug)]
pub struct Sampler {
    pub kind: SamplerKind,
    pub seed: u32,
}

impl Sampler {
    pub fn new(kind: SamplerKind, pixel: u32, seed: u64) -> Self {
        Sampler { kind, seed: pixel_seed(pixel, seed) }
    }

    /// The sample for (sample index, dimension), in [0,1).
    #[inline]
    pub fn get(&self, index: u32, dim: u32) -> f32 {
        match self.kind {
            SamplerKind::Sobol if dim < SOBOL_DIMS => {
                // Sample indices past 2^16 continue in a fresh scramble of the next block.
                let block = index >> SOBOL_INDEX_BITS;
                let seed = if block == 0 { self.seed } else { hash_combine(self.seed, block) };
                sobol_burley::sample(index & ((1 << SOBOL_INDEX_BITS) - 1), dim, seed)
            }
            _ => u32_to_unit(hash_combine(hash_combine(self.seed, index), dim)),
        }
    }

    #[inline]
    pub fn get2(&self, index: u32, dim: u32) -> [f32; 2] {
        [self.get(index, dim), self.get(index, dim + 1)]
    }
}

/// First dimension of bounce `depth`'s block.
#[inline]
pub fn bounce_dim(depth: u32, offset: u32) -> u32 {
    CAMERA_DIMS + depth * DIMS_PER_BOUNCE + offset
}
