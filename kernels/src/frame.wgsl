// frame: float helpers, orthonormal frames and warps (mirrors frame.rs; products and sums
// in glam's order so lavapipe reproduces the CPU bits where the driver does not contract).

const PI: f32 = 3.14159265358979323846;
const FRAC_1_PI: f32 = 0.318309886183790671537767526745028724;
const FRAC_PI_2: f32 = 1.57079632679489661923132169163975144;
const FRAC_PI_4: f32 = 0.785398163397448309615660845819875721;
const F32_EPSILON: f32 = 1.1920928955078125e-7;
const F32_MAX: f32 = 3.40282346638528859811704183484516925e38;

// #import float_caps

// 1 / b correctly rounded, as on the CPU. Where the driver's division is approximate and
// fma is fused, one Newton step with an exact residual corrects it (Markstein); zero,
// infinite and NaN operands keep the driver's result.
fn rcp_rn(b: f32) -> f32 {
    let y0 = 1.0 / b;
    if DIV_EXACT || !FMA_FUSED {
        return y0;
    }
    let e = fma(-b, y0, 1.0);
    let y1 = fma(e, y0, y0);
    return select(y0, y1, is_finite(y1));
}

// a / b correctly rounded, as on the CPU (same method: a quotient residual step with the
// correctly rounded reciprocal).
fn div_rn(a: f32, b: f32) -> f32 {
    let q0 = a / b;
    if DIV_EXACT || !FMA_FUSED {
        return q0;
    }
    let y = rcp_rn(b);
    let r = fma(-q0, b, a);
    let q1 = fma(r, y, q0);
    return select(q0, q1, is_finite(q1) && is_finite(y));
}

// +inf as a runtime value (a const-expression may not be infinite in WGSL).
fn f32_inf() -> f32 {
    var bits = 0x7f800000u;
    return bitcast<f32>(bits);
}

fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

fn is_finite3(v: vec3<f32>) -> bool {
    return is_finite(v.x) && is_finite(v.y) && is_finite(v.z);
}

fn is_finite4(v: vec4<f32>) -> bool {
    return is_finite3(v.xyz) && is_finite(v.w);
}

fn dot3(a: vec3<f32>, b: vec3<f32>) -> f32 {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

fn cross3(a: vec3<f32>, b: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(a.y * b.z - b.y * a.z, a.z * b.x - b.z * a.x, a.x * b.y - b.x * a.y);
}

fn length3(v: vec3<f32>) -> f32 {
    return sqrt(dot3(v, v));
}

fn normalize3(v: vec3<f32>) -> vec3<f32> {
    return v * (1.0 / length3(v));
}

// glam's normalize_or_zero: zero where 1/length is not finite and positive.
fn normalize_or_zero3(v: vec3<f32>) -> vec3<f32> {
    let r = 1.0 / length3(v);
    if is_finite(r) && r > 0.0 {
        return v * r;
    }
    return vec3<f32>(0.0);
}

// glam's max_element: x.max(y.max(z)).
fn max_element3(v: vec3<f32>) -> f32 {
    return max(v.x, max(v.y, v.z));
}

fn luminance(c: vec3<f32>) -> f32 {
    return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
}

// 1.0 with the sign bit of x (Rust's 1.0f32.copysign(x), -0.0 included).
fn copysign_one(x: f32) -> f32 {
    return bitcast<f32>((bitcast<u32>(x) & 0x80000000u) | 0x3f800000u);
}

struct Frame {
    t: vec3<f32>,
    b: vec3<f32>,
    n: vec3<f32>,
}

// Duff et al. 2017, branchless.
fn frame_new(n: vec3<f32>) -> Frame {
    let sign = copysign_one(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    let t = vec3<f32>(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
    let bb = vec3<f32>(b, sign + n.y * n.y * a, -n.y);
    return Frame(t, bb, n);
}

fn to_local(f: Frame, v: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(dot3(v, f.t), dot3(v, f.b), dot3(v, f.n));
}

fn to_world(f: Frame, v: vec3<f32>) -> vec3<f32> {
    return f.t * v.x + f.b * v.y + f.n * v.z;
}

// Shirley–Chiu concentric map of the unit square to the unit disk.
fn concentric_disk(u: vec2<f32>) -> vec2<f32> {
    let a = 2.0 * u.x - 1.0;
    let b = 2.0 * u.y - 1.0;
    if a == 0.0 && b == 0.0 {
        return vec2<f32>(0.0);
    }
    var r: f32;
    var phi: f32;
    if a * a > b * b {
        r = a;
        phi = FRAC_PI_4 * (b / a);
    } else {
        r = b;
        phi = FRAC_PI_2 - FRAC_PI_4 * (a / b);
    }
    return vec2<f32>(r * cos(phi), r * sin(phi));
}

// Cosine-weighted direction on the +z hemisphere (Malley's method).
fn cosine_hemisphere(u: vec2<f32>) -> vec3<f32> {
    let d = concentric_disk(u);
    let z = sqrt(max(1.0 - d.x * d.x - d.y * d.y, 0.0));
    return vec3<f32>(d.x, d.y, z);
}

// Uniform point on a triangle: barycentrics (b0, b1).
fn uniform_triangle(u: vec2<f32>) -> vec2<f32> {
    let su = sqrt(u.x);
    return vec2<f32>(1.0 - su, u.y * su);
}

// frame.rs's NO_NORMAL, pack_normal, unpack_normal, selection_normal: the octahedral
// normal of PATHS.prev_normal, 16 bits a coordinate in steps of 2^-15 (same codes as the
// CPU: the division by the L1 norm is correctly rounded, the rest exact).
const NO_NORMAL: u32 = 0u;
const NORMAL_STEPS: f32 = 32768.0;

fn sign_not_zero(x: f32) -> f32 {
    return select(-1.0, 1.0, x >= 0.0);
}

fn quantise_coordinate(v: f32) -> u32 {
    let q = clamp(floor(v * NORMAL_STEPS + 0.5), -(NORMAL_STEPS - 1.0), NORMAL_STEPS - 1.0);
    return u32(i32(q) + 32768);
}

fn pack_normal(n: vec3<f32>) -> u32 {
    let l1 = abs(n.x) + abs(n.y) + abs(n.z);
    if !(l1 > 0.0 && is_finite(l1)) {
        return NO_NORMAL;
    }
    var x = div_rn(n.x, l1);
    var y = div_rn(n.y, l1);
    if n.z < 0.0 {
        let ax = abs(x);
        let ay = abs(y);
        x = (1.0 - ay) * sign_not_zero(x);
        y = (1.0 - ax) * sign_not_zero(y);
    }
    return quantise_coordinate(x) | (quantise_coordinate(y) << 16u);
}

fn unpack_coordinate(c: u32) -> f32 {
    return f32(i32(c) - 32768) * (1.0 / NORMAL_STEPS);
}

fn unpack_normal(code: u32) -> vec3<f32> {
    if code == NO_NORMAL {
        return vec3<f32>(0.0);
    }
    var x = unpack_coordinate(code & 0xffffu);
    var y = unpack_coordinate(code >> 16u);
    let z = 1.0 - abs(x) - abs(y);
    if z < 0.0 {
        let ax = abs(x);
        let ay = abs(y);
        x = (1.0 - ay) * sign_not_zero(x);
        y = (1.0 - ax) * sign_not_zero(y);
    }
    let v = vec3<f32>(x, y, z);
    return v * rcp_rn(sqrt(dot3(v, v)));
}

fn selection_normal(n: vec3<f32>) -> vec3<f32> {
    return unpack_normal(pack_normal(n));
}
