//! Textures as data: decoded images in linear RGBA (colour textures sRGB-decoded when read),
//! with the wrap mode of their sampler per axis and the affine map of texture coordinates
//! the material applies before the lookup (glTF's `KHR_texture_transform`). The kernels
//! filter them (kernels/src/texture.rs). The transform lives with the texture rather than
//! with the material because every lookup of a texture goes through it: an image that two
//! materials read under different transforms is two textures. Each texture carries its mip
//! chain, box-filtered when it is read, for lookups at a ray footprint.

use crate::{Vec2, Vec3};

/// How texture coordinates outside [0, 1) map onto the image.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Wrap {
    #[default]
    Repeat,
    Clamp,
    Mirror,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// Where it came from (for messages and reports).
    pub source: String,
    pub width: u32,
    pub height: u32,
    /// Row-major linear RGBA, row 0 at v = 0 (the image's top row, glTF's convention).
    pub texels: Vec<[f32; 4]>,
    /// Wrap along u and along v.
    pub wrap: [Wrap; 2],
    /// Applied to the hit's texture coordinates before the lookup.
    pub transform: UvTransform,
    /// The mip chain below `texels` (level 0): level k + 1 is level k halved, rounded up,
    /// down to 1 × 1, each texel the mean of the (up to four) texels of level k it covers.
    pub mips: Vec<MipLevel>,
}

/// One level of a texture's mip chain.
#[derive(Clone, Debug, PartialEq)]
pub struct MipLevel {
    pub width: u32,
    pub height: u32,
    /// Row-major linear RGBA.
    pub texels: Vec<[f32; 4]>,
}

/// A box filter of `texels` (`width` × `height`) to half its size, rounded up: each texel the
/// mean of the texels of the 2 × 2 block it covers that exist (fewer on an odd edge).
fn halve(width: u32, height: u32, texels: &[[f32; 4]]) -> MipLevel {
    let (w, h) = (width.div_ceil(2), height.div_ceil(2));
    let mut out = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let mut sum = [0.0f32; 4];
            let mut n = 0.0f32;
            for yy in (2 * y)..(2 * y + 2).min(height) {
                for xx in (2 * x)..(2 * x + 2).min(width) {
                    let t = texels[(yy * width + xx) as usize];
                    for c in 0..4 {
                        sum[c] += t[c];
                    }
                    n += 1.0;
                }
            }
            out.push(sum.map(|c| c / n));
        }
    }
    MipLevel {
        width: w,
        height: h,
        texels: out,
    }
}

/// An affine map of texture coordinates: (u', v') = rows · (u, v, 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UvTransform {
    pub rows: [[f32; 3]; 2],
}

impl Default for UvTransform {
    fn default() -> UvTransform {
        UvTransform::IDENTITY
    }
}

impl UvTransform {
    pub const IDENTITY: UvTransform = UvTransform {
        rows: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
    };

    /// `KHR_texture_transform`'s matrix, translation × rotation × scale: the coordinates are
    /// scaled, then rotated by `rotation` radians counter-clockwise as seen in uv space with v
    /// down (u' = cos·u + sin·v, v' = −sin·u + cos·v; the image turns clockwise), then
    /// offset. That is the direction of the extension's sample model and of its
    /// implementations (Babylon.js, three.js, Blender); the GLSL listing in the extension's
    /// text has the transpose (KhronosGroup/glTF issue 1563).
    pub fn offset_rotation_scale(offset: [f32; 2], rotation: f32, scale: [f32; 2]) -> UvTransform {
        let (s, c) = rotation.sin_cos();
        UvTransform {
            rows: [
                [c * scale[0], s * scale[1], offset[0]],
                [-s * scale[0], c * scale[1], offset[1]],
            ],
        }
    }

    pub fn is_identity(&self) -> bool {
        *self == UvTransform::IDENTITY
    }

    /// The transformed coordinates (the identity returns `uv` exactly).
    #[inline]
    pub fn apply(&self, uv: Vec2) -> Vec2 {
        let [a, b] = self.rows;
        Vec2::new(
            a[0] * uv.x + a[1] * uv.y + a[2],
            b[0] * uv.x + b[1] * uv.y + b[2],
        )
    }

    /// The absolute value of the determinant of the linear part: how much the transform
    /// scales areas of uv space (for a texel density over a triangle).
    pub fn area_scale(&self) -> f32 {
        let [a, b] = self.rows;
        (a[0] * b[1] - a[1] * b[0]).abs()
    }
}

/// sRGB transfer function to linear.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

