// pose: an instance's pose over the shutter, the formulas of
// accel/src/two_level/motion.rs (glam's): p' = translate + rotate * (scale * p); translation
// and scale interpolate linearly, rotation by slerp on the shorter arc (linear and
// renormalised when the two rotations are nearly equal); a static instance is exactly its
// open pose. slerp's acos and sin are glam's own polynomials (DirectXMath's), not the
// device's: Vulkan allows sin an absolute error of 2^-11, which on lavapipe left the
// interpolated rotation off unit length by 1e-3, enough to move a hit point below its
// surface. What remains between CPU and GPU is rounding (and any fused multiply-adds).
// #import frame

struct Pose {
    translate: vec3<f32>,
    rotate: vec4<f32>,
    scale: vec3<f32>,
}

// glam's Quat * Vec3.
fn quat_rotate(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let b = q.xyz;
    let w = q.w;
    let b2 = dot(b, b);
    return v * (w * w - b2) + b * (dot(v, b) * 2.0) + cross(b, v) * (w * 2.0);
}

fn quat_conjugate(q: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(-q.xyz, q.w);
}

fn quat_slerp(a: vec4<f32>, b: vec4<f32>, s: f32) -> vec4<f32> {
    var end = b;
    var d = dot(a, b);
    if d < 0.0 {
        end = -end;
        d = -d;
    }
    if d > 1.0 - F32_EPSILON {
        let q = a * (1.0 - s) + end * s;
        return q / length(q);
    }
    let theta = glam_acos(d);
    return (end * glam_sin(theta * s) + a * glam_sin(theta * (1.0 - s))) / glam_sin(theta);
}

// glam's acos_approx_f32 (a 7-degree minimax polynomial times sqrt(1 - |x|)).
fn glam_acos(v: f32) -> f32 {
    let x = abs(v);
    let root = sqrt(max(1.0 - x, 0.0));
    var r = -0.0012624911 * x + 0.00667009;
    r = r * x - 0.017088126;
    r = r * x + 0.03089188;
    r = r * x - 0.050174303;
    r = r * x + 0.08897899;
    r = r * x - 0.2145988;
    r = r * x + 1.5707963;
    r *= root;
    return select(3.1415927 - r, r, v >= 0.0);
}

// glam's m128_sin (an 11-degree minimax polynomial) for |x| <= pi, which slerp's angles
// (in [0, pi/2]) always are, so its reduction modulo 2 pi is left out.
fn glam_sin(x_in: f32) -> f32 {
    let c = select(3.1415927, -3.1415927, x_in < 0.0);
    let x = select(c - x_in, x_in, abs(x_in) <= 1.5707964);
    let x2 = x * x;
    var r = -2.3889859e-8 * x2 + 2.7525562e-6;
    r = r * x2 - 0.00019840874;
    r = r * x2 + 0.008333331;
    r = r * x2 - 0.16666667;
    r = r * x2 + 1.0;
    return r * x;
}

fn pose_dir_to_local(p: Pose, d: vec3<f32>) -> vec3<f32> {
    return quat_rotate(quat_conjugate(p.rotate), d) / p.scale;
}

fn pose_point_to_local(p: Pose, x: vec3<f32>) -> vec3<f32> {
    return pose_dir_to_local(p, x - p.translate);
}

fn pose_to_world(p: Pose, x: vec3<f32>) -> vec3<f32> {
    return p.translate + quat_rotate(p.rotate, p.scale * x);
}

fn pose_normal_to_world(p: Pose, n: vec3<f32>) -> vec3<f32> {
    return normalize_or_zero3(quat_rotate(p.rotate, n / p.scale));
}

// The inverse of pose_normal_to_world up to length: a world normal at pose p, in local space.
fn pose_normal_to_local(p: Pose, n: vec3<f32>) -> vec3<f32> {
    return quat_rotate(quat_conjugate(p.rotate), n) * p.scale;
}

// Fraction of the shutter [open, close] at `time`, clamped (0 for an empty interval).
fn shutter_fraction(shutter: vec2<f32>, time: f32) -> f32 {
    if shutter.y > shutter.x {
        return clamp((time - shutter.x) / (shutter.y - shutter.x), 0.0, 1.0);
    }
    return 0.0;
}

fn pose_lerp(open: Pose, close: Pose, s: f32) -> Pose {
    return Pose(
        open.translate * (1.0 - s) + close.translate * s,
        quat_slerp(open.rotate, close.rotate, s),
        open.scale * (1.0 - s) + close.scale * s,
    );
}

// Where a flattened triangle (laid at the open pose) is at a path's time: `moved` false
// means exactly where the flattened tables put it.
struct PrimMotion {
    moved: bool,
    open: Pose,
    now: Pose,
}

fn motion_point(m: PrimMotion, x: vec3<f32>) -> vec3<f32> {
    return pose_to_world(m.now, pose_point_to_local(m.open, x));
}

fn motion_normal(m: PrimMotion, n: vec3<f32>) -> vec3<f32> {
    return pose_normal_to_world(m.now, pose_normal_to_local(m.open, n));
}
