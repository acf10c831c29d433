//! An irradiance record: what one gather leaves behind, in the layout the GPU lookup reads.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

/// One cache record. `#[repr(C)]`, nine vec4s (144 bytes): the WGSL lookup reads
/// the same struct (its layout is checked against naga in the kernels' tests).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Record {
    /// xyz: position; w: validity radius R (world units, clamped, neighbour-clamped).
    pub position_radius: [f32; 4],
    /// xyz: unit normal of the side the record gathered; w: pixel footprint at the record.
    pub normal_footprint: [f32; 4],
    /// rgb: irradiance; w: harmonic mean distance of the gather hits before any clamping.
    pub irradiance: [f32; 4],
    /// Rotation gradient of each colour channel (xyz): E(n) ≈ E + (nᵢ × n)·∇r. The first
    /// one's w: the estimated relative standard error of the irradiance (what the gather's
    /// reliability test judged; the lookup does not read it).
    pub rot_grad: [[f32; 4]; 3],
    /// Translation gradient of each colour channel (xyz; w unused): E(p) ≈ E + (p − pᵢ)·∇t.
    pub trans_grad: [[f32; 4]; 3],
}

impl Record {
    #[inline]
    pub fn position(&self) -> Vec3 {
        Vec3::from_slice(&self.position_radius[..3])
    }
    #[inline]
    pub fn radius(&self) -> f32 {
        self.position_radius[3]
    }
    #[inline]
    pub fn set_radius(&mut self, r: f32) {
        self.position_radius[3] = r;
    }
    #[inline]
    pub fn normal(&self) -> Vec3 {
        Vec3::from_slice(&self.normal_footprint[..3])
    }
    #[inline]
    pub fn footprint(&self) -> f32 {
        self.normal_footprint[3]
    }
    #[inline]
    pub fn irradiance(&self) -> Vec3 {
        Vec3::from_slice(&self.irradiance[..3])
    }
    #[inline]
    pub fn harmonic_distance(&self) -> f32 {
        self.irradiance[3]
    }
    #[inline]
    pub fn rot_grad(&self, c: usize) -> Vec3 {
        Vec3::from_slice(&self.rot_grad[c][..3])
    }
    #[inline]
    pub fn trans_grad(&self, c: usize) -> Vec3 {
        Vec3::from_slice(&self.trans_grad[c][..3])
    }
    /// Estimated relative standard error of the irradiance ([`super::relative_error`]).
    #[inline]
    pub fn rel_error(&self) -> f32 {
        self.rot_grad[0][3]
    }
    #[inline]
    pub fn set_rel_error(&mut self, e: f32) {
        self.rot_grad[0][3] = e;
    }

    /// A record from its parts, with zero gradients ([`Record::with_gradients`] sets them).
    /// `radius` is the validity radius R, already clamped.
    pub fn new(
        position: Vec3,
        normal: Vec3,
        footprint: f32,
        irradiance: Vec3,
        harmonic_distance: f32,
        radius: f32,
    ) -> Record {
        Record {
            position_radius: position.extend(radius).to_array(),
            normal_footprint: normal.extend(footprint).to_array(),
            irradiance: irradiance.extend(harmonic_distance).to_array(),
            rot_grad: [[0.0; 4]; 3],
            trans_grad: [[0.0; 4]; 3],
        }
    }

    /// The record with the rotation and translation gradients of each colour channel; the
    /// w components (the relative error) are kept.
    pub fn with_gradients(mut self, rot_grad: [Vec3; 3], trans_grad: [Vec3; 3]) -> Record {
        for (c, (r, t)) in rot_grad.into_iter().zip(trans_grad).enumerate() {
            self.rot_grad[c][..3].copy_from_slice(&r.to_array());
            self.trans_grad[c][..3].copy_from_slice(&t.to_array());
        }
        self
    }
}

/// Clamp a harmonic mean distance to [rmin, rmax] pixel footprints (the paper's bounds: a
/// record neither covers a single pixel nor half the screen).
#[inline]
pub fn clamp_radius(harmonic: f32, footprint: f32, rmin: f32, rmax: f32) -> f32 {
    let lo = rmin * footprint;
    let hi = rmax * footprint;
    if harmonic.is_nan() {
        return hi;
    }
    harmonic.clamp(lo, hi.max(lo))
}