impl Texture {
    /// A texture from encoded image bytes (PNG, JPEG); RGB sRGB-decoded when `srgb`, alpha
    /// always linear.
    pub fn decode(
        source: &str,
        bytes: &[u8],
        srgb: bool,
        wrap: [Wrap; 2],
    ) -> Result<Texture, String> {
        let img = image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| e.to_string())?
            .decode()
            .map_err(|e| e.to_string())?
            .into_rgba8();
        let (width, height) = img.dimensions();
        if width == 0 || height == 0 {
            return Err("the image is empty".into());
        }
        let conv = |c: u8| {
            let x = c as f32 / 255.0;
            if srgb {
                srgb_to_linear(x)
            } else {
                x
            }
        };
        let texels = img
            .pixels()
            .map(|p| {
                [
                    conv(p.0[0]),
                    conv(p.0[1]),
                    conv(p.0[2]),
                    p.0[3] as f32 / 255.0,
                ]
            })
            .collect();
        Ok(Texture {
            source: source.to_string(),
            width,
            height,
            texels,
            wrap,
            transform: UvTransform::IDENTITY,
            mips: Vec::new(),
        }
        .with_mips())
    }

    /// This texture with its mip chain built from level 0.
    pub fn with_mips(mut self) -> Texture {
        self.mips.clear();
        let (mut w, mut h) = (self.width, self.height);
        while w > 1 || h > 1 {
            let level = match self.mips.last() {
                Some(l) => halve(w, h, &l.texels),
                None => halve(w, h, &self.texels),
            };
            (w, h) = (level.width, level.height);
            self.mips.push(level);
        }
        self
    }

    /// Levels of the mip chain, level 0 included.
    pub fn levels(&self) -> u32 {
        1 + self.mips.len() as u32
    }

    /// Level `k`'s size and texels (0: the image).
    pub fn level(&self, k: u32) -> (u32, u32, &[[f32; 4]]) {
        match k.checked_sub(1) {
            None => (self.width, self.height, &self.texels),
            Some(i) => {
                let l = &self.mips[(i as usize).min(self.mips.len() - 1)];
                (l.width, l.height, &l.texels)
            }
        }
    }

    /// Bytes the texels take as rayflow keeps them (four f32 a texel), the mip chain
    /// included.
    pub fn bytes(&self) -> u64 {
        (self.texels.len() + self.mips.iter().map(|l| l.texels.len()).sum::<usize>()) as u64 * 16
    }

    /// The mean RGB (for messages and light power estimates).
    pub fn mean_rgb(&self) -> Vec3 {
        let n = self.texels.len().max(1) as f32;
        self.texels
            .iter()
            .fold(Vec3::ZERO, |a, t| a + Vec3::new(t[0], t[1], t[2]))
            / n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn texture(width: u32, height: u32) -> Texture {
        Texture {
            source: "test".into(),
            width,
            height,
            texels: (0..width * height)
                .map(|i| [i as f32, 1.0, 0.0, 1.0])
                .collect(),
            wrap: [Wrap::Repeat; 2],
            transform: UvTransform::IDENTITY,
            mips: Vec::new(),
        }
        .with_mips()
    }

    #[test]
    fn the_mip_chain_halves_rounding_up_and_box_filters() {
        let t = texture(5, 2);
        let sizes: Vec<(u32, u32)> = t.mips.iter().map(|l| (l.width, l.height)).collect();
        assert_eq!(sizes, [(3, 1), (2, 1), (1, 1)]);
        assert_eq!(t.levels(), 4);
        // Level 1 texel 0 averages texels 0, 1, 5, 6; texel 2 only 4 and 9 (the odd edge).
        assert_eq!(t.mips[0].texels[0][0], (0.0 + 1.0 + 5.0 + 6.0) / 4.0);
        assert_eq!(t.mips[0].texels[2][0], (4.0 + 9.0) / 2.0);
        assert!(t.mips.iter().all(|l| l.texels.iter().all(|x| x[1] == 1.0)));
        assert_eq!(t.level(0).0, 5);
        assert_eq!(t.level(2).0, 2);
        assert_eq!(texture(1, 1).levels(), 1);
    }

    #[test]
    fn khr_texture_transform_scales_then_rotates_then_offsets() {
        // The extension's example: rotation by π/2 maps (1, 0) to (0, −1) (counter-clockwise
        // in uv, v down), after scale (2, 3), then the offset.
        let t = UvTransform::offset_rotation_scale(
            [0.5, 0.25],
            std::f32::consts::FRAC_PI_2,
            [2.0, 3.0],
        );
        let p = t.apply(Vec2::new(1.0, 0.0));
        assert!((p - Vec2::new(0.5, -1.75)).length() < 1e-6, "{p}");
        let q = t.apply(Vec2::new(0.0, 1.0));
        assert!((q - Vec2::new(3.5, 0.25)).length() < 1e-6, "{q}");
        assert!((t.area_scale() - 6.0).abs() < 1e-5);
        let uv = Vec2::new(-0.3, 7.25);
        assert_eq!(UvTransform::IDENTITY.apply(uv), uv);
    }
}
