// environment: the environment light (mirrors environment.rs). scene.env_kind says what it
// is (ENV_CONSTANT: scene.env_radiance everywhere, sampled uniformly; ENV_MAP: an
// equirectangular map scaled by scene.env_radiance, sampled by its 2D distribution), turned
// by scene.env_cos / env_sin about +y. A map's words follow the accel's in bvh_nodes from
// scene.env_base: per texel (row-major) its RGB and its row's inclusive CDF there, then the
// marginal CDF of the rows, four to a word. Compiled in only where the library sets
// ENVIRONMENT (a scene whose environment emits).
// #import scene
// #import frame

const ENV_CONSTANT: u32 = 1u;
const ENV_MAP: u32 = 2u;
const ENV_ONE_MINUS_EPSILON: f32 = 0.99999994;

struct EnvSample {
    ok: bool,
    wi: vec3<f32>,
    radiance: vec3<f32>,
    pdf: f32,
}

fn env_to_local(d: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(scene.env_cos * d.x - scene.env_sin * d.z, d.y, scene.env_sin * d.x + scene.env_cos * d.z);
}

fn env_to_world(l: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(scene.env_cos * l.x + scene.env_sin * l.z, l.y, -scene.env_sin * l.x + scene.env_cos * l.z);
}

fn env_texel_word(x: u32, y: u32) -> vec4<f32> {
    return bitcast<vec4<f32>>(bvh_nodes_get(scene.env_base + y * scene.env_width + x));
}

fn env_marginal_cdf(y: u32) -> f32 {
    let w = bvh_nodes_get(scene.env_base + scene.env_width * scene.env_height + y / 4u);
    return bitcast<f32>(w[y % 4u]);
}

// The cell of (u, v) in [0, 1)².
fn env_cell(uv: vec2<f32>) -> vec2<u32> {
    let x = min(u32(uv.x * f32(scene.env_width)), scene.env_width - 1u);
    let y = min(u32(uv.y * f32(scene.env_height)), scene.env_height - 1u);
    return vec2<u32>(x, y);
}

fn env_uv(l: vec3<f32>) -> vec2<f32> {
    var u = atan2(l.x, -l.z) * (0.5 * FRAC_1_PI);
    if u < 0.0 {
        u += 1.0;
    }
    let v = acos(clamp(l.y, -1.0, 1.0)) * FRAC_1_PI;
    return vec2<f32>(min(u, ENV_ONE_MINUS_EPSILON), min(v, ENV_ONE_MINUS_EPSILON));
}

fn env_marginal_pmf(y: u32) -> f32 {
    var lo = 0.0;
    if y > 0u {
        lo = env_marginal_cdf(y - 1u);
    }
    return env_marginal_cdf(y) - lo;
}

fn env_conditional_pmf(x: u32, y: u32) -> f32 {
    var lo = 0.0;
    if x > 0u {
        lo = env_texel_word(x - 1u, y).w;
    }
    return env_texel_word(x, y).w - lo;
}

// Distribution2D::pdf_cell.
fn env_pdf_cell(c: vec2<u32>) -> f32 {
    return env_marginal_pmf(c.y) * f32(scene.env_height) * env_conditional_pmf(c.x, c.y) * f32(scene.env_width);
}

// EnvLight::eval: the radiance arriving from direction d.
fn env_eval(d: vec3<f32>) -> vec3<f32> {
    if scene.env_kind != ENV_MAP {
        return scene.env_radiance;
    }
    let c = env_cell(env_uv(env_to_local(d)));
    return scene.env_radiance * env_texel_word(c.x, c.y).xyz;
}

// EnvLight::pdf: the solid-angle density of env_sample drawing d.
fn env_pdf(d: vec3<f32>) -> f32 {
    if scene.env_kind != ENV_MAP {
        return 1.0 / (4.0 * PI);
    }
    let l = env_to_local(d);
    let sin_theta = sqrt(max(1.0 - l.y * l.y, 0.0));
    if sin_theta == 0.0 {
        return 0.0;
    }
    return env_pdf_cell(env_cell(env_uv(l))) / (2.0 * PI * PI * sin_theta);
}

// Distribution1D::sample over a row's CDF (row < height) or the marginal (row = height):
// (cell, position in it).
fn env_cdf_at(row: u32, k: u32) -> f32 {
    if row == scene.env_height {
        return env_marginal_cdf(k);
    }
    return env_texel_word(k, row).w;
}

fn env_sample_1d(row: u32, n: u32, u: f32) -> vec2<f32> {
    var lo = 0u;
    var hi = n;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        if env_cdf_at(row, mid) <= u {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    let k = min(lo, n - 1u);
    var below = 0.0;
    if k > 0u {
        below = env_cdf_at(row, k - 1u);
    }
    let width = env_cdf_at(row, k) - below;
    var du = 0.5;
    if width > 0.0 {
        du = (u - below) / width;
    }
    return vec2<f32>(f32(k), clamp(du, 0.0, ENV_ONE_MINUS_EPSILON));
}

// EnvLight::sample.
fn env_sample(u: vec2<f32>) -> EnvSample {
    var out: EnvSample;
    out.ok = false;
    if scene.env_kind != ENV_MAP {
        let z = 1.0 - 2.0 * u.x;
        let r = sqrt(max(1.0 - z * z, 0.0));
        let phi = 2.0 * PI * u.y;
        out.ok = true;
        out.wi = vec3<f32>(r * cos(phi), z, r * sin(phi));
        out.radiance = scene.env_radiance;
        out.pdf = 1.0 / (4.0 * PI);
        return out;
    }
    let ys = env_sample_1d(scene.env_height, scene.env_height, u.x);
    let y = u32(ys.x);
    let xs = env_sample_1d(y, scene.env_width, u.y);
    let x = u32(xs.x);
    let uv = vec2<f32>((xs.x + xs.y) / f32(scene.env_width), (ys.x + ys.y) / f32(scene.env_height));
    let pdf_uv = env_pdf_cell(vec2<u32>(x, y));
    let theta = PI * uv.y;
    let phi = 2.0 * PI * uv.x;
    let sin_theta = sin(theta);
    if pdf_uv == 0.0 || sin_theta <= 0.0 {
        return out;
    }
    let l = vec3<f32>(sin_theta * sin(phi), cos(theta), -sin_theta * cos(phi));
    out.ok = true;
    out.wi = env_to_world(l);
    out.radiance = scene.env_radiance * env_texel_word(x, y).xyz;
    out.pdf = pdf_uv / (2.0 * PI * PI * sin_theta);
    return out;
}
