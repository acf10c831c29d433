//! LDR-FLIP (Andersson et al., "FLIP: A Difference Evaluator for Alternating Images", HPG 2020),
//! a Rust port of NVIDIA's reference C++ implementation (NVlabs/flip, `cpp/CPP/image.h`,
//! `color.h`, `common/sharedflip.h`, as vendored by the `nv-flip-sys` crate), written to do the
//! same f32 operations in the same order, so that its error map agrees with `nv_flip::flip`
//! bit for bit on x86-64 (tested in `tests/metrics.rs`), but vectorised, multi-threaded (rayon)
//! and with the 8-bit sRGB decode in a table: about 2× faster than the C++ on one core (about
//! 40 % of its CPU time goes to the same `powf` calls, 9 a pixel, kept for exactness).
//!
//! Pipeline (inputs are 8-bit sRGB, values / 255):
//! 1. sRGB → linear RGB → XYZ (D65) → YCxCz (opponent space).
//! 2. Colour: separable CSF filters at `ppd` pixels per degree (Gaussians from the paper; the
//!    blue-yellow one a sum of two, split into two separable passes), clamp-to-edge borders;
//!    back to linear RGB clamped to [0,1], → CIELab, Hunt adjustment (a,b scaled by 0.01·L),
//!    HyAB distance, ^0.7, and the paper's remap to [0,1] (knee at 0.4·cmax → 0.95).
//! 3. Features: on the normalised achromatic channel (Y+16)/116, first (edges) and second
//!    (points) Gaussian derivatives with σ = 0.5·0.082·ppd; feature difference
//!    ΔF = (max(|Δedge|, |Δpoint|)/√2)^0.5.
//! 4. FLIP = ΔE_colour^(1 − ΔF).

// Constants are copied digit for digit from the C++.
#![allow(clippy::excessive_precision)]

use rayon::prelude::*;
use std::sync::OnceLock;

// The C++ writes 3.14159265358979f, which rounds to the same f32.
const PI: f32 = std::f32::consts::PI;
const GQC: f32 = 0.7;
const GPC: f32 = 0.4;
const GPT: f32 = 0.95;
const GW: f32 = 0.082;
const GQF: f32 = 0.5;
// Gaussian constants (a1, b1, a2, b2) per channel Y, Cx, Cz.
const A1: [f32; 3] = [1.0, 1.0, 34.1];
const B1: [f32; 3] = [0.0047, 0.0053, 0.04];
const A2: [f32; 3] = [0.0, 0.0, 13.5];
const B2: [f32; 3] = [1.0e-5, 1.0e-5, 0.025];
const ILLUMINANT: [f32; 3] = [0.950_428_545, 1.0, 1.088_900_371];
const INV_ILLUMINANT: [f32; 3] = [1.052_156_925, 1.0, 0.918_357_670];

/// `powf` as the C++ calls it. The exponent goes through `black_box` so that LLVM cannot
/// rewrite e.g. `pow(x, 0.5)` into `sqrt(x)`, which rounds differently from libm's `powf` in
/// rare cases (GCC keeps the call), and the map stays bit-identical to the C++ one.
#[inline(always)]
fn powf(x: f32, y: f32) -> f32 {
    x.powf(std::hint::black_box(y))
}

#[inline(always)]
fn gaussian_ab(x2: f32, a: f32, b: f32) -> f32 {
    let pi_sq = PI * PI;
    a * (PI / b).sqrt() * (-pi_sq * x2 / b).exp()
}

#[inline(always)]
fn gaussian_sqrt(x2: f32, a: f32, b: f32) -> f32 {
    let pi_sq = PI * PI;
    (a * (PI / b).sqrt()).sqrt() * (-pi_sq * x2 / b).exp()
}

/// Radius of the CSF (spatial) filters: ceil(3·sqrt(b_max / (2π²))·ppd).
pub fn spatial_filter_radius(ppd: f32) -> usize {
    let pi_sq = PI * PI;
    let max_scale = B1[0].max(B1[1]).max(B1[2].max(B2[0])).max(B2[1].max(B2[2]));
    (3.0f32 * (max_scale / (2.0 * pi_sq)).sqrt() * ppd).ceil() as usize
}

