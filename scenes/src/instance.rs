//! Instances of meshes and their motion over the camera's shutter interval.
//!
//! A scene keeps every triangle flattened into world space at shutter open (so materials,
//! lights, the GPU tables and every static consumer index triangles as before), and in
//! addition, for triangles placed by an `[[instance]]`, the instance: which local mesh it
//! copies, where its triangles start in the flattened list, and its pose at shutter open
//! and at shutter close. A two-level accel traces the local meshes under the pose at the
//! ray's time; a static consumer sees the pose at shutter open.

use glam::{Affine3A, Quat};

use crate::{Geometry, Vec3};

/// Translation, rotation and (positive, per-axis) scale: p' = translate + R · (scale ∘ p).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub translate: Vec3,
    pub rotate: Quat,
    pub scale: Vec3,
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        translate: Vec3::ZERO,
        rotate: Quat::IDENTITY,
        scale: Vec3::ONE,
    };

    pub fn matrix(&self) -> Affine3A {
        Affine3A::from_scale_rotation_translation(self.scale, self.rotate, self.translate)
    }

    pub fn is_finite(&self) -> bool {
        self.translate.is_finite() && self.rotate.is_finite() && self.scale.is_finite()
    }
}

/// One placement of a local mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct Instance {
    pub name: String,
    /// Index into [`Instancing::meshes`].
    pub mesh: u32,
    /// Index of the instance's first triangle in `Geometry::triangles` (its triangles are
    /// contiguous, in the local mesh's order).
    pub first_prim: u32,
    /// Pose at shutter open (the flattened triangles use it).
    pub open: Pose,
    /// Pose at shutter close; equal to `open` for a static instance.
    pub close: Pose,
}

impl Instance {
    pub fn is_moving(&self) -> bool {
        self.open != self.close
    }
}

/// Local meshes and their instances; empty for a scene without `[[instance]]` tables.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Instancing {
    /// Meshes in their own space; `tri_material`/`tri_object` hold the scene's ids.
    pub meshes: Vec<Geometry>,
    pub instances: Vec<Instance>,
}

impl Instancing {
    pub fn is_empty(&self) -> bool {
        self.instances.is_empty()
    }

    pub fn has_motion(&self) -> bool {
        self.instances.iter().any(Instance::is_moving)
    }

    /// The instance owning flattened triangle `prim`, if an instance placed it.
    pub fn instance_of(&self, prim: u32) -> Option<usize> {
        let i = self
            .instances
            .partition_point(|inst| inst.first_prim <= prim)
            .checked_sub(1)?;
        let inst = &self.instances[i];
        let count = self.meshes[inst.mesh as usize].triangles.len() as u32;
        (prim - inst.first_prim < count).then_some(i)
    }

    /// Append `other`'s meshes and instances, its triangles starting at `prim_offset`, its
    /// material and object ids shifted as `Geometry::append` shifts them.
    pub(crate) fn append(&mut self, other: Instancing, offsets: [u32; 3]) {
        let [prim_offset, material_offset, object_offset] = offsets;
        let mesh_offset = self.meshes.len() as u32;
        self.meshes.extend(other.meshes.into_iter().map(|mut m| {
            m.tri_material
                .iter_mut()
                .for_each(|x| *x += material_offset);
            m.tri_object.iter_mut().for_each(|x| *x += object_offset);
            m
        }));
        self.instances
            .extend(other.instances.into_iter().map(|mut inst| {
                inst.mesh += mesh_offset;
                inst.first_prim += prim_offset;
                inst
            }));
    }
}
