// Tile statistics on the GPU (mirrors convergence.rs's tile_error): one workgroup per tile
// of the pass reads the film's odd/even sums in place and writes the tile's error, so only
// the per-tile array comes back to the host. Criterion 0 = odd-even max (the paper's: the
// largest |mean_odd - mean_even| in luminance over the tile's pixels), 1 = normalised
// (Dammertz et al.: the tile mean of |I - A| / sqrt(I + delta), I the full mean, A the even
// half's). +inf when the tile has fewer than two samples or any pixel's difference is NaN.
// The reduction runs in a tree (max is exact; the normalised mean adds in another order
// than the CPU's f64 loop: equal within float rounding).

struct TileStatsParams {
    // Image width in pixels.
    width: u32,
    // First vec4 of film.sum_odd / film.sum_even in their arenas.
    odd_base: u32,
    even_base: u32,
    tiles: u32,
    criterion: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// One tile of the pass: its rectangle and the samples each of its pixels has.
struct TileJob {
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
    samples: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<storage, read> film_odd: array<vec4<u32>>;
@group(0) @binding(1) var<storage, read> film_even: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read> jobs: array<TileJob>;
@group(0) @binding(3) var<storage, read_write> errors: array<f32>;
@group(0) @binding(4) var<uniform> params: TileStatsParams;

const WG: u32 = 64u;
// convergence.rs's NORMALISED_DELTA.
const NORMALISED_DELTA: f32 = 1e-4;

var<workgroup> partial: array<f32, WG>;
var<workgroup> any_nan: atomic<u32>;

fn luminance(c: vec3<f32>) -> f32 {
    return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
}

fn f32_infinity() -> f32 {
    return bitcast<f32>(0x7f800000u);
}

@compute @workgroup_size(64)
fn tile_stats(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid3: vec3<u32>, @builtin(num_workgroups) ng: vec3<u32>) {
    let lid = lid3.x;
    for (var t = wid.x; t < params.tiles; t += ng.x) {
        let job = jobs[t];
        let n_odd = job.samples / 2u;
        let n_even = job.samples - n_odd;
        if lid == 0u {
            atomicStore(&any_nan, 0u);
        }
        workgroupBarrier();
        var acc = 0.0;
        let count = job.w * job.h;
        if n_odd > 0u {
            for (var i = lid; i < count; i += WG) {
                let px = (job.y0 + i / job.w) * params.width + job.x0 + i % job.w;
                let so = bitcast<vec4<f32>>(film_odd[params.odd_base + px]).xyz;
                let se = bitcast<vec4<f32>>(film_even[params.even_base + px]).xyz;
                let o = so / f32(n_odd);
                let e = se / f32(n_even);
                let le = luminance(e);
                var d: f32;
                if params.criterion == 0u {
                    d = abs(luminance(o) - le);
                } else {
                    let total = luminance(so) + luminance(se);
                    let full = total / f32(job.samples);
                    d = abs(full - le) / sqrt(max(full, 0.0) + NORMALISED_DELTA);
                }
                // NaN compares false with everything.
                if !(d == d) {
                    atomicStore(&any_nan, 1u);
                } else if params.criterion == 0u {
                    acc = max(acc, d);
                } else {
                    acc += d;
                }
            }
        }
        partial[lid] = acc;
        workgroupBarrier();
        for (var s = WG / 2u; s > 0u; s /= 2u) {
            if lid < s {
                if params.criterion == 0u {
                    partial[lid] = max(partial[lid], partial[lid + s]);
                } else {
                    partial[lid] = partial[lid] + partial[lid + s];
                }
            }
            workgroupBarrier();
        }
        if lid == 0u {
            var err = partial[0];
            if params.criterion == 1u {
                err = select(0.0, err / f32(count), count > 0u);
            }
            if n_odd == 0u || atomicLoad(&any_nan) != 0u {
                err = f32_infinity();
            }
            errors[t] = err;
        }
        workgroupBarrier();
    }
}