/// Radius of the edge/point filters: ceil(3σ), σ = 0.5·0.082·ppd.
pub fn feature_filter_radius(ppd: f32) -> usize {
    let std_dev = 0.5f32 * GW * ppd;
    (3.0f32 * std_dev).ceil() as usize
}

/// (Y and Cx weights, the two Cz weights) per tap.
fn spatial_filters(ppd: f32, radius: usize) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
    let delta_x = 1.0f32 / ppd;
    let width = 2 * radius + 1;
    let mut ycx = Vec::with_capacity(width);
    let mut cz = Vec::with_capacity(width);
    let (mut s_y, mut s_cx, mut s_cz1, mut s_cz2) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for x in 0..width {
        let ix = (x as i32 - radius as i32) as f32 * delta_x;
        let ix2 = ix * ix;
        let g_y = gaussian_ab(ix2, A1[0], B1[0]);
        let g_cx = gaussian_ab(ix2, A1[1], B1[1]);
        let g_cz1 = gaussian_sqrt(ix2, A1[2], B1[2]);
        let g_cz2 = gaussian_sqrt(ix2, A2[2], B2[2]);
        ycx.push([g_y, g_cx]);
        cz.push([g_cz1, g_cz2]);
        s_y += g_y;
        s_cx += g_cx;
        s_cz1 += g_cz1;
        s_cz2 += g_cz2;
    }
    let (n_y, n_cx) = (1.0f32 / s_y, 1.0f32 / s_cx);
    let n_cz = 1.0f32 / (s_cz1 * s_cz1 + s_cz2 * s_cz2).sqrt();
    for w in &mut ycx {
        *w = [w[0] * n_y, w[1] * n_cx];
    }
    for w in &mut cz {
        *w = [w[0] * n_cz, w[1] * n_cz];
    }
    (ycx, cz)
}

/// (Gaussian, 1st derivative, 2nd derivative) weights per tap.
fn feature_filter(ppd: f32) -> Vec<[f32; 3]> {
    let std_dev = 0.5f32 * GW * ppd;
    let radius = feature_filter_radius(ppd) as i32;
    let width = 2 * radius + 1;
    let (mut g_sum, mut dg_neg, mut dg_pos, mut ddg_neg, mut ddg_pos) =
        (0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32);
    let mut f = Vec::with_capacity(width as usize);
    for x in 0..width {
        let xx = (x - radius) as f32;
        let g = (-(xx * xx) / (2.0f32 * std_dev * std_dev)).exp();
        g_sum += g;
        let dg = -xx * g;
        if dg > 0.0 {
            dg_pos += dg;
        } else {
            dg_neg -= dg;
        }
        let ddg = (xx * xx / (std_dev * std_dev) - 1.0f32) * g;
        if ddg > 0.0 {
            ddg_pos += ddg;
        } else {
            ddg_neg -= ddg;
        }
        f.push([g, dg, ddg]);
    }
    for p in &mut f {
        *p = [
            p[0] / g_sum,
            p[1] / if p[1] > 0.0 { dg_pos } else { dg_neg },
            p[2] / if p[2] > 0.0 { ddg_pos } else { ddg_neg },
        ];
    }
    f
}

#[inline(always)]
fn srgb_to_linear(s: f32) -> f32 {
    if s <= 0.04045 {
        s / 12.92
    } else {
        powf((s + 0.055) / 1.055, 2.4)
    }
}

/// Linear value of each 8-bit sRGB code, computed as the C++ does (code/255, then decode).
fn decode_lut() -> &'static [f32; 256] {
    static LUT: OnceLock<[f32; 256]> = OnceLock::new();
    LUT.get_or_init(|| std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0)))
}

