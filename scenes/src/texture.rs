//! Textures as data: decoded images in linear RGBA (colour textures sRGB-decoded when read),
//! with the wrap mode of their sampler per axis. The kernels filter them
//! (kernels/src/texture.rs).

use crate::Vec3;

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
        })
    }

    /// Bytes the texels take as rayflow keeps them (four f32 a texel).
    pub fn bytes(&self) -> u64 {
        self.texels.len() as u64 * 16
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
