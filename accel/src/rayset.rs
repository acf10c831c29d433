//! A set of rays of one kind, generated once and replayed against every backend and device
//! (the accel study traces the same rays everywhere). The GPU layout is the one the WGSL
//! traversal reads: per ray two `vec4<f32>`, `(origin, tmin)` and `(dir, tmax)`.
//!
//! On disk: the magic `RFRAYS1\0`, the kind as a u32 length and UTF-8 bytes, the ray count as
//! a u64, then the rays as little-endian f32 octets. Small enough to keep beside a study.

use std::io::{Read, Write};
use std::path::Path;

use crate::ray::Ray;

const MAGIC: &[u8; 8] = b"RFRAYS1\0";

/// Rays of one kind (`"primary"`, `"shadow"`, `"diffuse"`, …).
#[derive(Clone, Debug, PartialEq)]
pub struct RaySet {
    pub kind: String,
    /// `[ox, oy, oz, tmin, dx, dy, dz, tmax]` per ray.
    pub rays: Vec<[f32; 8]>,
}

#[derive(Debug, thiserror::Error)]
pub enum RaySetError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a rayflow ray set ({why})")]
    Format { path: String, why: String },
}

impl RaySet {
    pub fn new(kind: impl Into<String>) -> RaySet {
        RaySet {
            kind: kind.into(),
            rays: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.rays.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rays.is_empty()
    }

    pub fn push(&mut self, r: &Ray) {
        self.rays.push([
            r.origin.x, r.origin.y, r.origin.z, r.tmin, r.dir.x, r.dir.y, r.dir.z, r.tmax,
        ]);
    }

    pub fn ray(&self, i: usize) -> Ray {
        let a = &self.rays[i];
        Ray::with_range(
            glam::Vec3::new(a[0], a[1], a[2]),
            glam::Vec3::new(a[4], a[5], a[6]),
            a[3],
            a[7],
        )
    }

    /// The rays as the GPU reads them: `2 * len` vec4s.
    pub fn as_vec4s(&self) -> &[[f32; 4]] {
        bytemuck::cast_slice(&self.rays)
    }

    pub fn save(&self, path: &Path) -> Result<(), RaySetError> {
        let io = |source| RaySetError::Io {
            path: path.display().to_string(),
            source,
        };
        let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
        f.write_all(MAGIC).map_err(io)?;
        f.write_all(&(self.kind.len() as u32).to_le_bytes())
            .map_err(io)?;
        f.write_all(self.kind.as_bytes()).map_err(io)?;
        f.write_all(&(self.rays.len() as u64).to_le_bytes())
            .map_err(io)?;
        for r in &self.rays {
            for x in r {
                f.write_all(&x.to_le_bytes()).map_err(io)?;
            }
        }
        f.flush().map_err(io)
    }

    pub fn load(path: &Path) -> Result<RaySet, RaySetError> {
        let p = path.display().to_string();
        let io = |source| RaySetError::Io {
            path: p.clone(),
            source,
        };
        let bad = |why: &str| RaySetError::Format {
            path: p.clone(),
            why: why.to_string(),
        };
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(io)?;
        if bytes.len() < 12 || &bytes[..8] != MAGIC {
            return Err(bad("bad magic"));
        }
        let klen = u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize;
        let rest = &bytes[12..];
        if rest.len() < klen + 8 {
            return Err(bad("truncated header"));
        }
        let kind = std::str::from_utf8(&rest[..klen])
            .map_err(|_| bad("kind is not UTF-8"))?
            .to_string();
        let n = u64::from_le_bytes(rest[klen..klen + 8].try_into().unwrap()) as usize;
        let body = &rest[klen + 8..];
        if Some(body.len()) != n.checked_mul(32) {
            return Err(bad(&format!(
                "{n} rays announced, {} bytes of rays present",
                body.len()
            )));
        }
        let rays = body
            .chunks_exact(32)
            .map(|c| {
                let mut r = [0f32; 8];
                for (k, x) in r.iter_mut().enumerate() {
                    *x = f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().unwrap());
                }
                r
            })
            .collect();
        Ok(RaySet { kind, rays })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn save_load_roundtrip_and_truncation_is_an_error() {
        let mut s = RaySet::new("diffuse");
        s.push(&Ray::with_range(
            glam::Vec3::new(1.0, -2.0, 3.5),
            glam::Vec3::new(0.0, 0.0, -1.0),
            1e-4,
            f32::INFINITY,
        ));
        s.push(&Ray::new(glam::Vec3::ZERO, glam::Vec3::X));
        let dir = std::env::temp_dir().join(format!("rayset-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("rays.bin");
        s.save(&p).unwrap();
        assert_eq!(RaySet::load(&p).unwrap(), s);
        assert_eq!(s.as_vec4s().len(), 4);
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 4]).unwrap();
        let e = RaySet::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("rays.bin") && e.contains("2 rays announced"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
