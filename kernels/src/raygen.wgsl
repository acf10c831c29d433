// raygen: camera rays for the work items of a batch (mirrors raygen.rs). Work item i becomes
// path i; every path goes onto the live queue. Batch word 1 is added to the item's sample
// index: a driver whose batches are whole passes writes the items once and moves on by
// passes (0 when the items carry their own sample index).
// #import scene
// #import sampler
// #import camera
// #import two_level_layout

// sampler.rs's DIM_TIME: the shutter-time dimension of a path's first sample.
const DIM_TIME: u32 = 4u;

fn raygen_kernel(i: u32) {
    let pixel = work_item(i);
    let sample = work_sample(i) + batch_word(1u);
    let c = scene.camera;
    let px = pixel % c.width;
    let py = pixel / c.width;
    let seed = pixel_seed(pixel);
    let u = sampler_get4(seed, sample, SET_CAMERA);
    let jitter = u.xy;
    var ray: CameraRay;
    if THIN_LENS {
        ray = camera_thin_lens_ray(px, py, jitter, u.zw);
    } else {
        ray = camera_pinhole_ray(px, py, jitter);
    }
    set_rays_origin_tmin(i, vec4<f32>(ray.origin, 0.0));
    set_rays_dir_tmax(i, vec4<f32>(ray.dir, f32_inf()));
    set_paths_throughput(i, vec4<f32>(1.0));
    set_paths_eta_scale(i, 1.0);
    set_paths_radiance(i, vec4<f32>(0.0));
    set_paths_pixel(i, pixel);
    set_paths_sample(i, sample);
    set_paths_depth(i, 0u);
    set_paths_flags(i, 0u);
    set_paths_bsdf_pdf(i, 0.0);
    // A camera ray leaves no surface: light selection had no normal.
    set_paths_prev_normal(i, 0u);
    // Path time (raygen.rs): drawn over the shutter (TL_SHUTTER, gpu/two_level.rs) with
    // moving instances; otherwise unused by the walks (a flat accel or static instances).
    var time = TL_SHUTTER.x;
    if MOTION {
        time = TL_SHUTTER.x + (TL_SHUTTER.y - TL_SHUTTER.x) * sampler_get(seed, sample, DIM_TIME);
    }
    set_paths_time(i, time);
    live_push(i);
    count_add(CNT_PATHS, 1u);
}
