// triangle: the watertight ray/triangle test (Woop, Benthin, Wald 2013) with the top-left
// tie-break on exactly-zero edge functions; a line-by-line port of accel/src/triangle.rs
// (see its documentation for the rules). Plain * and - only, and every product that feeds
// a sum goes through mul_rn: a GPU driver may contract a*b - c into one FMA (the CPU never
// does), which would break the exact negation between neighbouring triangles' edge functions.
// #import scene
// #import frame

// a * b rounded on its own: times the uniform 1.0 (scene.one) that the compiler cannot fold,
// so a following add can at most fuse as fma(a*b, 1, c) = round(round(a*b) + c).
fn mul_rn(a: f32, b: f32) -> f32 {
    return (a * b) * scene.one;
}

struct RayPre {
    kx: u32,
    ky: u32,
    kz: u32,
    sx: f32,
    sy: f32,
    sz: f32,
    ox: f32,
    oy: f32,
    oz: f32,
    valid: bool,
}

fn ray_precomp(o: vec3<f32>, d: vec3<f32>) -> RayPre {
    let ad = abs(d);
    var kz = 2u;
    if ad.x >= ad.y && ad.x >= ad.z {
        kz = 0u;
    } else if ad.y >= ad.z {
        kz = 1u;
    }
    var kx = select(kz + 1u, 0u, kz == 2u);
    var ky = select(kx + 1u, 0u, kx == 2u);
    if d[kz] < 0.0 {
        let t = kx;
        kx = ky;
        ky = t;
    }
    let dz = d[kz];
    var r: RayPre;
    r.kx = kx;
    r.ky = ky;
    r.kz = kz;
    // Sx = dx * Sz, Sy = dy * Sz (any per-ray shear works if every triangle uses the same).
    let rz = rcp_rn(dz);
    r.sx = d[kx] * rz;
    r.sy = d[ky] * rz;
    r.sz = rz;
    r.ox = o[kx];
    r.oy = o[ky];
    r.oz = o[kz];
    r.valid = dz != 0.0 && is_finite3(d);
    return r;
}

struct TriHit {
    hit: bool,
    t: f32,
    u: f32,
    v: f32,
}

fn top_left(dx: f32, dy: f32) -> bool {
    return dy > 0.0 || (dy == 0.0 && dx < 0.0);
}

fn edge_ok(ccw: bool, e: f32, fx: f32, fy: f32, tx: f32, ty: f32) -> bool {
    if e != 0.0 {
        return true;
    }
    if ccw {
        return top_left(tx - fx, ty - fy);
    }
    return top_left(fx - tx, fy - ty);
}

// max / min without NaN handling (accel's fmax / fmin: a > b ? a : b, a < b ? a : b).
fn fmax_nn(a: f32, b: f32) -> f32 {
    return select(b, a, a > b);
}

fn fmin_nn(a: f32, b: f32) -> f32 {
    return select(b, a, a < b);
}

fn is_nan_bits(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7fffffffu) > 0x7f800000u;
}

fn amax3(r: vec3<f32>) -> f32 {
    return fmax_nn(fmax_nn(abs(r.x), abs(r.y)), abs(r.z));
}

struct NoisyT {
    hit: bool,
    t: f32,
}

// accel's noisy_hit_t: the t where the ray (sx*z, sy*z, z), t = z*sz, crosses the triangle's
// plane (the given t if not finite), clamped to where the ray is inside the triangle's box
// dilated by 8 eps * max|v - o|; no hit if it never is. Same operations, same order.
fn noisy_hit_t(p: RayPre, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, t_in: f32) -> NoisyT {
    var none: NoisyT;
    none.hit = false;
    if is_nan_bits(t_in) {
        return none;
    }
    let ra = vec3<f32>(a[p.kx] - p.ox, a[p.ky] - p.oy, a[p.kz] - p.oz);
    let rb = vec3<f32>(b[p.kx] - p.ox, b[p.ky] - p.oy, b[p.kz] - p.oz);
    let rc = vec3<f32>(c[p.kx] - p.ox, c[p.ky] - p.oy, c[p.kz] - p.oz);
    let e1 = rb - ra;
    let e2 = rc - ra;
    let n = vec3<f32>(
        mul_rn(e1.y, e2.z) - mul_rn(e1.z, e2.y),
        mul_rn(e1.z, e2.x) - mul_rn(e1.x, e2.z),
        mul_rn(e1.x, e2.y) - mul_rn(e1.y, e2.x),
    );
    let num = (mul_rn(n.x, ra.x) + mul_rn(n.y, ra.y)) + mul_rn(n.z, ra.z);
    let den = (mul_rn(n.x, p.sx) + mul_rn(n.y, p.sy)) + n.z;
    let t_plane = mul_rn(div_rn(num, den), p.sz);
    var t = t_in;
    if is_finite(t_plane) {
        t = t_plane;
    }
    let m_rel = fmax_nn(fmax_nn(amax3(ra), amax3(rb)), amax3(rc));
    let dil = (8.0 * F32_EPSILON) * m_rel;
    var lo = fmin_nn(fmin_nn(ra.z, rb.z), rc.z) - dil;
    var hi = fmax_nn(fmax_nn(ra.z, rb.z), rc.z) + dil;
    for (var k = 0u; k < 2u; k++) {
        let s = select(p.sy, p.sx, k == 0u);
        let rlo = fmin_nn(fmin_nn(ra[k], rb[k]), rc[k]) - dil;
        let rhi = fmax_nn(fmax_nn(ra[k], rb[k]), rc[k]) + dil;
        if s > 0.0 {
            lo = fmax_nn(lo, div_rn(rlo, s));
            hi = fmin_nn(hi, div_rn(rhi, s));
        } else if s < 0.0 {
            lo = fmax_nn(lo, div_rn(rhi, s));
            hi = fmin_nn(hi, div_rn(rlo, s));
        } else if !(rlo <= 0.0 && 0.0 <= rhi) {
            return none;
        }
    }
    if !(lo <= hi) {
        return none;
    }
    var tlo = mul_rn(hi, p.sz);
    var thi = mul_rn(lo, p.sz);
    if p.sz > 0.0 {
        tlo = mul_rn(lo, p.sz);
        thi = mul_rn(hi, p.sz);
    }
    return NoisyT(true, fmin_nn(fmax_nn(t, tlo), thi));
}

