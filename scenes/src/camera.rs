//! Camera construction: look-at, `camera.json` (the layout of ../shared/scenes), and a
//! camera framed automatically on a bounding box.

use std::path::Path;

use serde::Deserialize;

use crate::load::read_text;
use crate::{Camera, SceneError, Vec3};

/// Film size of scenes that do not give one.
pub(crate) const DEFAULT_FILM: (u32, u32) = (512, 512);
/// Vertical field of view of framed cameras, degrees.
pub(crate) const DEFAULT_VFOV: f32 = 40.0;

impl Camera {
    /// A pinhole camera focused on `target`, shutter [0, 0].
    pub fn look_at(eye: Vec3, target: Vec3, up: Vec3, vfov_deg: f32) -> Camera {
        Camera {
            eye,
            target,
            up,
            vfov_deg,
            aperture: 0.0,
            focus_distance: (target - eye).length(),
            shutter: [0.0, 0.0],
        }
    }

    /// Unit forward (towards the target), right and up vectors of the image plane
    /// (right-handed: right = forward × up).
    pub fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let forward = (self.target - self.eye).normalize();
        let right = forward.cross(self.up).normalize();
        let up = right.cross(forward);
        (forward, right, up)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraJson {
    eye: [f32; 3],
    target: [f32; 3],
    #[serde(default = "default_up")]
    up: [f32; 3],
    vfov_deg: f32,
    width: u32,
    height: u32,
    #[serde(default)]
    aperture: f32,
    focus_distance: Option<f32>,
    shutter: Option<[f32; 2]>,
}

fn default_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

/// Parse `camera.json` text: camera, width, height.
pub(crate) fn parse_camera_json(file: &str, text: &str) -> Result<(Camera, u32, u32), SceneError> {
    let c: CameraJson =
        serde_json::from_str(text).map_err(|e| SceneError::parse(file, e.line(), e.to_string()))?;
    let mut cam = Camera::look_at(c.eye.into(), c.target.into(), c.up.into(), c.vfov_deg);
    cam.aperture = c.aperture;
    if let Some(f) = c.focus_distance {
        cam.focus_distance = f;
    }
    if let Some(s) = c.shutter {
        cam.shutter = s;
    }
    Ok((cam, c.width, c.height))
}

pub(crate) fn load_camera_json(path: &Path) -> Result<(Camera, u32, u32), SceneError> {
    parse_camera_json(&path.display().to_string(), &read_text(path)?)
}

/// A camera on the +z side of the box looking down -z, the bounding sphere filling the
/// smaller field of view with a 5% margin.
pub(crate) fn auto_frame((lo, hi): (Vec3, Vec3), width: u32, height: u32) -> Camera {
    let center = (lo + hi) * 0.5;
    let radius = ((hi - lo).length() * 0.5).max(1e-3);
    let aspect = width as f32 / height.max(1) as f32;
    let half_v = (DEFAULT_VFOV * 0.5).to_radians();
    let half = if aspect < 1.0 {
        (half_v.tan() * aspect).atan()
    } else {
        half_v
    };
    let dist = radius * 1.05 / half.sin();
    Camera::look_at(
        center + Vec3::new(0.0, 0.0, dist),
        center,
        Vec3::Y,
        DEFAULT_VFOV,
    )
}
