//! Screen-space placement: a quadtree over the G-buffer, starting from quads of
//! `quad_size` pixels and subdividing while the geometry varies between a quad's corners
//! (position difference relative to the pixel footprint, normal difference, coverage);
//! the corners of the leaves become record candidates. Misses of a lookup pass are thinned
//! to one candidate per cell of a screen grid (batched insertion).

use glam::Vec3;

/// The placement quadtree of [`place`] over the G-buffer on the GPU: one
/// thread per initial quad walks its subdivision with the CPU's stack order and sets the
/// bit of every usable leaf corner (so the candidates come back in pixel order, as the
/// CPU's do). A stack of 64 holds 3 entries per level of at most 21 levels: quads up to
/// 2^20 times the smallest.
pub const PLACE_WGSL: &str = include_str!("placement.wgsl");

/// The G-buffer as placement reads it: per pixel, the first-hit position, the pixel's
/// world-space footprint, the shading normal facing the camera, and whether the pixel can
/// hold a record (a diffuse hit).
pub struct GBufferView<'a> {
    pub width: u32,
    pub height: u32,
    pub position: &'a [Vec3],
    pub footprint: &'a [f32],
    pub normal: &'a [Vec3],
    pub usable: &'a [bool],
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacementParams {
    /// Side of the initial quads, in pixels.
    pub quad_size: u32,
    /// Quads stop subdividing at this side.
    pub min_size: u32,
    /// Subdivide when a corner lies further than this many pixel footprints off another
    /// corner's tangent plane (a depth jump, or a surface curving away).
    pub position_threshold: f32,
    /// Subdivide when 1 − n_a·n_b exceeds this between two corners.
    pub normal_threshold: f32,
}

impl Default for PlacementParams {
    fn default() -> Self {
        PlacementParams {
            quad_size: 32,
            min_size: 2,
            position_threshold: 8.0,
            normal_threshold: 0.02,
        }
    }
}

/// Pixel indices of the record candidates, in screen order (row-major, deduplicated).
pub fn place(g: &GBufferView<'_>, params: &PlacementParams) -> Vec<u32> {
    let (w, h) = (g.width, g.height);
    let mut chosen = vec![false; (w * h) as usize];
    let size = params.quad_size.max(1);
    let min = params.min_size.clamp(1, size);
    let mut stack = Vec::new();
    for y0 in (0..h).step_by(size as usize) {
        for x0 in (0..w).step_by(size as usize) {
            stack.push((x0, y0, size));
            while let Some((x, y, s)) = stack.pop() {
                let x1 = (x + s).min(w - 1);
                let y1 = (y + s).min(h - 1);
                let corners = [(x, y), (x1, y), (x, y1), (x1, y1)];
                if s > min && varies(g, &corners, params) {
                    let half = s / 2;
                    for (dx, dy) in [(0, 0), (half, 0), (0, half), (half, half)] {
                        if x + dx < w && y + dy < h {
                            stack.push((x + dx, y + dy, s - half));
                        }
                    }
                    continue;
                }
                for (cx, cy) in corners {
                    let i = (cy * w + cx) as usize;
                    if g.usable[i] {
                        chosen[i] = true;
                    }
                }
            }
        }
    }
    chosen
        .iter()
        .enumerate()
        .filter(|(_, &c)| c)
        .map(|(i, _)| i as u32)
        .collect()
}

/// Does the geometry vary enough between the quad's corners to subdivide?
fn varies(g: &GBufferView<'_>, corners: &[(u32, u32); 4], p: &PlacementParams) -> bool {
    let idx = corners.map(|(x, y)| (y * g.width + x) as usize);
    let usable = idx.map(|i| g.usable[i]);
    if usable.iter().any(|&u| !u) {
        // Partly or wholly off usable geometry: look closer (a small object may hide inside).
        return true;
    }
    for a in 0..4 {
        for b in a + 1..4 {
            let (ia, ib) = (idx[a], idx[b]);
            let fp = 0.5 * (g.footprint[ia] + g.footprint[ib]);
            // Distance of each corner from the other's tangent plane: zero on a plane however
            // slanted, large at a depth jump or where the surface curves away.
            let d = g.position[ib] - g.position[ia];
            let off_plane = d.dot(g.normal[ia]).abs().max(d.dot(g.normal[ib]).abs());
            if off_plane > p.position_threshold * fp {
                return true;
            }
            if 1.0 - g.normal[ia].dot(g.normal[ib]) > p.normal_threshold {
                return true;
            }
        }
    }
    false
}

/// Thin missed pixels to at most one candidate per `spacing`×`spacing` screen cell (the
/// first in the order given), so a pass inserts a batch of well-spread records.
pub fn thin_misses(width: u32, height: u32, misses: &[u32], spacing: u32) -> Vec<u32> {
    let s = spacing.max(1);
    let cw = width.div_ceil(s);
    let ch = height.div_ceil(s);
    let mut taken = vec![false; (cw * ch) as usize];
    let mut out = Vec::new();
    for &m in misses {
        let (x, y) = (m % width, m / width);
        let c = ((y / s) * cw + x / s) as usize;
        if !taken[c] {
            taken[c] = true;
            out.push(m);
        }
    }
    out
}