#[inline(always)]
fn linear_rgb_to_xyz(c: [f32; 3]) -> [f32; 3] {
    let a11 = 10135552.0f32 / 24577794.0;
    let a12 = 8788810.0f32 / 24577794.0;
    let a13 = 4435075.0f32 / 24577794.0;
    let a21 = 2613072.0f32 / 12288897.0;
    let a22 = 8788810.0f32 / 12288897.0;
    let a23 = 887015.0f32 / 12288897.0;
    let a31 = 1425312.0f32 / 73733382.0;
    let a32 = 8788810.0f32 / 73733382.0;
    let a33 = 70074185.0f32 / 73733382.0;
    [
        a11 * c[0] + a12 * c[1] + a13 * c[2],
        a21 * c[0] + a22 * c[1] + a23 * c[2],
        a31 * c[0] + a32 * c[1] + a33 * c[2],
    ]
}

#[inline(always)]
fn xyz_to_linear_rgb(c: [f32; 3]) -> [f32; 3] {
    [
        3.241_003_275f32 * c[0] + -1.537_398_934f32 * c[1] + -0.498_615_861f32 * c[2],
        -0.969_224_334f32 * c[0] + 1.875_930_071f32 * c[1] + 0.041_554_224f32 * c[2],
        0.055_639_423f32 * c[0] + -0.204_011_202f32 * c[1] + 1.057_148_933f32 * c[2],
    ]
}

#[inline(always)]
fn xyz_to_ycxcz(c: [f32; 3]) -> [f32; 3] {
    let (x, y, z) = (
        c[0] * INV_ILLUMINANT[0],
        c[1] * INV_ILLUMINANT[1],
        c[2] * INV_ILLUMINANT[2],
    );
    [116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)]
}

#[inline(always)]
fn ycxcz_to_xyz(c: [f32; 3]) -> [f32; 3] {
    let y = (c[0] + 16.0) / 116.0;
    let cx = c[1] / 500.0;
    let cz = c[2] / 200.0;
    [
        (y + cx) * ILLUMINANT[0],
        y * ILLUMINANT[1],
        (y - cz) * ILLUMINANT[2],
    ]
}

#[inline(always)]
fn xyz_to_cielab(c: [f32; 3]) -> [f32; 3] {
    let delta = 6.0f32 / 29.0;
    let delta_sq = delta * delta;
    let delta_cube = delta * delta_sq;
    let factor = 1.0f32 / (3.0 * delta_sq);
    let term = 4.0f32 / 29.0;
    let f = |v: f32| {
        if v > delta_cube {
            powf(v, 1.0f32 / 3.0)
        } else {
            factor * v + term
        }
    };
    let x = f(c[0] * INV_ILLUMINANT[0]);
    let y = f(c[1] * INV_ILLUMINANT[1]);
    let z = f(c[2] * INV_ILLUMINANT[2]);
    [116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)]
}

/// C++ `Min(Max(v, 0), 1)`.
#[inline(always)]
fn clamp01(v: f32) -> f32 {
    let a = if v > 0.0 { v } else { 0.0 };
    if a > 1.0 {
        1.0
    } else {
        a
    }
}

/// Lab with the Hunt adjustment: (L, 0.01·L·a, 0.01·L·b).
#[inline(always)]
fn hunt_lab(lab: [f32; 3]) -> [f32; 3] {
    [lab[0], 0.01f32 * lab[0] * lab[1], 0.01f32 * lab[0] * lab[2]]
}

#[inline(always)]
fn hyab(r: [f32; 3], t: [f32; 3]) -> f32 {
    (r[0] - t[0]).abs() + ((r[1] - t[1]) * (r[1] - t[1]) + (r[2] - t[2]) * (r[2] - t[2])).sqrt()
}

fn max_distance() -> f32 {
    let green = hunt_lab(xyz_to_cielab(linear_rgb_to_xyz([0.0, 1.0, 0.0])));
    let blue = hunt_lab(xyz_to_cielab(linear_rgb_to_xyz([0.0, 0.0, 1.0])));
    powf(hyab(green, blue), GQC)
}

