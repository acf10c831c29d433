//! The irradiance cache (DESIGN §5): records with gradients, Ward interpolation, screen-space
//! placement, neighbour clamping, and the swappable lookup structures. Rays are traced by
//! the kernels (G-buffer and gather passes); this module holds the data and the algorithms.
//! The lookup structures are declared, named and built here ([`LookupKind`],
//! [`build_index`]); their contract is [`index::RecordIndex`].

pub mod clamp;
pub mod gradients;
pub mod hashgrid;
pub mod index;
pub mod kdtree;
pub mod octree;
pub mod placement;
pub mod record;
pub mod reliability;
pub mod weights;

use glam::Vec3;

pub use gradients::{
    limit_translation_gradients, reduce, relative_error, Gathered, SectorLayout, LUMINANCE,
};
pub use index::{BruteIndex, RecordIndex, Sphere};
pub use placement::{place, thin_misses, thin_misses_z_order, GBufferView, PlacementParams};
pub use record::{clamp_radius, Record};
pub use reliability::{reliable, RejectedRecords};
pub use weights::{blend, Interpolated, WardParams};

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
}

/// Build the structure of `kind` over the spheres.
pub fn build_index(kind: LookupKind, spheres: &[Sphere]) -> Box<dyn RecordIndex> {
    match kind {
        LookupKind::Brute => Box::new(BruteIndex::build(spheres)),
        LookupKind::Octree => Box::new(octree::MultiRefOctree::build(spheres)),
        LookupKind::KdTree => Box::new(kdtree::RecordKdTree::build(spheres)),
        LookupKind::HashGrid => Box::new(hashgrid::HashGrid::build(spheres)),
    }
}

/// Records, their lookup structure and the interpolation parameters.
pub struct IrradianceCache {
    pub records: Vec<Record>,
    pub params: WardParams,
    pub index: Box<dyn RecordIndex>,
}

/// Most candidates a lookup collects on the stack before spilling to the heap.
const INLINE_CANDIDATES: usize = 128;

impl IrradianceCache {
    /// An empty cache: every lookup misses.
    pub fn empty(kind: LookupKind, params: WardParams) -> IrradianceCache {
        IrradianceCache::new(Vec::new(), kind, params)
    }

    pub fn new(records: Vec<Record>, kind: LookupKind, params: WardParams) -> IrradianceCache {
        let spheres = spheres(&records, &params);
        let index = build_index(kind, &spheres);
        IrradianceCache {
            records,
            params,
            index,
        }
    }

    pub fn kind(&self) -> LookupKind {
        self.index.kind()
    }

    /// Interpolated irradiance at `p` with normal `n` (facing the side being lit), or None
    /// (a miss: no valid record).
    pub fn lookup(&self, p: Vec3, n: Vec3) -> Option<Interpolated> {
        let mut inline = [0u32; INLINE_CANDIDATES];
        let mut len = 0usize;
        let mut spill: Vec<u32> = Vec::new();
        let records = &self.records;
        let a2 = self.params.accuracy * self.params.accuracy;
        self.index.for_each_candidate(p, &mut |i| {
            // Only records whose influence sphere holds p go on to Ward's test and the sort.
            let r = &records[i as usize];
            if (p - r.position()).length_squared() > a2 * r.radius() * r.radius() {
                return;
            }
            if len < INLINE_CANDIDATES {
                inline[len] = i;
                len += 1;
            } else {
                if spill.is_empty() {
                    spill.extend_from_slice(&inline);
                }
                spill.push(i);
            }
        });
        if spill.is_empty() {
            blend(&self.records, &mut inline[..len], p, n, &self.params)
        } else {
            blend(&self.records, &mut spill, p, n, &self.params)
        }
    }
}

/// The influence spheres (radius a·R) of the records.
pub fn spheres(records: &[Record], params: &WardParams) -> Vec<Sphere> {
    records
        .iter()
        .map(|r| Sphere {
            centre: r.position(),
            radius: params.influence_radius(r),
        })
        .collect()
}

/// A fixed-seed stream of uniforms in [0, 1] (xorshift32) for the tests' and benches' random
/// records and queries: one generator, so their data stay reproducible. Seed 0 counts as 1.
#[doc(hidden)]
pub fn xorshift_unit(seed: u32) -> impl FnMut() -> f32 {
    let mut s = seed.max(1);
    move || {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        s as f32 / u32::MAX as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random records on a few planes and a sphere, with radii over two decades.
    fn random_records(n: usize, seed: u32) -> Vec<Record> {
        let mut rnd = xorshift_unit(seed);
        (0..n)
            .map(|i| {
                let (p, nrm) = match i % 3 {
                    0 => (Vec3::new(rnd(), rnd(), 0.0), Vec3::Z),
                    1 => (Vec3::new(0.0, rnd(), rnd()), Vec3::X),
                    _ => {
                        let d = Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5).normalize();
                        (Vec3::splat(0.5) + d * 0.2, d)
                    }
                };
                let r = 0.005 * 100f32.powf(rnd());
                let g = |k: f32| [Vec3::new(k, -k, 0.5 * k); 3];
                Record::new(p, nrm, 0.001, Vec3::new(rnd(), rnd(), rnd()), r, r)
                    .with_gradients(g(rnd() - 0.5), g(rnd() - 0.5))
            })
            .collect()
    }

    #[test]
    fn every_structure_equals_the_brute_force_scan_on_random_queries() {
        let records = random_records(3000, 7);
        let params = WardParams::default();
        let brute = IrradianceCache::new(records.clone(), LookupKind::Brute, params);
        let mut rnd = xorshift_unit(99u32);
        let queries: Vec<(Vec3, Vec3)> = (0..20000)
            .map(|i| {
                // Queries near records (so most hit) and anywhere in the box.
                let r = &records[(rnd() * 2999.0) as usize];
                let p = if i % 4 == 0 {
                    Vec3::new(rnd(), rnd(), rnd()) * 1.2 - 0.1
                } else {
                    r.position() + (Vec3::new(rnd(), rnd(), rnd()) - 0.5) * r.radius()
                };
                let n = (r.normal() + (Vec3::new(rnd(), rnd(), rnd()) - 0.5) * 0.2).normalize();
                (p, n)
            })
            .collect();
        let want: Vec<_> = queries.iter().map(|&(p, n)| brute.lookup(p, n)).collect();
        let hits = want.iter().filter(|w| w.is_some()).count();
        assert!(
            hits > 5000 && hits < 19000,
            "test must exercise hits and misses: {hits}"
        );
        for kind in LookupKind::ALL {
            let c = IrradianceCache::new(records.clone(), kind, params);
            for (q, w) in queries.iter().zip(&want) {
                assert_eq!(c.lookup(q.0, q.1), *w, "{} at {:?}", kind.name(), q);
            }
        }
    }

    #[test]
    fn an_empty_cache_misses() {
        for kind in LookupKind::ALL {
            let c = IrradianceCache::empty(kind, WardParams::default());
            assert_eq!(c.lookup(Vec3::ZERO, Vec3::Z), None);
        }
    }
}
