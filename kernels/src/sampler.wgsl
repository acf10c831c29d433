// sampler: Owen-scrambled Sobol (a bit-exact port of sobol_burley 0.5's `sample`) with a
// per-pixel scramble seed, or independent hashed numbers (mirrors sampler.rs).
// #import scene

const SAMPLER_SOBOL: u32 = 0u;
const SAMPLER_PADDED_SOBOL: u32 = 2u;
const SAMPLER_INDEPENDENT: u32 = 1u;
// Dimensions come in sets of four (sampler.rs): set 0 = pixel jitter x, y, lens x, y;
// set 1 = shutter time; per bounce a light set [select, u, v, -] (indexed by
// sample * S + s for the s-th of S shadow rays) and a BSDF set [lobe, u, v, roulette].
const SET_CAMERA: u32 = 0u;
const SET_TIME: u32 = 1u;
const CAMERA_SETS: u32 = 2u;
const SETS_PER_BOUNCE: u32 = 2u;
const SOBOL_DIMS: u32 = 256u;

// lowbias32 (Chris Wellons).
fn hash_u32(x_in: u32) -> u32 {
    var x = x_in;
    x ^= x >> 16u;
    x *= 0x7feb352du;
    x ^= x >> 15u;
    x *= 0x846ca68bu;
    x ^= x >> 16u;
    return x;
}

fn hash_combine(a: u32, b: u32) -> u32 {
    return hash_u32(a ^ (b * 0x9e3779b9u + 0x7f4a7c15u));
}

fn u32_to_unit(x: u32) -> f32 {
    return f32(x >> 8u) * (1.0 / 16777216.0);
}

// Per-pixel scramble seed from the render seed.
fn pixel_seed(pixel: u32) -> u32 {
    return hash_combine(hash_u32(pixel), scene.seed_lo ^ hash_u32(scene.seed_hi));
}

fn light_set(depth: u32) -> u32 {
    return CAMERA_SETS + depth * SETS_PER_BOUNCE;
}

fn bsdf_set(depth: u32) -> u32 {
    return CAMERA_SETS + depth * SETS_PER_BOUNCE + 1u;
}

// sobol_burley::parts::hash.
fn sb_hash(n_in: u32) -> u32 {
    var n = n_in ^ 0xe6fe3bebu;
    n ^= n >> 16u;
    n *= 0x7feb352du;
    n ^= n >> 15u;
    n *= 0x846ca68bu;
    n ^= n >> 16u;
    return n;
}

// sobol_burley::parts::owen_scramble_rev.
fn sb_owen_scramble_rev(n_in: u32, scramble: u32) -> u32 {
    var n = n_in;
    n ^= n * 0x3d20adeau;
    n += scramble;
    n *= (scramble >> 16u) | 1u;
    n ^= n * 0x05526c56u;
    n ^= n * 0x53a22864u;
    return n;
}

// sobol_burley::parts::sobol_rev: XOR of the direction vectors of the set bits among the
// top 16 of the reversed index (bit 31 - k selects vector k). The loop runs over all 16
// vectors so every thread reads the same uniform address.
fn sb_sobol_rev(index_rev: u32, dim: u32) -> u32 {
    let dset = (dim >> 2u) * 16u;
    let sub = dim & 3u;
    var sobol = 0u;
    for (var k = 0u; k < 16u; k++) {
        let v = sobol_table.v[dset + k];
        let bit = (index_rev >> (31u - k)) & 1u;
        sobol ^= select(0u, v[sub], bit == 1u);
    }
    return sobol;
}

// sobol_burley::sample(index < 2^16, dim < 256, seed).
fn sobol_sample(index: u32, dim: u32, seed: u32) -> f32 {
    let shuffled_rev = sb_owen_scramble_rev(reverseBits(index), sb_hash(seed ^ 0x79c68e4au));
    let sobol = sb_sobol_rev(shuffled_rev, dim);
    let s = dim & 3u;
    let c = select(select(0x912f69bau, 0x174f18abu, s == 1u), select(0x691e72cau, 0xb40cc1b8u, s == 3u), s >= 2u);
    let scramble = (dim >> 2u) ^ (seed * 0x9c8f2d3bu) ^ c;
    let r = sb_owen_scramble_rev(sobol, sb_hash(scramble));
    return bitcast<f32>((reverseBits(r) >> 9u) | 0x3f800000u) - 1.0;
}

// Sampler::block_seed: sample indices past 2^16 in a fresh scramble of the next block.
fn sobol_block_seed(seed: u32, index: u32) -> u32 {
    let block = index >> 16u;
    if block != 0u {
        return hash_combine(seed, block);
    }
    return seed;
}

