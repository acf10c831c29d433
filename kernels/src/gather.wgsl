// gather: the irradiance cache's gather pass on the GPU (mirrors gather.rs and
// gi/src/cache/gradients.rs). One module, three stage kernels, each behind its flag:
// GATHER_RAYGEN (sector rays of each record; work item = record, sample = sector),
// GATHER_HIT (distance to the first hit), GATHER_REDUCE (sectors -> irradiance, harmonic
// mean distance, rotation and translation gradients; one thread per record). Constants
// SECT_M, SECT_N: the sector layout; FIRST_FLAGS: the path flags of a gather ray.
// #import scene
// #import frame
// #import sampler
// #import offset

// Depth of a gather ray's first hit (gather.rs GATHER_FIRST_DEPTH).
const GATHER_FIRST_DEPTH: u32 = 1u;

// #if GATHER_RAYGEN
// SectorLayout::direction: cosine-distributed in sector s = j·N + k, tangent space.
fn sector_direction(s: u32, xi: vec2<f32>) -> vec3<f32> {
    let j = s / SECT_N;
    let k = s % SECT_N;
    let u = min(div_rn(f32(j) + xi.x, f32(SECT_M)), 1.0);
    let cos_t = sqrt(max(1.0 - u, 0.0));
    let sin_t = sqrt(u);
    let phi = div_rn(2.0 * PI * (f32(k) + xi.y), f32(SECT_N));
    return vec3<f32>(sin_t * cos(phi), sin_t * sin(phi), cos_t);
}

fn gather_raygen_kernel(i: u32) {
    let rec = work_item(i);
    let sector = work_sample(i);
    let id = gather_points_id(rec);
    let u = sampler_get4(pixel_seed(id), sector, SET_CAMERA);
    let local = sector_direction(sector, u.xy);
    let wi = normalize3(to_world(frame_new(gather_points_shading_normal(rec).xyz), local));
    let origin = offset_ray_origin_tri(
        gather_points_position(rec).xyz,
        gather_points_geo_normal(rec).xyz,
        gather_points_geo_normal(rec).w,
    );
    set_rays_origin_tmin(i, vec4<f32>(origin, 0.0));
    set_rays_dir_tmax(i, vec4<f32>(wi, f32_inf()));
    set_paths_throughput(i, vec4<f32>(1.0));
    set_paths_eta_scale(i, 1.0);
    set_paths_radiance(i, vec4<f32>(0.0));
    set_paths_pixel(i, id);
    set_paths_sample(i, sector);
    set_paths_depth(i, GATHER_FIRST_DEPTH);
    set_paths_flags(i, FIRST_FLAGS);
    set_paths_bsdf_pdf(i, 0.0);
    set_paths_time(i, 0.0);
    // The record is the vertex the gather ray leaves (gather.rs).
    set_paths_prev_normal(i, pack_normal(gather_points_shading_normal(rec).xyz));
    live_push(i);
    count_add(CNT_PATHS, 1u);
}
// #endif

// #if GATHER_HIT
fn gather_hit_kernel(i: u32) {
    let p = live_item(i);
    if paths_depth(p) == GATHER_FIRST_DEPTH {
        var d = hits_t(p);
        if hits_prim(p) == MISS_PRIM {
            d = f32_inf();
        }
        set_gather_hits_distance(p, d);
    }
}
// #endif

// #if GATHER_REDUCE
const SECT_COUNT: u32 = SECT_M * SECT_N;

fn sector_radiance(r: u32, j: u32, k: u32) -> vec3<f32> {
    let v = paths_radiance(r * SECT_COUNT + j * SECT_N + k);
    if !is_finite4(v) {
        return vec3<f32>(0.0);
    }
    return v.xyz;
}

fn sector_distance(r: u32, j: u32, k: u32) -> f32 {
    return gather_hits_distance(r * SECT_COUNT + j * SECT_N + k);
}

fn sin_minus(j: u32) -> f32 {
    return sqrt(div_rn(f32(j), f32(SECT_M)));
}

fn cos2_minus(j: u32) -> f32 {
    return 1.0 - div_rn(f32(j), f32(SECT_M));
}

// Mean of tanθ over stratum j (gradients.rs tan_mean).
fn tan_mean(j: u32) -> f32 {
    let m = f32(SECT_M);
    let u1 = clamp(div_rn(f32(j + 1u), m), 0.0, 1.0);
    let u0 = clamp(div_rn(f32(j), m), 0.0, 1.0);
    let g1 = asin(sqrt(u1)) - sqrt(u1) * sqrt(1.0 - u1);
    let g0 = asin(sqrt(u0)) - sqrt(u0) * sqrt(1.0 - u0);
    return (g1 - g0) * m;
}

