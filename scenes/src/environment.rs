//! The environment: radiance arriving from infinitely far away along rays that leave the
//! scene, a constant colour or an equirectangular (latitude-longitude) map read from EXR or
//! Radiance HDR, rotated about +y and scaled.
//!
//! Direction ↔ map: in the environment's own frame (the world turned by −`rotation_deg`
//! about +y), u = atan2(x, −z) / 2π (wrapped into [0, 1)), v = acos(y) / π; the map's first
//! row is v = 0, straight up. This is Mitsuba 3's `envmap` convention, so its references
//! use the same file as they are.

use std::path::Path;

use crate::{SceneError, Vec3};

/// An equirectangular map of linear RGB radiance, row 0 at the top (+y).
#[derive(Clone, Debug, PartialEq)]
pub struct EnvMap {
    pub width: u32,
    pub height: u32,
    /// Row-major, `width × height`.
    pub texels: Vec<Vec3>,
    /// The file it came from (for messages and reports).
    pub source: String,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Environment {
    /// The constant radiance without a map; the per-channel scale of the map with one.
    pub radiance: Vec3,
    pub map: Option<EnvMap>,
    /// Rotation of the environment about +y, degrees.
    pub rotation_deg: f32,
}

impl Environment {
    /// The uniform environment of radiance `radiance`.
    pub fn constant(radiance: Vec3) -> Environment {
        Environment {
            radiance,
            map: None,
            rotation_deg: 0.0,
        }
    }

    /// Emits nothing anywhere (a black constant or an all-black map).
    pub fn is_black(&self) -> bool {
        self.radiance.max_element() <= 0.0
            || self
                .map
                .as_ref()
                .is_some_and(|m| m.texels.iter().all(|t| t.max_element() <= 0.0))
    }
}

/// Read an equirectangular map: `.exr` or `.hdr` (Radiance RGBE), linear RGB.
pub fn load_env_map(path: &Path) -> Result<EnvMap, SceneError> {
    let file = path.display().to_string();
    let lower = file.to_ascii_lowercase();
    if !(lower.ends_with(".exr") || lower.ends_with(".hdr")) {
        return Err(SceneError::file(
            &file,
            "environment map must be an .exr or a Radiance .hdr file",
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| SceneError::io(path, e))?;
    let img = image::load_from_memory(&bytes)
        .map_err(|e| SceneError::file(&file, format!("not a readable EXR/HDR image: {e}")))?
        .into_rgb32f();
    let (width, height) = img.dimensions();
    if width < 1 || height < 1 {
        return Err(SceneError::file(&file, "environment map is empty"));
    }
    let texels: Vec<Vec3> = img
        .pixels()
        .map(|p| Vec3::new(p.0[0], p.0[1], p.0[2]))
        .collect();
    if let Some(i) = texels
        .iter()
        .position(|t| !t.is_finite() || t.min_element() < 0.0)
    {
        return Err(SceneError::file(
            &file,
            format!(
                "environment map texel ({}, {}) is negative or not finite",
                i as u32 % width,
                i as u32 / width
            ),
        ));
    }
    Ok(EnvMap {
        width,
        height,
        texels,
        source: file,
    })
}