// Sampler::set_seed (padded): every set draws Sobol's first four dimensions under its own
// scramble seed.
fn sobol_set_seed(seed: u32, index: u32, dim_set: u32) -> u32 {
    return hash_combine(sobol_block_seed(seed, index), dim_set ^ 0x68e31da4u);
}

// sampler::sobol_dim_of_lane: a bounce set's 2D point (lanes 1, 2) draws Sobol's dimensions
// 0 and 1, the (0,2)-sequence; the camera sets keep lane = dimension.
fn sobol_dim_of_lane(dim_set: u32, lane: u32) -> u32 {
    if dim_set < CAMERA_SETS {
        return lane;
    }
    return array<u32, 4>(2u, 0u, 1u, 3u)[lane & 3u];
}

// Sampler::get with an explicit kind (tests use both).
fn sampler_get_kind(kind: u32, seed: u32, index: u32, dim: u32) -> f32 {
    if kind == SAMPLER_SOBOL && dim < SOBOL_DIMS {
        return sobol_sample(index & 0xffffu, dim, sobol_block_seed(seed, index));
    }
    if kind == SAMPLER_PADDED_SOBOL && dim < SOBOL_DIMS {
        return sobol_sample(index & 0xffffu, sobol_dim_of_lane(dim >> 2u, dim & 3u), sobol_set_seed(seed, index, dim >> 2u));
    }
    return u32_to_unit(hash_combine(hash_combine(seed, index), dim));
}

fn sampler_get(seed: u32, index: u32, dim: u32) -> f32 {
    return sampler_get_kind(scene.sampler_kind, seed, index, dim);
}

fn sampler_get2(seed: u32, index: u32, dim: u32) -> vec2<f32> {
    return vec2<f32>(sampler_get(seed, index, dim), sampler_get(seed, index, dim + 1u));
}

// sobol_burley::sample_4d(index < 2^16, set < 64, seed): the four dimensions of a set at
// the cost of one (one index scramble, vec4 direction vectors); equals four sobol_sample.
fn sobol_sample4(index: u32, dim_set: u32, seed: u32) -> vec4<f32> {
    let shuffled_rev = sb_owen_scramble_rev(reverseBits(index), sb_hash(seed ^ 0x79c68e4au));
    var sobol = vec4<u32>(0u);
    for (var k = 0u; k < 16u; k++) {
        let bit = (shuffled_rev >> (31u - k)) & 1u;
        sobol ^= select(vec4<u32>(0u), sobol_table.v[dim_set * 16u + k], bit == 1u);
    }
    let scramble = vec4<u32>(dim_set ^ (seed * 0x9c8f2d3bu)) ^ vec4<u32>(0x912f69bau, 0x174f18abu, 0x691e72cau, 0xb40cc1b8u);
    var r: vec4<u32>;
    for (var k = 0u; k < 4u; k++) {
        r[k] = sb_owen_scramble_rev(sobol[k], sb_hash(scramble[k]));
    }
    return bitcast<vec4<f32>>((reverseBits(r) >> vec4<u32>(9u)) | vec4<u32>(0x3f800000u)) - vec4<f32>(1.0);
}

// Sampler::get4 with an explicit kind: dimensions 4 set .. 4 set + 3.
fn sampler_get4_kind(kind: u32, seed: u32, index: u32, dim_set: u32) -> vec4<f32> {
    if kind == SAMPLER_SOBOL && dim_set * 4u < SOBOL_DIMS {
        return sobol_sample4(index & 0xffffu, dim_set, sobol_block_seed(seed, index));
    }
    if kind == SAMPLER_PADDED_SOBOL && dim_set * 4u < SOBOL_DIMS {
        let v = sobol_sample4(index & 0xffffu, 0u, sobol_set_seed(seed, index, dim_set));
        if dim_set < CAMERA_SETS {
            return v;
        }
        return vec4<f32>(v.z, v.x, v.y, v.w);
    }
    let h = hash_combine(seed, index);
    let d = dim_set * 4u;
    return vec4<f32>(
        u32_to_unit(hash_combine(h, d)),
        u32_to_unit(hash_combine(h, d + 1u)),
        u32_to_unit(hash_combine(h, d + 2u)),
        u32_to_unit(hash_combine(h, d + 3u)),
    );
}

fn sampler_get4(seed: u32, index: u32, dim_set: u32) -> vec4<f32> {
    return sampler_get4_kind(scene.sampler_kind, seed, index, dim_set);
}
