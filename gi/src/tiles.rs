//! Screen tiles and the Z-curve (Morton) order of pixels inside a tile, so per-ray data of
//! neighbouring pixels sits together in the path pool.

/// Interleave the low 16 bits of x and y: x in even bits, y in odd bits.
#[inline]
pub fn morton_encode(x: u32, y: u32) -> u32 {
    fn spread(mut v: u32) -> u32 {
        v &= 0xffff;
        v = (v | (v << 8)) & 0x00ff_00ff;
        v = (v | (v << 4)) & 0x0f0f_0f0f;
        v = (v | (v << 2)) & 0x3333_3333;
        v = (v | (v << 1)) & 0x5555_5555;
        v
    }
    spread(x) | (spread(y) << 1)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tile {
    pub x0: u32,
    pub y0: u32,
    pub w: u32,
    pub h: u32,
}

/// The screen cut into `size`×`size` tiles, row by row (edge tiles are smaller).
pub fn tiles(width: u32, height: u32, size: u32) -> Vec<Tile> {
    let size = size.max(1);
    let mut v = Vec::new();
    for y0 in (0..height).step_by(size as usize) {
        for x0 in (0..width).step_by(size as usize) {
            v.push(Tile {
                x0,
                y0,
                w: size.min(width - x0),
                h: size.min(height - y0),
            });
        }
    }
    v
}

/// Pixel indices (y·width + x) of a tile in Z-curve order.
pub fn tile_pixels_morton(t: &Tile, width: u32) -> Vec<u32> {
    let mut local: Vec<(u32, u32)> = (0..t.h)
        .flat_map(|y| (0..t.w).map(move |x| (morton_encode(x, y), x + (y << 16))))
        .collect();
    local.sort_unstable_by_key(|&(m, _)| m);
    local
        .into_iter()
        .map(|(_, xy)| (t.y0 + (xy >> 16)) * width + t.x0 + (xy & 0xffff))
        .collect()
}

/// Every pixel of the image, tile by tile, Z-curve order inside each tile.
pub fn pixel_order(width: u32, height: u32, tile: u32) -> Vec<u32> {
    tiles(width, height, tile)
        .iter()
        .flat_map(|t| tile_pixels_morton(t, width))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_is_a_permutation_and_z_shaped() {
        let o = pixel_order(37, 21, 16);
        let mut s = o.clone();
        s.sort_unstable();
        assert_eq!(s, (0..37 * 21).collect::<Vec<_>>());
        // First four pixels of the first tile form the 2x2 Z: (0,0) (1,0) (0,1) (1,1).
        assert_eq!(&o[..4], &[0, 1, 37, 38]);
    }
}