// accel's degenerate_in_3d: |(B-A) x (C-A)|_1 <= 8u * (sum of its six |products|); the
// same operations in the same order (mul_rn keeps the products from fusing into the - ).
fn degenerate_in_3d(a: vec3<f32>, b: vec3<f32>, c: vec3<f32>) -> bool {
    let e1 = b - a;
    let e2 = c - a;
    let px = mul_rn(e1.y, e2.z);
    let px2 = mul_rn(e1.z, e2.y);
    let py = mul_rn(e1.z, e2.x);
    let py2 = mul_rn(e1.x, e2.z);
    let pz = mul_rn(e1.x, e2.y);
    let pz2 = mul_rn(e1.y, e2.x);
    let n = (abs(px - px2) + abs(py - py2)) + abs(pz - pz2);
    let prods = ((abs(px) + abs(px2)) + (abs(py) + abs(py2))) + (abs(pz) + abs(pz2));
    return n <= (4.0 * F32_EPSILON) * prods;
}

fn intersect_triangle(p: RayPre, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, tmin: f32, tmax: f32) -> TriHit {
    var miss: TriHit;
    miss.hit = false;
    let az = a[p.kz] - p.oz;
    let bz = b[p.kz] - p.oz;
    let cz = c[p.kz] - p.oz;
    let ax = (a[p.kx] - p.ox) - mul_rn(p.sx, az);
    let ay = (a[p.ky] - p.oy) - mul_rn(p.sy, az);
    let bx = (b[p.kx] - p.ox) - mul_rn(p.sx, bz);
    let by = (b[p.ky] - p.oy) - mul_rn(p.sy, bz);
    let cx = (c[p.kx] - p.ox) - mul_rn(p.sx, cz);
    let cy = (c[p.ky] - p.oy) - mul_rn(p.sy, cz);

    let p_cb = mul_rn(cx, by);
    let p_cb2 = mul_rn(cy, bx);
    let p_ac = mul_rn(ax, cy);
    let p_ac2 = mul_rn(ay, cx);
    let p_ba = mul_rn(bx, ay);
    let p_ba2 = mul_rn(by, ax);
    let u = p_cb - p_cb2;
    let v = p_ac - p_ac2;
    let w = p_ba - p_ba2;

    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return miss;
    }
    let det = u + v + w;
    if det == 0.0 {
        return miss;
    }
    let sz = p.sz;
    let t_scaled = mul_rn(u, sz * az) + mul_rn(v, sz * bz) + mul_rn(w, sz * cz);
    var t = div_rn(t_scaled, det);
    // A projection at rounding-noise level (accel/src/triangle.rs, "Edge-on crossings"):
    // t is where the ray crosses the plane, clamped to the triangle's dilated box.
    let zmax = fmax_nn(fmax_nn(abs(az), abs(bz)), abs(cz));
    let sum = ((abs(ax) + abs(ay)) + (abs(bx) + abs(by))) + (abs(cx) + abs(cy));
    let prods = ((abs(p_cb) + abs(p_cb2)) + (abs(p_ac) + abs(p_ac2))) + (abs(p_ba) + abs(p_ba2));
    let unit_roundoff = F32_EPSILON * 0.5;
    if abs(det) <= unit_roundoff * (mul_rn(8.0 * (zmax + sum), sum) + mul_rn(4.0, prods)) {
        let nt = noisy_hit_t(p, a, b, c, t);
        if !nt.hit {
            return miss;
        }
        t = nt.t;
    }
    if !(t >= tmin && t <= tmax && t <= F32_MAX) {
        return miss;
    }
    // Degeneracy guard: only triangles degenerate in 3D at float precision are dropped.
    if degenerate_in_3d(a, b, c) {
        return miss;
    }
    if u == 0.0 || v == 0.0 || w == 0.0 {
        let ccw = det < 0.0;
        let ok = edge_ok(ccw, u, bx, by, cx, cy) && edge_ok(ccw, v, cx, cy, ax, ay) && edge_ok(ccw, w, ax, ay, bx, by);
        if !ok {
            return miss;
        }
    }
    return TriHit(true, t, div_rn(v, det), div_rn(w, det));
}
