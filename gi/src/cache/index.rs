//! The lookup-structure contract: given the records' influence spheres, report every record
//! whose sphere may contain a point (a superset, each record at most once). Ward's test in
//! `weights::blend` then decides which are valid, so every structure returns the same
//! interpolated result as a scan over all records.

use glam::Vec3;

use super::LookupKind;

/// A record's influence sphere: centre and radius a·R.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    pub centre: Vec3,
    pub radius: f32,
}

pub trait RecordIndex: Send + Sync {
    fn kind(&self) -> LookupKind;
    /// Call `visit` with every record whose sphere may contain `p`, each at most once.
    fn for_each_candidate(&self, p: Vec3, visit: &mut dyn FnMut(u32));
    /// Bytes of the structure (not counting the records).
    fn bytes(&self) -> usize;
    fn describe(&self) -> String;
    /// The concrete structure (`downcast_ref`), for flattening it into GPU tables.
    fn as_any(&self) -> &dyn std::any::Any;
}

/// The scan over all records (only a sphere test).
pub struct BruteIndex {
    spheres: Vec<Sphere>,
}

impl BruteIndex {
    pub fn build(spheres: &[Sphere]) -> BruteIndex {
        BruteIndex {
            spheres: spheres.to_vec(),
        }
    }
}

impl RecordIndex for BruteIndex {
    fn kind(&self) -> LookupKind {
        LookupKind::Brute
    }
    fn for_each_candidate(&self, p: Vec3, visit: &mut dyn FnMut(u32)) {
        for (i, s) in self.spheres.iter().enumerate() {
            if (p - s.centre).length_squared() <= s.radius * s.radius {
                visit(i as u32);
            }
        }
    }
    fn bytes(&self) -> usize {
        self.spheres.len() * std::mem::size_of::<Sphere>()
    }
    fn describe(&self) -> String {
        format!("scan over {} records", self.spheres.len())
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

/// Cube enclosing every sphere: (origin, side).
pub(crate) fn bounding_cube(spheres: &[Sphere]) -> (Vec3, f32) {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for s in spheres {
        lo = lo.min(s.centre - s.radius);
        hi = hi.max(s.centre + s.radius);
    }
    if spheres.is_empty() {
        return (Vec3::ZERO, 1.0);
    }
    let side = (hi - lo).max_element();
    // A little margin so the largest coordinates quantise inside the cube.
    let side = (side * (1.0 + 1e-4)).max(1e-20);
    (lo, side)
}
