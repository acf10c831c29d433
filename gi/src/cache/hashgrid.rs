//! A multi-level hash grid of influence spheres: a sphere goes to the level whose cell
//! side is the smallest power-of-two multiple of the finest cell that is at least its
//! diameter, into the (at most 2×2×2) cells it overlaps; cells live in one open-addressing
//! hash table. A lookup hashes the point's cell on each occupied level — a handful of
//! independent probes and no tree walk, which is what a GPU likes.

use glam::{IVec3, Vec3};

use super::index::{bounding_cube, RecordIndex, Sphere};
use super::LookupKind;

/// Most levels a grid has (the GPU table holds this many level scales).
pub const MAX_LEVELS: usize = 24;
pub const EMPTY_SLOT: u32 = EMPTY;
const EMPTY: u32 = u32::MAX;

/// A table slot as the GPU reads it: the cell (level in `key.w`) and its record range.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct HashSlot {
    pub key: [i32; 4],
    pub start: u32,
    pub count: u32,
    pub _pad: [u32; 2],
}

pub struct HashGrid {
    pub origin: Vec3,
    /// Cell side of level 0; level ℓ has side `cell0 · 2^ℓ`.
    pub cell0: f32,
    /// 1 / cell0 (see [`HashGrid::level_scale`]).
    pub inv_cell0: f32,
    /// Levels that hold at least one sphere, ascending.
    pub levels: Vec<u32>,
    pub slots: Vec<HashSlot>,
    pub items: Vec<u32>,
}

#[inline]
pub fn hash_cell(c: IVec3, level: u32) -> u32 {
    let mut h = (c.x as u32).wrapping_mul(0x8da6_b343)
        ^ (c.y as u32).wrapping_mul(0xd816_3841)
        ^ (c.z as u32).wrapping_mul(0xcb1a_b31f)
        ^ level.wrapping_mul(0x1656_67b1);
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h
}

impl HashGrid {
    /// Cells per unit length on `level`: 1 / (cell0 · 2^level), a power-of-two scaling of
    /// 1 / cell0, so the GPU (which reads these scales from its table) quantises with the
    /// same multiplication and finds the same cells bit for bit (a division would not be
    /// correctly rounded there).
    #[inline]
    pub fn level_scale(&self, level: u32) -> f32 {
        self.inv_cell0 * (1.0 / (1u64 << level) as f32)
    }

    #[inline]
    pub fn cell_of(&self, p: Vec3, level: u32) -> IVec3 {
        ((p - self.origin) * self.level_scale(level))
            .floor()
            .as_ivec3()
    }

    pub fn build(spheres: &[Sphere]) -> HashGrid {
        let (origin, side) = bounding_cube(spheres);
        let dmin = spheres
            .iter()
            .map(|s| 2.0 * s.radius)
            .filter(|d| *d > 0.0)
            .fold(f32::INFINITY, f32::min);
        // Level 0 fits the smallest sphere; levels above 24 steps are merged into the top.
        let cell0 = if dmin.is_finite() {
            dmin.max(side / (1u32 << 20) as f32)
        } else {
            side
        };
        let mut grid = HashGrid {
            origin,
            cell0,
            inv_cell0: 1.0 / cell0,
            levels: Vec::new(),
            slots: Vec::new(),
            items: Vec::new(),
        };
        let mut entries: Vec<(u32, IVec3, u32)> = Vec::new();
        let mut used = [false; MAX_LEVELS];
        for (i, s) in spheres.iter().enumerate() {
            let ratio = (2.0 * s.radius / cell0).max(1.0);
            let level = (ratio.log2().ceil() as usize).min(MAX_LEVELS - 1) as u32;
            used[level as usize] = true;
            let lo = grid.cell_of(s.centre - s.radius, level);
            let hi = grid.cell_of(s.centre + s.radius, level);
            for z in lo.z..=hi.z {
                for y in lo.y..=hi.y {
                    for x in lo.x..=hi.x {
                        entries.push((level, IVec3::new(x, y, z), i as u32));
                    }
                }
            }
        }
        grid.levels = (0..MAX_LEVELS as u32)
            .filter(|&l| used[l as usize])
            .collect();
        entries.sort_unstable_by_key(|&(l, c, i)| (l, c.z, c.y, c.x, i));
        let cells = entries
            .windows(2)
            .filter(|w| (w[0].0, w[0].1) != (w[1].0, w[1].1))
            .count()
            + usize::from(!entries.is_empty());
        let size = (cells * 2).next_power_of_two().max(16);
        grid.slots = vec![
            HashSlot {
                key: [0; 4],
                start: 0,
                count: EMPTY,
                _pad: [0; 2],
            };
            size
        ];
        grid.items = entries.iter().map(|e| e.2).collect();
        let mut k = 0;
        while k < entries.len() {
            let (level, c, _) = entries[k];
            let mut e = k;
            while e < entries.len() && (entries[e].0, entries[e].1) == (level, c) {
                e += 1;
            }
            let mut h = hash_cell(c, level) as usize & (size - 1);
            while grid.slots[h].count != EMPTY {
                h = (h + 1) & (size - 1);
            }
            grid.slots[h] = HashSlot {
                key: [c.x, c.y, c.z, level as i32],
                start: k as u32,
                count: (e - k) as u32,
                _pad: [0; 2],
            };
            k = e;
        }
        grid
    }
}

impl RecordIndex for HashGrid {
    fn kind(&self) -> LookupKind {
        LookupKind::HashGrid
    }

    fn for_each_candidate(&self, p: Vec3, visit: &mut dyn FnMut(u32)) {
        if !p.is_finite() {
            return;
        }
        let mask = self.slots.len() - 1;
        for &level in &self.levels {
            let c = self.cell_of(p, level);
            let key = [c.x, c.y, c.z, level as i32];
            let mut h = hash_cell(c, level) as usize & mask;
            loop {
                let s = &self.slots[h];
                if s.count == EMPTY {
                    break;
                }
                if s.key == key {
                    for &i in &self.items[s.start as usize..(s.start + s.count) as usize] {
                        visit(i);
                    }
                    break;
                }
                h = (h + 1) & mask;
            }
        }
    }

    fn bytes(&self) -> usize {
        self.slots.len() * std::mem::size_of::<HashSlot>() + self.items.len() * 4
    }

    fn as_any(&self) -> &dyn std::any::Any {
        self
    }

    fn describe(&self) -> String {
        format!(
            "multi-level hash grid: {} levels, {} slots, {} references",
            self.levels.len(),
            self.slots.len(),
            self.items.len()
        )
    }
}