/// Filtered YCxCz (after the CSF) → Hunt-adjusted Lab.
#[inline(always)]
fn filtered_to_hunt_lab(ycxcz: [f32; 3]) -> [f32; 3] {
    let rgb = xyz_to_linear_rgb(ycxcz_to_xyz(ycxcz));
    let rgb = [clamp01(rgb[0]), clamp01(rgb[1]), clamp01(rgb[2])];
    hunt_lab(xyz_to_cielab(linear_rgb_to_xyz(rgb)))
}

// Planes of one row of the x-pass output, per image: 4 colour + 3 feature.
const C_Y: usize = 0;
const C_CX: usize = 1;
const C_CZ1: usize = 2;
const C_CZ2: usize = 3;
const F_DX: usize = 4;
const F_DDX: usize = 5;
const F_G: usize = 6;
const PLANES: usize = 7;

struct Filters {
    ycx: Vec<[f32; 2]>,
    cz: Vec<[f32; 2]>,
    feat: Vec<[f32; 3]>,
    /// The same weights split per component, for the vertical passes.
    w_y: Vec<f32>,
    w_cx: Vec<f32>,
    w_cz1: Vec<f32>,
    w_cz2: Vec<f32>,
    w_g: Vec<f32>,
    w_dg: Vec<f32>,
    w_ddg: Vec<f32>,
    rs: usize,
    rf: usize,
    pad: usize,
    cmax: f32,
    pccmax: f32,
}

/// Pixels per block of a row: the per-block accumulators stay in L1.
const CHUNK: usize = 128;

/// Lanes kept in registers while a block of pixels runs over all taps.
const LANES: usize = 64;

/// acc[i] = Σ_k w(k) · src[off + k + i] for i < acc.len(), taps in ascending order from 0
/// (the C++ summation order), the running sums held in registers across the taps.
#[inline(always)]
fn convolve_chunk<const N: usize>(
    src: &[f32],
    off: usize,
    taps: &[[f32; N]],
    comp: usize,
    acc: &mut [f32],
) {
    let n = acc.len();
    let mut i = 0;
    while i + LANES <= n {
        let mut a = [0f32; LANES];
        for (k, tap) in taps.iter().enumerate() {
            let wk = tap[comp];
            let s: &[f32; LANES] = src[off + k + i..off + k + i + LANES].try_into().unwrap();
            for l in 0..LANES {
                a[l] += wk * s[l];
            }
        }
        acc[i..i + LANES].copy_from_slice(&a);
        i += LANES;
    }
    for (j, o) in acc.iter_mut().enumerate().skip(i) {
        let mut a = 0f32;
        for (k, tap) in taps.iter().enumerate() {
            a += tap[comp] * src[off + k + j];
        }
        *o = a;
    }
}

/// out[i] = Σ_k w_k · rows[k][i] (taps ascending from 0), `rows[k]` the row of tap k already
/// offset to the block; sums in registers across the taps.
#[inline(always)]
fn vertical_chunk(
    inter: &[f32],
    rows: &[usize],
    weights: &[f32],
    n: usize,
    out: &mut [f32; CHUNK],
) {
    let mut i = 0;
    while i + LANES <= n {
        let mut a = [0f32; LANES];
        for (&r, &wk) in rows.iter().zip(weights) {
            let s: &[f32; LANES] = inter[r + i..r + i + LANES].try_into().unwrap();
            for l in 0..LANES {
                a[l] += wk * s[l];
            }
        }
        out[i..i + LANES].copy_from_slice(&a);
        i += LANES;
    }
    for j in i..n {
        let mut a = 0f32;
        for (&r, &wk) in rows.iter().zip(weights) {
            a += wk * inter[r + j];
        }
        out[j] = a;
    }
}

