// camera: pinhole and thin-lens rays (mirrors camera.rs).
// #import scene
// #import frame

fn camera_film_dir(px: u32, py: u32, jitter: vec2<f32>) -> vec3<f32> {
    let c = scene.camera;
    let x = ((f32(px) + jitter.x) / f32(c.width)) * 2.0 - 1.0;
    let y = 1.0 - ((f32(py) + jitter.y) / f32(c.height)) * 2.0;
    return c.forward + c.right * (x * c.tan_half_x) + c.up * (y * c.tan_half_y);
}

struct CameraRay {
    origin: vec3<f32>,
    dir: vec3<f32>,
}

fn camera_pinhole_ray(px: u32, py: u32, jitter: vec2<f32>) -> CameraRay {
    return CameraRay(scene.camera.eye, normalize3(camera_film_dir(px, py, jitter)));
}

fn camera_thin_lens_ray(px: u32, py: u32, jitter: vec2<f32>, lens: vec2<f32>) -> CameraRay {
    let c = scene.camera;
    let d = camera_film_dir(px, py, jitter);
    let focus = c.eye + d * c.focus_distance;
    let disk = concentric_disk(lens);
    let origin = c.eye + c.right * (disk.x * c.lens_radius) + c.up * (disk.y * c.lens_radius);
    return CameraRay(origin, normalize3(focus - origin));
}