/// [`thin_misses`] over the misses in Z-curve (Morton) order, so a pass's new records
/// spread evenly, without sorting all of them: the first miss of a cell in Z order is the
/// one with the smallest Morton code there, so each cell keeps its minimum and only the
/// kept ones are sorted. Same output as sorting `misses` by Morton code and thinning; on
/// an H100 host the full sort of 231k misses took 4.6 ms of a 49 ms teapot build.
pub fn thin_misses_z_order(width: u32, height: u32, misses: &[u32], spacing: u32) -> Vec<u32> {
    use rayon::prelude::*;
    let s = spacing.max(1);
    let cw = width.div_ceil(s) as usize;
    let ch = height.div_ceil(s) as usize;
    let w = width.max(1);
    // Key: Morton code above the pixel index (codes are unique per pixel, so the minimum
    // key is the minimum code); u64::MAX marks an empty cell.
    let key = |m: u32| -> (usize, u64) {
        let (x, y) = (m % w, m / w);
        let c = (y / s) as usize * cw + (x / s) as usize;
        (
            c,
            (crate::tiles::morton_encode(x, y) as u64) << 32 | m as u64,
        )
    };
    let fold_min = |mut acc: Vec<u64>, m: &u32| {
        let (c, k) = key(*m);
        if k < acc[c] {
            acc[c] = k;
        }
        acc
    };
    let cells = cw * ch;
    let best: Vec<u64> = if misses.len() < 1 << 15 {
        misses.iter().fold(vec![u64::MAX; cells], fold_min)
    } else {
        misses
            .par_chunks(1 << 14)
            .map(|chunk| chunk.iter().fold(vec![u64::MAX; cells], fold_min))
            .reduce(
                || vec![u64::MAX; cells],
                |mut a, b| {
                    for (x, y) in a.iter_mut().zip(b) {
                        *x = (*x).min(y);
                    }
                    a
                },
            )
    };
    let mut kept: Vec<u64> = best.into_iter().filter(|&k| k != u64::MAX).collect();
    kept.sort_unstable();
    kept.into_iter().map(|k| k as u32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(w: u32, h: u32) -> (Vec<Vec3>, Vec<f32>, Vec<Vec3>, Vec<bool>) {
        let n = (w * h) as usize;
        let pos = (0..n)
            .map(|i| Vec3::new((i as u32 % w) as f32, (i as u32 / w) as f32, 0.0) * 0.01)
            .collect();
        (pos, vec![0.01; n], vec![Vec3::Z; n], vec![true; n])
    }

    #[test]
    fn a_flat_wall_keeps_the_initial_quads() {
        let (w, h) = (64, 64);
        let (p, f, n, u) = flat(w, h);
        let g = GBufferView {
            width: w,
            height: h,
            position: &p,
            footprint: &f,
            normal: &n,
            usable: &u,
        };
        let c = place(&g, &PlacementParams::default());
        // Corners of 2×2 quads of 32 px: x, y ∈ {0, 32, 63}.
        assert_eq!(c.len(), 9, "{c:?}");
    }

    #[test]
    fn a_crease_subdivides_and_a_depth_jump_too() {
        let (w, h) = (64, 64);
        let (mut p, f, mut n, u) = flat(w, h);
        for y in 0..h {
            for x in 40..w {
                let i = (y * w + x) as usize;
                n[i] = Vec3::X;
                p[i].z = 5.0; // far behind
            }
        }
        let g = GBufferView {
            width: w,
            height: h,
            position: &p,
            footprint: &f,
            normal: &n,
            usable: &u,
        };
        let c = place(&g, &PlacementParams::default());
        assert!(c.len() > 30, "{}", c.len());
        // Candidates cluster near the crease at x = 40.
        let near = c.iter().filter(|&&i| (i % w).abs_diff(40) <= 4).count();
        assert!(near * 2 > c.len() - 9, "{near} of {}", c.len());
    }

    #[test]
    fn thinning_keeps_one_per_cell() {
        let misses: Vec<u32> = (0..16 * 16).collect();
        let t = thin_misses(16, 16, &misses, 4);
        assert_eq!(t.len(), 16);
        assert_eq!(thin_misses(16, 16, &misses, 1).len(), 256);
    }

    #[test]
    fn z_order_thinning_equals_sorting_then_thinning() {
        use crate::tiles::morton_encode;
        // Misses scattered over a 97×61 film (odd sizes: partial edge cells), by a fixed LCG.
        let (w, h) = (97u32, 61u32);
        let mut state = 12345u64;
        let mut misses: Vec<u32> = (0..w * h)
            .filter(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 33).is_multiple_of(3)
            })
            .collect();
        // And enough of them on a larger film for the parallel path.
        let (bw, bh) = (640u32, 480u32);
        let big: Vec<u32> = (0..bw * bh).filter(|i| i % 7 != 3).collect();
        for (w, h, m) in [(w, h, &mut misses), (bw, bh, &mut big.clone())] {
            for spacing in [1, 3, 4, 8, 13] {
                let mut sorted = m.clone();
                sorted.sort_by_key(|&p| morton_encode(p % w, p / w));
                let want = thin_misses(w, h, &sorted, spacing);
                assert_eq!(
                    thin_misses_z_order(w, h, m, spacing),
                    want,
                    "{w}x{h} spacing {spacing}"
                );
            }
        }
        assert!(thin_misses_z_order(8, 8, &[], 2).is_empty());
    }
}