/// Stage 1 for one row of one image: decode, YCxCz, and the horizontal passes.
/// `out` is PLANES·w floats; `scratch` holds 4 padded rows.
#[inline(always)]
fn x_pass_row(rgb8: &[u8], f: &Filters, out: &mut [f32], scratch: &mut Vec<f32>) {
    let w = rgb8.len() / 3;
    let pw = w + 2 * f.pad;
    scratch.clear();
    scratch.resize(4 * pw, 0.0);
    let (py, rest) = scratch.split_at_mut(pw);
    let (pcx, rest) = rest.split_at_mut(pw);
    let (pcz, pyn) = rest.split_at_mut(pw);
    let lut = decode_lut();
    let one_over_116 = 1.0f32 / 116.0;
    let sixteen_over_116 = 16.0f32 / 116.0;
    for (x, px) in rgb8.chunks_exact(3).enumerate() {
        let lin = [
            lut[px[0] as usize],
            lut[px[1] as usize],
            lut[px[2] as usize],
        ];
        let c = xyz_to_ycxcz(linear_rgb_to_xyz(lin));
        let i = x + f.pad;
        py[i] = c[0];
        pcx[i] = c[1];
        pcz[i] = c[2];
        pyn[i] = c[0] * one_over_116 + sixteen_over_116;
    }
    // clamp-to-edge padding
    for p in [&mut *py, &mut *pcx, &mut *pcz, &mut *pyn] {
        let (first, last) = (p[f.pad], p[f.pad + w - 1]);
        p[..f.pad].fill(first);
        p[f.pad + w..].fill(last);
    }
    let os = f.pad - f.rs;
    let of = f.pad - f.rf;
    let mut x0 = 0;
    while x0 < w {
        let n = CHUNK.min(w - x0);
        let mut acc = [[0f32; CHUNK]; PLANES];
        convolve_chunk(py, os + x0, &f.ycx, 0, &mut acc[C_Y][..n]);
        convolve_chunk(pcx, os + x0, &f.ycx, 1, &mut acc[C_CX][..n]);
        convolve_chunk(pcz, os + x0, &f.cz, 0, &mut acc[C_CZ1][..n]);
        convolve_chunk(pcz, os + x0, &f.cz, 1, &mut acc[C_CZ2][..n]);
        convolve_chunk(pyn, of + x0, &f.feat, 1, &mut acc[F_DX][..n]);
        convolve_chunk(pyn, of + x0, &f.feat, 2, &mut acc[F_DDX][..n]);
        convolve_chunk(pyn, of + x0, &f.feat, 0, &mut acc[F_G][..n]);
        for (p, a) in acc.iter().enumerate() {
            out[p * w + x0..p * w + x0 + n].copy_from_slice(&a[..n]);
        }
        x0 += n;
    }
}

