//! The lookup-structure contract: given the records' influence spheres, report every record
//! whose sphere may contain a point (a superset, each record at most once). Ward's test in
//! `weights::blend` then decides which are valid, so every structure returns the same
//! interpolated result as a scan over all records.

use glam::Vec3;

use super::hashgrid::HashGrid;
use super::kdtree::RecordKdTree;
use super::octree::MultiRefOctree;

/// A record's influence sphere: centre and radius a·R.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    pub centre: Vec3,
    pub radius: f32,
}

/// The lookup structures, by their variant name (`cache.lookup`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LookupKind {
    /// Every record, no structure: the reference the others are tested against.
    Brute,
    Octree,
    KdTree,
    HashGrid,
}

impl LookupKind {
    pub const ALL: [LookupKind; 4] = [
        LookupKind::Brute,
        LookupKind::Octree,
        LookupKind::KdTree,
        LookupKind::HashGrid,
    ];

    pub fn name(self) -> &'static str {
        match self {
            LookupKind::Brute => "brute",
            LookupKind::Octree => "octree",
            LookupKind::KdTree => "kdtree",
            LookupKind::HashGrid => "hashgrid",
        }
    }

    pub fn parse(s: &str) -> Option<LookupKind> {
        LookupKind::ALL.into_iter().find(|k| k.name() == s)
    }

    pub fn names() -> Vec<&'static str> {
        LookupKind::ALL.iter().map(|k| k.name()).collect()
    }
}

pub trait RecordIndex: Send + Sync {
    fn kind(&self) -> LookupKind;
    /// Call `visit` with every record whose sphere may contain `p`, each at most once.
    fn for_each_candidate(&self, p: Vec3, visit: &mut dyn FnMut(u32));
    /// Bytes of the structure (not counting the records).
    fn bytes(&self) -> usize;
    fn describe(&self) -> String;
    /// The concrete structure, for flattening it into GPU tables.
    fn view(&self) -> IndexView<'_>;
}

/// A lookup structure by its concrete type (what the GPU upload flattens).
pub enum IndexView<'a> {
    Brute,
    Octree(&'a MultiRefOctree),
    KdTree(&'a RecordKdTree),
    HashGrid(&'a HashGrid),
}

/// Build the structure of `kind` over the spheres.
pub fn build_index(kind: LookupKind, spheres: &[Sphere]) -> Box<dyn RecordIndex> {
    match kind {
        LookupKind::Brute => Box::new(BruteIndex {
            spheres: spheres.to_vec(),
        }),
        LookupKind::Octree => Box::new(MultiRefOctree::build(spheres)),
        LookupKind::KdTree => Box::new(RecordKdTree::build(spheres)),
        LookupKind::HashGrid => Box::new(HashGrid::build(spheres)),
    }
}

/// The scan over all records (only a sphere test).
pub struct BruteIndex {
    spheres: Vec<Sphere>,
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
    fn view(&self) -> IndexView<'_> {
        IndexView::Brute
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
