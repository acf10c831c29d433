//! Camera model: pinhole or thin lens, right-handed, y up, pixel (0,0) at the top left,
//! box pixel filter of one pixel (a uniform jitter inside the pixel).

use glam::Vec3;
use rayflow_scenes::Camera;

use crate::frame::concentric_disk;

#[derive(Clone, Copy, Debug)]
pub struct CameraModel {
    pub eye: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    /// tan(vfov/2) and the aspect-scaled horizontal extent.
    pub tan_half_y: f32,
    pub tan_half_x: f32,
    pub width: u32,
    pub height: u32,
    pub lens_radius: f32,
    pub focus_distance: f32,
}

impl CameraModel {
    pub fn new(c: &Camera, width: u32, height: u32) -> CameraModel {
        let forward = (c.target - c.eye).normalize();
        let right = forward.cross(c.up).normalize();
        let up = right.cross(forward);
        let tan_half_y = (c.vfov_deg.to_radians() * 0.5).tan();
        let tan_half_x = tan_half_y * width as f32 / height as f32;
        CameraModel {
            eye: c.eye,
            forward,
            right,
            up,
            tan_half_y,
            tan_half_x,
            width,
            height,
            lens_radius: c.aperture.max(0.0),
            focus_distance: if c.focus_distance > 0.0 {
                c.focus_distance
            } else {
                (c.target - c.eye).length()
            },
        }
    }

    pub fn is_thin_lens(&self) -> bool {
        self.lens_radius > 0.0
    }

    /// Direction through film position (px + jx, py + jy), unnormalised.
    #[inline]
    fn film_dir(&self, px: u32, py: u32, jitter: [f32; 2]) -> Vec3 {
        let x = ((px as f32 + jitter[0]) / self.width as f32) * 2.0 - 1.0;
        let y = 1.0 - ((py as f32 + jitter[1]) / self.height as f32) * 2.0;
        self.forward + self.right * (x * self.tan_half_x) + self.up * (y * self.tan_half_y)
    }

    /// Pinhole ray: (origin, unit direction).
    #[inline]
    pub fn pinhole_ray(&self, px: u32, py: u32, jitter: [f32; 2]) -> (Vec3, Vec3) {
        (self.eye, self.film_dir(px, py, jitter).normalize())
    }

    /// Thin-lens ray: the pinhole ray's point on the focal plane seen from a lens sample.
    #[inline]
    pub fn thin_lens_ray(
        &self,
        px: u32,
        py: u32,
        jitter: [f32; 2],
        lens: [f32; 2],
    ) -> (Vec3, Vec3) {
        let d = self.film_dir(px, py, jitter);
        // d has unit length along forward, so the focal plane is at t = focus_distance.
        let focus = self.eye + d * self.focus_distance;
        let disk = concentric_disk(lens);
        let origin = self.eye
            + self.right * (disk[0] * self.lens_radius)
            + self.up * (disk[1] * self.lens_radius);
        (origin, (focus - origin).normalize())
    }
}
