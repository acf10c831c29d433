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

/// sobol_burley offers 256 dimensions (64 sets) and 2^16 sample indices.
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

    /// The sample for (sample index, dimension), in [0,1).
    #[inline]
    pub fn get(&self, index: u32, dim: u32) -> f32 {
        match self.kind {
            SamplerKind::Sobol if dim < SOBOL_DIMS => {
                // Sample indices past 2^16 continue in a fresh scramble of the next block.
                let block = index >> SOBOL_INDEX_BITS;
                let seed = if block == 0 {
                    self.seed
                } else {
                    hash_combine(self.seed, block)
                };
                sobol_burley::sample(index & ((1 << SOBOL_INDEX_BITS) - 1), dim, seed)
            }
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
            SamplerKind::Sobol if set * 4 < SOBOL_DIMS => {
                let block = index >> SOBOL_INDEX_BITS;
                let seed = if block == 0 {
                    self.seed
                } else {
                    hash_combine(self.seed, block)
                };
                sobol_4d(index & ((1 << SOBOL_INDEX_BITS) - 1), set, seed)
            }
            _ => [0, 1, 2, 3].map(|k| self.get(index, set * 4 + k)),
        }
    }
}

/// XOR tables of the Sobol direction vectors, per 4-dimension set and per nibble of the
/// scrambled 16-bit index: `[set][nibble][value]` is the XOR of the (bit-reversed, as
/// sobol_burley keeps them) vectors of `value`'s set bits in that nibble, the nibble's top bit
/// the lowest vector. Four loads replace sobol_burley's loop over the index's set bits, whose
/// trip count is random (the index is scrambled first) and costs a mispredicted branch per
/// sample. 64 sets × 4 nibbles × 16 values × 16 bytes = 64 KiB; a render touches the sets
/// of its bounces only.
type NibbleTables = [[[[u32; 4]; 16]; 4]; (SOBOL_DIMS / 4) as usize];

fn nibble_tables() -> &'static NibbleTables {
    static TABLES: std::sync::OnceLock<Box<NibbleTables>> = std::sync::OnceLock::new();
    TABLES.get_or_init(|| {
        let mut t: Box<NibbleTables> = Box::new([[[[0; 4]; 16]; 4]; (SOBOL_DIMS / 4) as usize]);
        for (set, per_set) in t.iter_mut().enumerate() {
            // Vector k (k = 0..16) is the sequence at the index whose k-th bit from the top
            // alone is set.
            let vector = |k: u32, lane: u32| {
                sobol_burley::parts::sobol_rev(1u32 << (31 - k), set as u32 * 4 + lane)
            };
            for (nibble, values) in per_set.iter_mut().enumerate() {
                for (value, entry) in values.iter_mut().enumerate() {
                    for (lane, word) in entry.iter_mut().enumerate() {
                        for b in 0..4u32 {
                            if value & (8 >> b) != 0 {
                                *word ^= vector(4 * nibble as u32 + b, lane as u32);
                            }
                        }
                    }
                }
            }
        }
        t
    })
}

/// `sobol_burley::sample_4d(index, set, seed)` (index < 2^16, set < 64), bit for bit: the
/// same scrambles around a table lookup of the Sobol point ([`NibbleTables`]).
#[inline]
fn sobol_4d(index: u32, set: u32, seed: u32) -> [f32; 4] {
    use sobol_burley::parts::{hash, hash_int4, owen_scramble_int4_rev, owen_scramble_rev, Int4};
    debug_assert!(index < (1 << SOBOL_INDEX_BITS) && set < SOBOL_DIMS / 4);
    let rev = owen_scramble_rev(index.reverse_bits(), hash(seed ^ 0x79c68e4a));
    let t = &nibble_tables()[set as usize];
    let nib = |q: usize| (rev >> (28 - 4 * q)) as usize & 0xf;
    let (a, b, c, d) = (t[0][nib(0)], t[1][nib(1)], t[2][nib(2)], t[3][nib(3)]);
    let sobol: Int4 = [0, 1, 2, 3].map(|l| a[l] ^ b[l] ^ c[l] ^ d[l]).into();
    let scramble = {
        let seed: Int4 = [seed.wrapping_mul(0x9c8f2d3b); 4].into();
        let ds: Int4 = [set; 4].into();
        seed ^ ds ^ [0x912f69ba, 0x174f18ab, 0x691e72ca, 0xb40cc1b8].into()
    };
    owen_scramble_int4_rev(sobol, hash_int4(scramble))
        .reverse_bits()
        .to_f32_norm()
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

    /// The table lookup is sobol_burley's 4-d sample bit for bit, over every set, indices
    /// with every bit pattern of the 16 and many seeds.
    #[test]
    fn table_sobol_equals_sobol_burley() {
        let mut h = 1u32;
        for set in 0..SOBOL_DIMS / 4 {
            for k in 0..400u32 {
                h = hash_u32(h.wrapping_add(k));
                let index = match k {
                    0 => 0,
                    1 => 0xffff,
                    2..=17 => 1 << (k - 2),
                    _ => h & 0xffff,
                };
                let seed = hash_u32(h ^ 0x5bd1e995);
                let want = sobol_burley::sample_4d(index, set, seed);
                let got = sobol_4d(index, set, seed);
                for l in 0..4 {
                    assert_eq!(
                        got[l].to_bits(),
                        want[l].to_bits(),
                        "set {set} index {index} seed {seed:#x} lane {l}"
                    );
                }
            }
        }
    }

    #[test]
    fn get4_equals_four_gets_for_both_kinds_and_past_the_sobol_range() {
        for kind in [SamplerKind::Sobol, SamplerKind::Independent] {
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
