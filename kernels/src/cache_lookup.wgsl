// cache_lookup: the irradiance cache on the GPU (uploaded by kernels/src/gpu/cache.rs as
// words of `bvh_nodes` after the accel's nodes: records, structure, and the parameters as
// the buffer's last words; see there why) and its lookup, mirroring IrradianceCache::lookup
// (gi/src/cache/mod.rs, weights.rs): the structure lists candidate records (each at most
// once), a candidate whose influence sphere a·R holds p goes to Ward's test (error
// |p − pᵢ|/Rᵢ + sqrt(1 − n·nᵢ) below a, not in front of p), and the valid ones are
// blended with weights 1/error, each extrapolated with its gradients and clamped at zero.
// A lookup without a valid record is a miss (count 0). The CPU sorts its candidates before
// summing; here they are summed in visiting order, so results agree to float rounding.
//
// With CACHE_STAGE: the cache_lookup stage kernel (mirrors kernels/src/cache_lookup.rs).
// Without it the module touches only group 1 binding 2 (the batch query kernel of
// kernels/src/gpu/cache.rs binds nothing else).
//
// The structure's walk is the generated module cache_walk, which imports the walk of the
// cache's lookup (kernels/src/lookups.rs): a shader is compiled for one structure. The
// walk defines cache_candidates(acc, p, n), which calls cache_visit for every candidate,
// and reads its own words with cache_index and its record indices with cache_item.
// #import scene
// #import frame
// #import cache_walk
// #if TEXTURES
// #import texture
// #endif

// Mirrors gi/src/cache/record.rs Record (nine vec4s).
struct CacheRecord {
    position_radius: vec4<f32>,
    normal_footprint: vec4<f32>,
    irradiance: vec4<f32>,
    rot_grad: array<vec4<f32>, 3>,
    trans_grad: array<vec4<f32>, 3>,
}

// Mirrors kernels/src/gpu/cache.rs GpuCacheParams: the last CACHE_PARAM_WORDS words of
// bvh_nodes, loaded by cache_load_params.
struct CacheParams {
    num_records: u32,
    accuracy: f32,
    behind_tolerance: f32,
    items_base: u32,
    records_base: u32,
    index_base: u32,
    _pad0: u32,
    _pad1: u32,
}

// vec4 words of CacheParams, the last words of bvh_nodes.
const CACHE_PARAM_WORDS: u32 = 2u;

var<private> cache: CacheParams;

fn cache_load_params() {
    let b = bvh_nodes_len() - CACHE_PARAM_WORDS;
    let w0 = bvh_nodes_get(b);
    let w1 = bvh_nodes_get(b + 1u);
    cache = CacheParams(
        w0.x,
        bitcast<f32>(w0.y),
        bitcast<f32>(w0.z),
        w0.w,
        w1.x,
        w1.y,
        0u,
        0u,
    );
}

// Word k (0..9) of record i: position_radius, normal_footprint, irradiance, rot_grad[0..3],
// trans_grad[0..3] (the CacheRecord layout). cache_visit reads words as its tests pass, so a
// candidate rejected by the sphere test costs one load, not nine.
fn cache_record_word(i: u32, k: u32) -> vec4<f32> {
    return bitcast<vec4<f32>>(bvh_nodes_get(cache.records_base + 9u * i + k));
}

// Word k of the lookup structure.
fn cache_index(k: u32) -> vec4<u32> {
    return bvh_nodes_get(cache.index_base + k);
}

struct CacheSum {
    sum: vec3<f32>,
    wsum: f32,
    count: u32,
}

// Result of a lookup: irradiance, and the records that contributed (0: a miss).
struct CacheResult {
    irradiance: vec3<f32>,
    records: u32,
}

fn cache_item(k: u32) -> u32 {
    return cache_index(cache.items_base + (k >> 2u))[k & 3u];
}

