//! Building `Geometry`: appending pieces (reconciling shading normals), flat normals,
//! transforms, bounds.

use glam::{Affine3A, Mat3};

use crate::{Geometry, Vec3};

/// Unit face normal of a triangle (counter-clockwise front), +y for a degenerate one.
pub(crate) fn face_normal(a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    (b - a).cross(c - a).try_normalize().unwrap_or(Vec3::Y)
}

impl Geometry {
    /// One mesh with a single material and object id.
    pub fn from_mesh(
        positions: Vec<Vec3>,
        normals: Vec<Vec3>,
        triangles: Vec<[u32; 3]>,
        material: u32,
        object: u32,
    ) -> Geometry {
        let n = triangles.len();
        Geometry {
            positions,
            normals,
            uvs: Vec::new(),
            triangles,
            tri_material: vec![material; n],
            tri_object: vec![object; n],
            instancing: Default::default(),
        }
    }

    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Give every triangle its own three vertices carrying the face normal (for meshes
    /// without normals in a scene whose other meshes have them).
    pub fn with_flat_normals(self) -> Geometry {
        let mut positions = Vec::with_capacity(self.triangles.len() * 3);
        let mut normals = Vec::with_capacity(self.triangles.len() * 3);
        let mut uvs = Vec::with_capacity(if self.uvs.is_empty() {
            0
        } else {
            self.triangles.len() * 3
        });
        let mut triangles = Vec::with_capacity(self.triangles.len());
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.positions[i as usize]);
            let n = face_normal(a, b, c);
            let base = positions.len() as u32;
            positions.extend([a, b, c]);
            normals.extend([n, n, n]);
            if !self.uvs.is_empty() {
                uvs.extend(t.map(|i| self.uvs[i as usize]));
            }
            triangles.push([base, base + 1, base + 2]);
        }
        Geometry {
            positions,
            normals,
            uvs,
            triangles,
            tri_material: self.tri_material,
            tri_object: self.tri_object,
            instancing: self.instancing,
        }
    }

    /// Append `other`, its material and object ids shifted by the given offsets. If exactly
    /// one side has shading normals, the other gets flat ones.
    pub fn append(&mut self, other: Geometry, material_offset: u32, object_offset: u32) {
        let mut other = other;
        if other.triangles.is_empty() {
            return;
        }
        if self.triangles.is_empty() && self.positions.is_empty() {
            // Nothing to reconcile with yet.
        } else if !self.normals.is_empty() && other.normals.is_empty() {
            other = other.with_flat_normals();
        } else if self.normals.is_empty() && !other.normals.is_empty() {
            *self = std::mem::take(self).with_flat_normals();
        }
        // Texture coordinates: a side without them gets (0, 0) at every vertex.
        if !other.uvs.is_empty() && self.uvs.is_empty() {
            self.uvs = vec![crate::Vec2::ZERO; self.positions.len()];
        } else if other.uvs.is_empty() && !self.uvs.is_empty() {
            other.uvs = vec![crate::Vec2::ZERO; other.positions.len()];
        }
        let base = self.positions.len() as u32;
        let prim_offset = self.triangles.len() as u32;
        self.instancing.append(
            std::mem::take(&mut other.instancing),
            [prim_offset, material_offset, object_offset],
        );
        self.positions.extend_from_slice(&other.positions);
        self.normals.extend_from_slice(&other.normals);
        self.uvs.extend_from_slice(&other.uvs);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
        self.tri_material
            .extend(other.tri_material.iter().map(|m| m + material_offset));
        self.tri_object
            .extend(other.tri_object.iter().map(|o| o + object_offset));
    }

    /// Normalise the shading normals; a zero or non-finite one takes the face normal of a
    /// triangle using it.
    pub(crate) fn repair_normals(&mut self) {
        if self.normals.is_empty() {
            return;
        }
        let mut bad = Vec::new();
        for (i, n) in self.normals.iter_mut().enumerate() {
            match n.try_normalize() {
                Some(u) => *n = u,
                None => bad.push(i),
            }
        }
        if bad.is_empty() {
            return;
        }
        let mut is_bad = vec![false; self.normals.len()];
        for &i in &bad {
            is_bad[i] = true;
        }
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.positions[i as usize]);
            for &i in t {
                if is_bad[i as usize] {
                    self.normals[i as usize] = face_normal(a, b, c);
                }
            }
        }
        for &i in &bad {
            if !self.normals[i].is_finite() || self.normals[i].length_squared() < 0.5 {
                self.normals[i] = Vec3::Y; // a vertex no triangle uses
            }
        }
    }

    /// Apply an affine transform to positions and normals. A mirroring transform (negative
    /// determinant) also flips the winding, so the front face stays the same surface side.
    pub fn transform(&mut self, m: Affine3A) {
        for p in &mut self.positions {
            *p = m.transform_point3(*p);
        }
        let linear: Mat3 = Mat3::from(m.matrix3);
        let normal_m = linear.inverse().transpose();
        for n in &mut self.normals {
            *n = (normal_m * *n).try_normalize().unwrap_or(Vec3::Y);
        }
        if m.matrix3
            .x_axis
            .cross(m.matrix3.y_axis)
            .dot(m.matrix3.z_axis)
            < 0.0
        {
            for t in &mut self.triangles {
                t.swap(1, 2);
            }
        }
    }

    /// Axis-aligned bounds of the vertices used by triangles (None when there are none).
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut it = self
            .triangles
            .iter()
            .flatten()
            .map(|&i| self.positions[i as usize]);
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| (lo.min(p), hi.max(p))))
    }
}