/// The LDR-FLIP error map of two 8-bit sRGB images (packed RGB, row-major, `3·w·h` bytes each)
/// at `ppd` pixels per degree; values in [0, 1], row-major. Symmetric in its two images.
pub fn flip_map_srgb8(w: usize, h: usize, reference: &[u8], test: &[u8], ppd: f32) -> Vec<f32> {
    assert_eq!(reference.len(), 3 * w * h, "reference buffer size");
    assert_eq!(test.len(), 3 * w * h, "test buffer size");
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let rs = spatial_filter_radius(ppd);
    let rf = feature_filter_radius(ppd);
    let (ycx, cz) = spatial_filters(ppd, rs);
    let feat = feature_filter(ppd);
    assert!(
        ycx.len() <= MAX_TAPS && feat.len() <= MAX_TAPS,
        "FLIP filters wider than {MAX_TAPS} taps"
    );
    let cmax = max_distance();
    let f = Filters {
        w_y: ycx.iter().map(|t| t[0]).collect(),
        w_cx: ycx.iter().map(|t| t[1]).collect(),
        w_cz1: cz.iter().map(|t| t[0]).collect(),
        w_cz2: cz.iter().map(|t| t[1]).collect(),
        w_g: feat.iter().map(|t| t[0]).collect(),
        w_dg: feat.iter().map(|t| t[1]).collect(),
        w_ddg: feat.iter().map(|t| t[2]).collect(),
        ycx,
        cz,
        feat,
        rs,
        rf,
        pad: rs.max(rf),
        cmax,
        pccmax: GPC * cmax,
    };
    let halo = f.pad;
    let mut out = vec![0f32; w * h];
    // Bands of output rows bound the intermediate memory; each band recomputes `halo` rows of
    // horizontal passes on either side, so results do not depend on the band size.
    let band = 256usize.max(4 * halo);
    let row_floats = 2 * PLANES * w; // reference planes then test planes
    let mut inter: Vec<f32> = Vec::new();
    for (bi, out_band) in out.chunks_mut(band * w).enumerate() {
        let y0 = bi * band;
        let y1 = y0 + out_band.len() / w;
        let p0 = y0.saturating_sub(halo);
        let p1 = (y1 + halo).min(h);
        inter.resize((p1 - p0) * row_floats, 0.0);
        inter.par_chunks_mut(row_floats).enumerate().for_each_init(
            Vec::new,
            |scratch, (i, row)| {
                let y = p0 + i;
                let bytes = 3 * w * y..3 * w * (y + 1);
                let (r_out, t_out) = row.split_at_mut(PLANES * w);
                simd::x_pass_row(&reference[bytes.clone()], &f, r_out, scratch);
                simd::x_pass_row(&test[bytes], &f, t_out, scratch);
            },
        );
        // Vertical passes in tiles of CHUNK columns × ROWS_PER_TILE rows: walking down a tile
        // keeps the sliding window of x-pass rows in cache.
        let inter = &inter;
        let blocks = w.div_ceil(CHUNK);
        let groups = (y1 - y0).div_ceil(ROWS_PER_TILE);
        let tiles: Vec<(usize, usize, Vec<f32>)> = (0..groups * blocks)
            .into_par_iter()
            .map(|t| {
                let (g, b) = (t / blocks, t % blocks);
                let x0 = b * CHUNK;
                let n = CHUNK.min(w - x0);
                let ya = y0 + g * ROWS_PER_TILE;
                let yb = (ya + ROWS_PER_TILE).min(y1);
                let mut buf = vec![0f32; (yb - ya) * n];
                for (y, o) in (ya..yb).zip(buf.chunks_exact_mut(n)) {
                    simd::y_pass_and_error(inter, p0, y, x0, n, w, h, &f, o);
                }
                (ya - y0, x0, buf)
            })
            .collect();
        for (r0, x0, buf) in tiles {
            let n = CHUNK.min(w - x0);
            for (i, src) in buf.chunks_exact(n).enumerate() {
                let o = (r0 + i) * w + x0;
                out_band[o..o + n].copy_from_slice(src);
            }
        }
    }
    out
}

const MAX_TAPS: usize = 64;
const ROWS_PER_TILE: usize = 32;