// One candidate: the sphere pre-test, Ward's weight with the behind test, the extrapolated
// irradiance (weights.rs valid_weight, in_front, extrapolate).
fn cache_visit(acc: ptr<function, CacheSum>, i: u32, p: vec3<f32>, n: vec3<f32>) {
    let position_radius = cache_record_word(i, 0u);
    let pi = position_radius.xyz;
    let radius = position_radius.w;
    let a = cache.accuracy;
    let dp = p - pi;
    let d2 = dot3(dp, dp);
    if d2 > a * a * radius * radius {
        return;
    }
    let ni = cache_record_word(i, 1u).xyz;
    let e = sqrt(d2) / radius + sqrt(max(1.0 - dot3(n, ni), 0.0));
    if !(e < a) {
        return;
    }
    if dot3(dp, (n + ni) * 0.5) < -cache.behind_tolerance * radius {
        return;
    }
    let w = 1.0 / max(e, 1e-6);
    let rot = cross3(ni, n);
    let irradiance = cache_record_word(i, 2u);
    let ex = vec3<f32>(
        irradiance.x + dot3(rot, cache_record_word(i, 3u).xyz) + dot3(dp, cache_record_word(i, 6u).xyz),
        irradiance.y + dot3(rot, cache_record_word(i, 4u).xyz) + dot3(dp, cache_record_word(i, 7u).xyz),
        irradiance.z + dot3(rot, cache_record_word(i, 5u).xyz) + dot3(dp, cache_record_word(i, 8u).xyz),
    );
    (*acc).sum += max(ex, vec3<f32>(0.0)) * w;
    (*acc).wsum += w;
    (*acc).count += 1u;
}

// Interpolated irradiance at p with normal n (facing the side being lit).
fn cache_lookup(p: vec3<f32>, n: vec3<f32>) -> CacheResult {
    cache_load_params();
    var acc = CacheSum(vec3<f32>(0.0), 0.0, 0u);
    cache_candidates(&acc, p, n);
    if acc.count == 0u {
        return CacheResult(vec3<f32>(0.0), 0u);
    }
    return CacheResult(acc.sum / acc.wsum, acc.count);
}

// #if CACHE_STAGE
// The stage: radiance += throughput · Kd/π · E at live diffuse/glossy hits; misses flagged
// in cache_queries.miss and counted (kernels/src/cache_lookup.rs). Constants DEEPER_FROM and
// PATH_FROM: the LookupSchedule.
fn cache_lookup_kernel(i: u32) {
    let p = live_item(i);
    set_cache_queries_miss(p, 0u);
    let m = surface_material(p);
    if m == NO_MATERIAL {
        return;
    }
    let mat = materials_get(m);
    if mat.kind != MAT_DIFFUSE && mat.kind != MAT_GLOSSY {
        return;
    }
    // LookupSchedule::looks_up (cache_lookup.rs): NOT_LOOKED_UP = 2 continues as a miss.
    let sample = paths_sample(p);
    if (PATH_FROM > 0u && sample >= PATH_FROM)
        || (DEEPER_FROM > 0u && sample >= DEEPER_FROM && paths_depth(p) == 0u) {
        set_cache_queries_miss(p, 2u);
        return;
    }
    let wo = -rays_dir_tmax(p).xyz;
    var n = surface_shading_normal(p).xyz;
    if dot3(n, wo) < 0.0 {
        n = -n;
    }
    let r = cache_lookup(surface_position(p).xyz, n);
    count_add(CNT_CACHE_LOOKUPS, 1u);
    if r.records == 0u {
        set_cache_queries_miss(p, 1u);
        count_add(CNT_CACHE_MISSES, 1u);
        return;
    }
    var kd = mat.kd;
    // #if TEXTURES
    let lod = texture_hit_lod(hits_prim(p), surface_position(p).w, rays_dir_tmax(p).xyz, paths_depth(p));
    kd = texture_hit_kd(mat, hits_prim(p), hits_bary(p), lod);
    // #endif
    let l = paths_throughput(p).xyz * kd * FRAC_1_PI * r.irradiance;
    set_paths_radiance(p, paths_radiance(p) + vec4<f32>(l, 0.0));
}
// #endif