fn inv_min(a: f32, b: f32) -> f32 {
    let d = min(a, b);
    if d > 0.0 && is_finite(d) {
        return 1.0 / d;
    }
    return 0.0;
}

// gradients.rs relative_error over the sectors' luminance: ½ Σ (y_k − y_{k+1})² over
// cyclic φ-neighbours of each θ stratum estimates the variance of the sector sum.
fn sector_relative_error(r: u32) -> f32 {
    let lum = vec3<f32>(0.2126, 0.7152, 0.0722);
    var sum = 0.0;
    var diff2 = 0.0;
    for (var j = 0u; j < SECT_M; j++) {
        for (var k = 0u; k < SECT_N; k++) {
            let a = dot3(sector_radiance(r, j, k), lum);
            let b = dot3(sector_radiance(r, j, (k + 1u) % SECT_N), lum);
            sum += a;
            diff2 += (a - b) * (a - b);
        }
    }
    if sum > 0.0 {
        return sqrt(0.5 * diff2) / sum;
    }
    return 0.0;
}

fn gather_reduce_kernel(r: u32) {
    if r >= work_len() / SECT_COUNT {
        return;
    }
    var sum = vec3<f32>(0.0);
    var inv_dist = 0.0;
    var bad = 0u;
    for (var s = 0u; s < SECT_COUNT; s++) {
        let v = paths_radiance(r * SECT_COUNT + s);
        if is_finite4(v) {
            sum += v.xyz;
        } else {
            bad += 1u;
        }
        let d = gather_hits_distance(r * SECT_COUNT + s);
        if d > 0.0 {
            inv_dist += 1.0 / d;
        }
    }
    count_add(CNT_BAD_SAMPLES_DROPPED, bad);
    let irradiance = sum * (PI / f32(SECT_COUNT));
    var harmonic = f32_inf();
    if inv_dist > 0.0 {
        harmonic = f32(SECT_COUNT) / inv_dist;
    }
    var rot = array<vec3<f32>, 3>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    var trans = array<vec3<f32>, 3>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    let dphi = 2.0 * PI / f32(SECT_N);
    for (var k = 0u; k < SECT_N; k++) {
        let phi_c = dphi * (f32(k) + 0.5);
        let phi_minus = dphi * f32(k);
        let u_k = vec3<f32>(cos(phi_c), sin(phi_c), 0.0);
        let v_k = vec3<f32>(-sin(phi_c), cos(phi_c), 0.0);
        let v_minus = vec3<f32>(-sin(phi_minus), cos(phi_minus), 0.0);
        let kp = (k + SECT_N - 1u) % SECT_N;
        var rsum = vec3<f32>(0.0);
        for (var j = 0u; j < SECT_M; j++) {
            rsum += sector_radiance(r, j, k) * tan_mean(j);
        }
        var tsum_theta = vec3<f32>(0.0);
        for (var j = 1u; j < SECT_M; j++) {
            let w = sin_minus(j) * cos2_minus(j)
                * inv_min(sector_distance(r, j, k), sector_distance(r, j - 1u, k));
            tsum_theta += (sector_radiance(r, j, k) - sector_radiance(r, j - 1u, k)) * w;
        }
        var tsum_phi = vec3<f32>(0.0);
        for (var j = 0u; j < SECT_M; j++) {
            let w = (sin_minus(j + 1u) - sin_minus(j))
                * inv_min(sector_distance(r, j, k), sector_distance(r, j, kp));
            tsum_phi += (sector_radiance(r, j, k) - sector_radiance(r, j, kp)) * w;
        }
        for (var c = 0u; c < 3u; c++) {
            rot[c] += v_k * rsum[c];
            trans[c] += u_k * (dphi * tsum_theta[c]) + v_minus * tsum_phi[c];
        }
    }
    let f = frame_new(gather_points_shading_normal(r).xyz);
    let rscale = PI / f32(SECT_COUNT);
    set_gathered_irradiance(r, vec4<f32>(irradiance, harmonic));
    set_gathered_rot_r(r, vec4<f32>(to_world(f, rot[0] * rscale), sector_relative_error(r)));
    set_gathered_rot_g(r, vec4<f32>(to_world(f, rot[1] * rscale), 0.0));
    set_gathered_rot_b(r, vec4<f32>(to_world(f, rot[2] * rscale), 0.0));
    set_gathered_trans_r(r, vec4<f32>(to_world(f, trans[0]), 0.0));
    set_gathered_trans_g(r, vec4<f32>(to_world(f, trans[1]), 0.0));
    set_gathered_trans_b(r, vec4<f32>(to_world(f, trans[2]), 0.0));
}
// #endif