/// Stage 2 for output row `y`, columns `x0..x0+n`: vertical passes over the band's x-pass rows
/// (which start at image row `p0`), then the colour difference, feature difference and final
/// error, written to `out[..n]`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn y_pass_and_error(
    inter: &[f32],
    p0: usize,
    y: usize,
    x0: usize,
    n: usize,
    w: usize,
    h: usize,
    f: &Filters,
    out: &mut [f32],
) {
    let row_floats = 2 * PLANES * w;
    let clampy = |k: usize, r: usize| -> usize {
        (y as isize + k as isize - r as isize).clamp(0, h as isize - 1) as usize
    };
    // per image (0 ref, 1 test) 8 accumulators:
    // 0 Y, 1 Cx, 2 Cz1, 3 Cz2 (colour); 4 dx, 5 ddx, 6 dy, 7 ddy (features)
    let mut acc = [[0f32; CHUNK]; 16];
    let mut rows = [0usize; MAX_TAPS];
    for img in 0..2 {
        let ib = img * PLANES * w + x0;
        let a = img * 8;
        for (p, ws) in [
            (C_Y, &f.w_y),
            (C_CX, &f.w_cx),
            (C_CZ1, &f.w_cz1),
            (C_CZ2, &f.w_cz2),
        ] {
            for (k, r) in rows[..ws.len()].iter_mut().enumerate() {
                *r = (clampy(k, f.rs) - p0) * row_floats + ib + p * w;
            }
            vertical_chunk(inter, &rows[..ws.len()], ws, n, &mut acc[a + p]);
        }
        // dx, ddx: x-derivative rows smoothed by the Gaussian in y;
        // dy, ddy: the x-Gaussian row with the 1st/2nd y-derivative.
        for (dst, p, ws) in [
            (4, F_DX, &f.w_g),
            (5, F_DDX, &f.w_g),
            (6, F_G, &f.w_dg),
            (7, F_G, &f.w_ddg),
        ] {
            for (k, r) in rows[..ws.len()].iter_mut().enumerate() {
                *r = (clampy(k, f.rf) - p0) * row_floats + ib + p * w;
            }
            vertical_chunk(inter, &rows[..ws.len()], ws, n, &mut acc[a + dst]);
        }
    }
    let norm = 1.0f32 / 2.0f32.sqrt();
    let (cmax, pccmax) = (f.cmax, f.pccmax);
    for (i, o) in out[..n].iter_mut().enumerate() {
        let g = |j: usize| acc[j][i];
        let lab_r = filtered_to_hunt_lab([g(0), g(1), g(2) + g(3)]);
        let lab_t = filtered_to_hunt_lab([g(8), g(9), g(10) + g(11)]);
        let mut cd = powf(hyab(lab_r, lab_t), GQC);
        if cd < pccmax {
            cd *= GPT / pccmax;
        } else {
            cd = GPT + ((cd - pccmax) / (cmax - pccmax)) * (1.0 - GPT);
        }
        let edge_r = (g(4) * g(4) + g(6) * g(6)).sqrt();
        let edge_t = (g(12) * g(12) + g(14) * g(14)).sqrt();
        let point_r = (g(5) * g(5) + g(7) * g(7)).sqrt();
        let point_t = (g(13) * g(13) + g(15) * g(15)).sqrt();
        let de = (edge_r - edge_t).abs();
        let dp = (point_r - point_t).abs();
        let feature = powf(norm * if de > dp { de } else { dp }, GQF);
        *o = powf(cd, 1.0 - feature);
    }
}

/// The two stages compiled twice, for plain x86-64 (SSE2) and with AVX (8-wide vectors), chosen
/// at run time. Only vector width differs: no FMA, no reassociation, so the results are the same
/// bits either way.
mod simd {
    use super::Filters;

    pub(super) fn x_pass_row(rgb8: &[u8], f: &Filters, out: &mut [f32], scratch: &mut Vec<f32>) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX (checked just above).
            return unsafe { x_pass_row_avx(rgb8, f, out, scratch) };
        }
        super::x_pass_row(rgb8, f, out, scratch)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn x_pass_row_avx(rgb8: &[u8], f: &Filters, out: &mut [f32], scratch: &mut Vec<f32>) {
        super::x_pass_row(rgb8, f, out, scratch)
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn y_pass_and_error(
        inter: &[f32],
        p0: usize,
        y: usize,
        x0: usize,
        n: usize,
        w: usize,
        h: usize,
        f: &Filters,
        out: &mut [f32],
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX (checked just above).
            return unsafe { y_pass_and_error_avx(inter, p0, y, x0, n, w, h, f, out) };
        }
        super::y_pass_and_error(inter, p0, y, x0, n, w, h, f, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn y_pass_and_error_avx(
        inter: &[f32],
        p0: usize,
        y: usize,
        x0: usize,
        n: usize,
        w: usize,
        h: usize,
        f: &Filters,
        out: &mut [f32],
    ) {
        super::y_pass_and_error(inter, p0, y, x0, n, w, h, f, out)
    }
}
